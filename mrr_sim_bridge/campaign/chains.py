"""Reconfigured chains: the Section V modules re-assembled into chains of 2 to 6 with links,
payloads and trajectories the shipped calibration never saw (horizontal plane, as Section V).

:func:`chain_raw` returns a scenario mapping (no thresholds anywhere: every module on
``threshold: auto`` by default). Module i of n gets the rotor of Section V's base, middle or
tip module by position, a link whose mass falls from 4 kg at the base to 1.5 kg at the tip
(0.6 m, centre of mass at the middle, uniform-rod inertia), the Section V joint friction,
torque-sensor noise and encoder, a 1 kg tip payload and the trajectory
``0.6 sin t - 0.3 sin 2t`` shifted by 0.2 rad per joint (period 2 pi, as Section V).

Two controller settings are chosen by the control rate, :func:`gains_for_rate`: the
sliding-variable slope lambda = min(100 1/s, ``LAM_DT`` x rate) (the paper's lambda dt at
1 kHz) and the adaptation rate gamma_kappa of the kappa entry of eq. (22), scaled by
min(1, rate / 1 kHz) (the per-step update dt gamma_kappa tau_s q_r then has the gain
dt gamma_kappa it has at 1 kHz). At 200 Hz the 6-module chain broke into a saturated
oscillation of every joint about 4 s into the run with the paper's lambda (lambda dt = 0.5,
which the paper's two set-ups hold) and a 1 kg payload, and still at lambda = 35 and 50;
lambda = 20 held it at 0 and 1 kg but not at 3 or 4 kg (nor did 10 or 15). With the kappa
entry's adaptation frozen it held at 4 kg at lambda = 20 and 100; 5x slower, at 4 kg at
lambda = 20, but at lambda = 100 only at 1 kg. So both are scaled.
"""
from __future__ import annotations

import math

from mrr_ftc_nodes.core.params import ControllerConfig

ROTORS = {"base": 0.4, "middle": 0.2, "tip": 0.1}     # kg m^2, Section V's m1, m2, m3
PERIOD = 2.0 * math.pi                                  # of the trajectory [s]
LAM_DT = 0.1                                            # the paper's lambda dt at 1 kHz
KAPPA = 4                                               # kappa's entry in theta, eq. (11)


def gains_for_rate(control_rate: float) -> dict:
    """The controller settings of a chain module chosen for this control rate [Hz]."""
    paper = ControllerConfig()
    rates = list(paper.adaptation_rates)
    rates[KAPPA] *= min(1.0, control_rate / 1000.0)
    return {"lam": min(paper.lam, LAM_DT * control_rate), "adaptation_rates": rates}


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
            "controller": gains_for_rate(control_rate),
            "nominal": {"rotor_inertia": rotor, "gear_ratio": 10, "viscous": 1.2,
                        "coulomb": 1.0, "static": 0.8, "stribeck": 80.0},
        })
    return {"name": name or f"chain{n}", "duration": float(duration),
            "control_rate": float(control_rate), "physics_rate": 2000.0, "gravity": False,
            "seed": int(seed), "payload_mass": float(payload_mass), "modules": modules,
            "events": []}
