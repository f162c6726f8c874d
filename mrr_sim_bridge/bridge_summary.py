"""The bridge's account of a run: the end-of-run summary (steps, counters, reconfigurations,
tracking error) and the recorded run as a report :class:`~mrr_sim_bridge.report.Recorder`.

Both read a :class:`~mrr_sim_bridge.bridge_core.BridgeCore`; they are its ``summary()`` and
``recorder()``.
"""
from __future__ import annotations

import math

from mrr_sim_bridge.report import Recorder


def summary(core, now: float | None = None) -> dict:
    """Steps done, steps/s (wall), counters, reconfigurations and the tracking error
    |q - q_d| of each module in the plant (over every step, braked or not), as plain
    data."""
    wall = core.wall_elapsed(now)
    return {
        "scenario": core.scenario.name,
        "mode": core.mode,
        "detach_policy": core.policy,
        "steps": core.k,
        "steps_planned": core.n_steps,
        "sim_time_s": core.k * core.dt,
        "wall_time_s": wall,
        "steps_per_s": core.k / wall if wall > 0.0 else None,
        "live": sorted(core.live),
        "probation": sorted(core.probation),
        "plant_modules": list(core.plant_names),
        "detached": list(core.detached),
        "counters": {n: c.as_dict() for n, c in core.counters.items()},
        "miss_rate": {n: c.missed / max(1, c.accepted + c.missed)
                      for n, c in core.counters.items()},
        "response": {n: r.as_dict() for n, r in core.response.items()},
        "reconfigurations": [r.as_dict() for r in core.reconfigurations],
        "tracking": {n: {"max_abs_rad": mx, "rms_rad": math.sqrt(ss / c) if c else None,
                         "samples": c}
                     for n, (mx, ss, c) in core.tracking.items()},
    }

def recorded_run(core) -> Recorder:
    """The recorded run as a :class:`~mrr_sim_bridge.report.Recorder`: q, q_d (from the
    scenario's trajectories), tau_c applied, tau_s, k_true; residual, fault and k_hat
    belong to the modules and are NaN here."""
    h, nan = core.history, math.nan
    rec = Recorder(core.names, len(h["t"]))
    trajectories = [m.trajectory for m in core.scenario.modules]
    for k, t in enumerate(h["t"]):
        rec.add(t, {n: (h["q"][k][i], trajectories[i](t)[0], nan, nan, h["tau_c"][k][i],
                        h["tau_s"][k][i], h["k_true"][k][i], nan)
                    for i, n in enumerate(core.names)})
    return rec
