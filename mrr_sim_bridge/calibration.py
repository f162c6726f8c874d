"""Detector threshold calibration from fault-free runs (Section IV: "the thresholds can be set
based on the various trials conducted in absence of faults").

Each variant is the scenario with its actuator-fault events removed and one change:

* ``clean``: as written;
* ``noise_x{k}_seed{s}``: every torque-sensor noise multiplied by ``k`` (a noiseless sensor
  gets ``min_noise_std``), another random seed;
* ``payload_{m}kg``: a tip payload of ``m`` kg added at half the duration.

The threshold of module i is ``margin x max over variants of max |e_i|`` over the samples where
its detector is armed. The default margin 1.6 is the 1.5 the targets ask for plus room for
what the variants did not cover (a run that is not one of the variants, a last-bit change of
the numerics); a smaller one trades false alarms for latency.
"""
from __future__ import annotations

import copy
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from mrr_sim_bridge import runner
from mrr_sim_bridge import scenario as scenario_mod

DEFAULT_MARGIN = 1.6


@dataclass(frozen=True)
class Variant:
    name: str
    raw: dict


def fault_free(raw: dict) -> dict:
    """A copy of the scenario without actuator-effectiveness events."""
    out = copy.deepcopy(raw)
    out["events"] = [e for e in raw.get("events", []) if "actuator_effectiveness" not in e]
    out.pop("thresholds_file", None)
    return out


def variants(raw: dict, *, seeds: int = 2, noise_scale: float = 3.0,
             min_noise_std: float = 0.02, payloads: tuple[float, ...] = (1.0, 2.0)
             ) -> list[Variant]:
    """The fault-free variants the thresholds are taken over."""
    base = fault_free(raw)
    out = [Variant("clean", base)]
    for k in range(1, seeds + 1):
        v = copy.deepcopy(base)
        v["seed"] = int(base.get("seed", 0)) + k
        for m in v["modules"]:
            sensor = m.setdefault("torque_sensor", {})
            std = sensor.get("noise_std", 0.0)
            sensor["noise_std"] = noise_scale * std if std > 0.0 else min_noise_std
        out.append(Variant(f"noise_x{noise_scale:g}_seed{v['seed']}", v))
    for mass in payloads:
        v = copy.deepcopy(base)
        v["events"] = [*v["events"], {"t": 0.5 * float(base["duration"]),
                                      "payload_mass": float(mass)}]
        out.append(Variant(f"payload_{mass:g}kg", v))
    return out


def _max_residuals(variant: Variant) -> dict[str, float]:
    scen = scenario_mod.from_dict(variant.raw)
    result = runner.run(scen)
    rec = result.recorder
    t = rec.times
    out = {}
    for m in scen.modules:
        name = m.hardware.name
        armed = t >= m.config.detector.arm_delay
        out[name] = float(np.max(np.abs(rec.series(name, "residual")[armed])))
    return out


def round_up(x: float, digits: int = 6) -> float:
    """``x`` rounded up to ``digits`` significant digits (a threshold must not shrink)."""
    if x <= 0.0:
        return x
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return float(f"{math.ceil(x / scale) * scale:.{digits}g}")


def calibrate(raw: dict, *, margin: float = DEFAULT_MARGIN, workers: int = 2,
              **variant_options) -> dict:
    """Run the variants and return the calibration record (thresholds included)."""
    if not margin >= 1.0:
        raise scenario_mod.ConfigError(f"margin: must be >= 1, got {margin!r}")
    scenario_mod.from_dict(fault_free(raw))  # validate before spending minutes
    runs = variants(raw, **variant_options)
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        maxima = list(pool.map(_max_residuals, runs))
    names = [m["name"] for m in raw["modules"]]
    per_module = {n: {v.name: mx[n] for v, mx in zip(runs, maxima, strict=True)}
                  for n in names}
    return {
        "scenario": raw["name"],
        "margin": margin,
        "variants": [v.name for v in runs],
        "max_fault_free_residual_rad_s": per_module,
        "thresholds": {n: round_up(margin * max(per_module[n].values())) for n in names},
    }


def write(record: dict, path: Path) -> None:
    header = ("# Detector thresholds from fault-free runs, written by `mrr calibrate`.\n"
              "# threshold = margin x the largest |residual| over all variants.\n")
    Path(path).write_text(header + yaml.safe_dump(record, sort_keys=False))
