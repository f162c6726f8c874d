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

The same runs also give each module's **envelope** (``envelopes`` in the record), the test a
module of ``method: envelope`` (the default) applies: the residual and tracking-error channel
fits of :mod:`mrr_ftc_nodes.core.commissioning` taken over every armed sample of every
variant instead of a commissioning window, merged (the largest value per stick bin), with the
module's own commissioning margins (``detector.commissioning_*``: 1.6 for the residual, 2
for the tracking error, 3 for the stick terms). The single ``thresholds`` value is the
paper's test (``method: threshold``): one threshold over stick and motion alike, so it sits
at the stick peaks; the envelope's ``threshold`` is the level away from stick, several times
lower where the stick peaks dominate the fault-free residual (Section VI; README, Fixed
thresholds). The residual envelope is capped at that single threshold
(``threshold_ceiling``): where the stick line rises above it (the stick margin 3 over the
largest stuck residual against 1.6 over the largest of all), the envelope test then flags
whatever the paper's test flags, and below it the envelope's lower level holds.
Choices: the stick lines are written as fitted, as self-commissioning learns them: a line
falls where the channel reads smaller while stuck than while moving (the tracking error of
Section VI's module, whose joint held by stiction follows its slow reference closely), down
to at most ``c0 / stick_margin`` at z = 1 (:meth:`ChannelFit.envelope`). Kept flat instead,
as before, it held the tracking channel at its moving level through a stick, where a fault
shows first: the four Section VI faults of the full campaign that landed at a stick were
found 31-59 ms later than with the falling line (README, Thresholds). The K_tau channel
stays off. A threshold from
these runs flagged a healthy Section V module whose base neighbour the bridge had braked
(test_bridge_core.py), because the estimate absorbs the coupling, which no variant
changes that way; and one taken below the lowest estimate of these runs (the rule
self-commissioning uses) flagged every module of a Section V run with 5 % of its messages
lost (test_message_loss.py): a lost command leaves the estimator fitting a torque that was
not applied, and its estimate read 0.63-0.80 for seconds. A self-commissioned module learns
its K_tau threshold under the conditions it runs in, message loss included.
"""
from __future__ import annotations

import copy
import functools
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from mrr_ftc_nodes.core.commissioning import ChannelFit
from mrr_ftc_nodes.core.detector import StickIndicator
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


@dataclass
class ModuleFit:
    """What one module showed in fault-free runs: its largest armed |residual| and the
    channel fits of the envelope."""

    max_residual: float
    residual: ChannelFit
    tracking: ChannelFit

    def merge(self, other: ModuleFit) -> ModuleFit:
        return ModuleFit(max(self.max_residual, other.max_residual),
                         self.residual.merged(other.residual),
                         self.tracking.merged(other.tracking))


def module_fit(t: np.ndarray, residual: np.ndarray, q_e: np.ndarray, qdot: np.ndarray,
               det) -> ModuleFit:
    """One module's fit over one fault-free run (arrays per control step: times, residual,
    tracking error, measured velocity; ``det``: its DetectorConfig), over its armed samples,
    against the detector's own stick indicator z, sample by sample."""
    armed = t >= det.arm_delay
    fit = ModuleFit(float(np.max(np.abs(residual[armed]))), ChannelFit(), ChannelFit())
    stick = StickIndicator(det.stick_speed, det.stick_memory)
    for k in range(t.size):
        z = stick.update(t[k] - t[k - 1] if k else 0.0, float(qdot[k]))
        if armed[k]:
            fit.residual.add(float(residual[k]), z)
            fit.tracking.add(float(q_e[k]), z)
    return fit


def _fits(variant: Variant) -> dict[str, ModuleFit]:
    scen = scenario_mod.from_dict(variant.raw)
    rec = runner.run(scen, plots=False).recorder
    return {m.hardware.name: module_fit(
                rec.times, rec.series(m.hardware.name, "residual"),
                rec.series(m.hardware.name, "q") - rec.series(m.hardware.name, "q_d"),
                rec.series(m.hardware.name, "qdot"), m.config.detector)
            for m in scen.modules}


def envelope_settings(fit: ModuleFit, det, ceiling: float) -> dict[str, float]:
    """Detector settings of ``method: envelope`` from a module's merged fit, with its
    commissioning margins (``det``: its DetectorConfig), the residual threshold capped at
    ``ceiling`` (the calibrated single threshold, already rounded up)."""
    res = fit.residual.envelope(det.commissioning_margin, det.commissioning_stick_margin)
    trk = fit.tracking.envelope(det.commissioning_tracking_margin,
                                det.commissioning_stick_margin)
    return {"threshold": round_up(min(res.c0, ceiling)),
            "stick_threshold": round_up(res.c1),
            "threshold_ceiling": ceiling,
            "tracking_threshold": round_up(trk.c0),
            "tracking_stick_threshold": round_up(trk.c1)}


def round_up(x: float, digits: int = 6) -> float:
    """``x`` rounded toward +inf to ``digits`` significant digits (a threshold, or a stick
    slope, which may be negative, must not shrink)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    scale = 10.0 ** (math.floor(math.log10(abs(x))) - digits + 1)
    return float(f"{math.ceil(x / scale) * scale:.{digits}g}")


def calibrate(raw: dict, *, margin: float = DEFAULT_MARGIN, workers: int = 2,
              **variant_options) -> dict:
    """Run the variants and return the calibration record (thresholds included)."""
    if not margin >= 1.0:
        raise scenario_mod.ConfigError(f"margin: must be >= 1, got {margin!r}")
    scen = scenario_mod.from_dict(fault_free(raw))  # validate before spending minutes
    runs = variants(raw, **variant_options)
    with ProcessPoolExecutor(max_workers=max(1, workers)) as pool:
        fits = list(pool.map(_fits, runs))
    names = [m["name"] for m in raw["modules"]]
    per_module = {n: {v.name: f[n].max_residual for v, f in zip(runs, fits, strict=True)}
                  for n in names}
    merged = {n: functools.reduce(ModuleFit.merge, (f[n] for f in fits)) for n in names}
    detectors = {m.hardware.name: m.config.detector for m in scen.modules}
    thresholds = {n: round_up(margin * max(per_module[n].values())) for n in names}
    return {
        "scenario": raw["name"],
        "margin": margin,
        "variants": [v.name for v in runs],
        "max_fault_free_residual_rad_s": per_module,
        "thresholds": thresholds,
        "envelopes": {n: envelope_settings(merged[n], detectors[n], thresholds[n])
                      for n in names},
    }


def write(record: dict, path: Path) -> None:
    header = ("# Detector thresholds from fault-free runs, written by `mrr calibrate`.\n"
              "# thresholds: margin x the largest |residual| over all variants (the paper's\n"
              "# test, method: threshold); envelopes: the envelope test's settings over the\n"
              "# same runs (method: envelope, the default; mrr_sim_bridge/calibration.py).\n")
    Path(path).write_text(header + yaml.safe_dump(record, sort_keys=False))
