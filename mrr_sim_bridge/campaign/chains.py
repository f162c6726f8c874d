"""Reconfigured chains: the Section V modules re-assembled into chains of 2 to 6 with links,
payloads and trajectories the shipped calibration never saw (horizontal plane, as Section V).

:func:`chain_raw` returns a scenario mapping (no thresholds anywhere: every module on
``threshold: auto`` by default). Module i of n gets the rotor of Section V's base, middle or
tip module by position, a link whose mass falls from 4 kg at the base to 1.5 kg at the tip
(0.6 m, centre of mass at the middle, uniform-rod inertia), the Section V joint friction,
torque-sensor noise and encoder, a 1 kg tip payload and the trajectory
``0.6 sin t - 0.3 sin 2t`` shifted by 0.2 rad per joint (period 2 pi, as Section V).

The sliding-variable slope is chosen by the control rate, :func:`sliding_slope`:
lambda = min(100 1/s, ``LAM_DT`` x rate), the paper's lambda dt at 1 kHz. Measured
with the paper's lambda at 200 Hz (lambda dt = 0.5, which the paper's two set-ups hold),
the 6-module chain broke into a saturated oscillation of every joint about 4.4 s into the
run, and still at lambda = 35 and 50 (0.175, 0.25); at 20 and 25 it held 30 s within
0.25 mrad RMS, with payloads of 0, 1 and 3 kg. The oscillation needs the adaptation: with
the estimate frozen, or its kappa entry alone, the chain held at lambda = 100 too.
"""
from __future__ import annotations

import math

ROTORS = {"base": 0.4, "middle": 0.2, "tip": 0.1}     # kg m^2, Section V's m1, m2, m3
PERIOD = 2.0 * math.pi                                  # of the trajectory [s]
PAPER_LAM = 100.0                                       # 1/s, eq. (20)
LAM_DT = 0.1                                            # the paper's lambda dt at 1 kHz


def sliding_slope(control_rate: float) -> float:
    """lambda of eq. (20) for a chain at this control rate [1/s]."""
    return min(PAPER_LAM, LAM_DT * control_rate)


def position(i: int, n: int) -> str:
    return "base" if i == 0 else "tip" if i == n - 1 else "middle"


def chain_raw(n: int, *, name: str | None = None, duration: float = 30.0,
              control_rate: float = 1000.0, payload_mass: float = 1.0, seed: int = 0) -> dict:
    """A scenario mapping of an n-module chain (2 <= n <= 6)."""
    if not 2 <= n <= 6:
        raise ValueError(f"n: must be 2..6 modules, got {n}")
    modules = []
    for i in range(n):
        mass = 4.0 - 2.5 * i / (n - 1)
        rotor = ROTORS[position(i, n)]
        modules.append({
            "name": f"m{i + 1}",
            "link": {"mass": mass, "length": 0.6, "com": 0.3, "inertia": mass * 0.36 / 12.0},
            "actuator": {"rotor_inertia": rotor, "gear_ratio": 10,
                         "friction": {"viscous": 1.5, "coulomb": 1.0, "static": 3.5,
                                      "stribeck": 100.0}},
            "torque_sensor": {"gain": 1.0, "offset": 0.0, "noise_std": 0.02},
            "encoder": {"counts_per_rev": 1048576, "velocity_filter_hz": 200.0},
            "trajectory": {"type": "sines", "offset": 0.2 * i,
                           "terms": [[0.6, 1.0], [-0.3, 2.0]]},
            "controller": {"lam": sliding_slope(control_rate)},
            "nominal": {"rotor_inertia": rotor, "gear_ratio": 10, "viscous": 1.2,
                        "coulomb": 1.0, "static": 0.8, "stribeck": 80.0},
        })
    return {"name": name or f"chain{n}", "duration": float(duration),
            "control_rate": float(control_rate), "physics_rate": 2000.0, "gravity": False,
            "seed": int(seed), "payload_mass": float(payload_mass), "modules": modules,
            "events": []}
