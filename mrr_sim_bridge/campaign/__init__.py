"""Fault-scenario campaign: every controller and detector of :mod:`mrr_sim_bridge.baselines`
on one seeded matrix of runs, summarised in ``report.md`` with plots.

    mrr campaign [--quick] [--out results/campaign]

The package: :mod:`.matrix` (set-ups, fault cases, the matrix, scenario variants),
:mod:`.jobs` (one closed loop reduced to numbers; the process pool), :mod:`.statistics`
(the summary rows), :mod:`.report` (tables, findings, ``report.md``), :mod:`.plots`; here
:func:`run_campaign`, which puts them together, and :func:`main_summary`.

What is run (per set-up ``sec5`` = Section V chain, ``sec6`` = Section VI single module; per
control rate, 1 kHz and 200 Hz; per controller ours / pd / pid / computed_torque):

1. **Calibration** (fault-free): the variants of :func:`calibration.variants` — as written,
   torque-sensor noise x3 with other seeds, a payload added at half time — shortened to
   ``calibration_duration``. Every detector's threshold per module is ``margin`` x its
   largest armed |residual| over these runs, rounded up (``calibration.round_up``), for
   that set-up, rate and controller: each detector is calibrated the same way, on the same
   runs, including ours (the shipped threshold files are not used).
2. **Faulted runs**: every module in turn, ``K_tau`` dropped to each severity at a random
   onset (uniform in ``onset_range``), run until ``after_onset`` seconds after it.
3. **Self-commissioned runs** (``controller = ours_auto`` in the records): our controller and
   detector again on every faulted and fault-free run, every module on ``threshold: auto``
   (nothing calibrated), events later by :func:`.matrix.auto_shift` (whole trajectory
   periods covering the commissioning window, so each fault meets the same phase of the
   motion). Our detector's record is then its normalised statistic, threshold 1.
   **Calibrated-envelope runs** (``controller = ours_envelope``): our controller and detector
   again on every faulted, fault-free and sensor-fault run, every module on ``method:
   envelope`` with the envelope ``mrr calibrate`` would write, fitted on our controller's
   calibration runs of step 1 (:func:`calibration.module_fit`, merged over the variants;
   same margins as the module's commissioning), judged by the same normalised statistic.
   The ``ours`` rows are the paper's test: the single threshold, the other channels off.
4. **Fault-free runs** (for false alarms), other seeds than the calibration: ``payload``
   (a payload change at a random time, removed again later), ``offset_drift`` (every torque
   sensor's offset ramps to a random +-value in ``offset_range``, as 50 ms steps),
   ``noise`` (torque-sensor noise x5 and half the encoder resolution).

The reconfigured chains (``chain2/4/6``) take lambda of eq. (20) and the kappa entry's
adaptation rate of eq. (22) by the rate (:attr:`.matrix.Setup.gains_for_rate`,
:func:`.chains.gains_for_rate`); the paper's set-ups keep the paper's settings at every rate.
The report says which ran where.

The onsets, payloads, drifts and noise seeds are drawn once per case from ``seed`` and
shared by all controllers and rates (paired comparison). The detectors are passive, so all
four watch each closed loop; the controller changes the loop (tracking and what each
residual sees).

Definitions used in the report

* detection: the first armed sample at or after the onset with |r_i| > threshold_i on the
  faulted module; latency = its time - onset; missed: none before the run ends. Latency
  from observability: from the first moment the lost torque (1 - K_tau)|tau_c| reaches 20 %
  of the module's largest |tau_c| before the onset (0 if detected earlier).
* false alarms: alarm episodes (|r| > threshold, a new episode after 1 s below) on any
  module during fault-free simulated time: the fault-free runs and the part of faulted runs
  before the onset, armed samples only; per hour of that simulated time (chain level).
* isolation errors: faulted runs in which a *healthy* module's residual crossed its
  threshold after the onset (not counted as false alarms).
* tracking RMS: of q - q_d on the faulted joint, before the onset and from the onset on;
  K_tau error: |K_hat - K_tau| 5 s after the onset, from the module's own K_tau estimator
  (part of ours; it runs under every controller).

Jobs run in a ``ProcessPoolExecutor`` (2 workers by default), with a tqdm bar.
"""
from __future__ import annotations

import functools
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mrr_sim_bridge import calibration
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.campaign.jobs import (
    AUTO,
    ENVELOPE,
    NORMALISED,
    default_workers,
    job_cost,
    run_pool,
)
from mrr_sim_bridge.campaign.matrix import (
    CONTROLLER_LABEL,
    CONTROLLERS,
    DETECTOR_LABEL,
    DETECTORS,
    FULL,
    QUICK,
    SETUPS,
    FaultCase,
    Matrix,
    Setup,
    auto_shift,
    base_raw,
    drawn_cases,
    drawn_sensor_cases,
    fault_free_variant,
    with_auto,
    with_envelopes,
    with_rate,
    with_thresholds,
)
from mrr_sim_bridge.campaign.plots import write_plots
from mrr_sim_bridge.campaign.report import (
    ABS_TIE,
    TIE,
    findings,
    headline_table,
    isolation_section,
    method_rows,
    report_text,
)
from mrr_sim_bridge.campaign.statistics import summarise


@dataclass
class CampaignResult:
    matrix: Matrix
    thresholds: dict          # [setup][rate][controller][detector][module]
    runs: list[dict]          # every evaluation job's reduced result (sensor runs apart)
    summary: list[dict]       # one row per setup, rate, controller, detector
    wall_time_s: float
    paths: list[Path]
    sensor_runs: list[dict]   # the sensor-fault rows (ours only)


def run_name(index: int, spec: dict) -> str:
    """File name of an evaluation run's recording."""
    case = spec["case"]
    if not case:
        what = spec["kind"]
    elif "severity" in case:
        what = f"{case['module']}_k{case['severity']:g}_at{case['onset']:.2f}s"
    else:                                                   # a sensor-fault case
        what = f"{case['module']}_{case['kind']}_at{case['onset']:.2f}s"
    return (f"{index:04d}_{spec['setup']}_{spec['rate']:g}hz_{spec['controller']}_"
            f"{spec['kind']}_{what}.mcap")


def run_campaign(quick: bool, out: Path, *, matrix: Matrix | None = None, workers: int = 2,
                 progress: bool = True, plots: bool = True,
                 mcap_dir: Path | None = None) -> CampaignResult:
    """Calibrate every detector, run the matrix, write ``report.md`` (+ plots, runs.json);
    with ``mcap_dir``, every evaluation run as ``mcap_dir/<run_name>.mcap`` too (its name in
    the run's ``mcap`` entry)."""
    matrix = matrix or (QUICK if quick else FULL)
    out = Path(out)
    wall0 = time.perf_counter()
    rng = np.random.default_rng(matrix.seed)
    sensor_rng = np.random.default_rng(matrix.seed + 1)   # the actuator draws stay as before
    sensor_seed = 50_000
    bases = {s: base_raw(SETUPS[s]) for s in matrix.setups}
    cal_specs, eval_plan = [], []
    seed = 1000
    for s in matrix.setups:
        setup, base = SETUPS[s], bases[s]
        at_rate = functools.partial(with_rate, gains_for_rate=setup.gains_for_rate)
        cal_variants = calibration.variants(
            at_rate(base, matrix.rates[0], matrix.calibration_duration),
            seeds=matrix.calibration_seeds,
            payloads=setup.calibration_payloads[:matrix.calibration_payloads])
        cases = ([c for c in matrix.cases if c.setup == s] if matrix.cases is not None
                 else drawn_cases(matrix, s, base, rng))
        case_seeds = []
        for _ in cases:
            seed += 1
            case_seeds.append(seed)     # one noise seed per case, shared by rates/controllers
        free = []
        for kind in matrix.fault_free:
            for _ in range(matrix.fault_free_repeats):
                seed += 1
                free.append((kind, fault_free_variant(
                    at_rate(base, matrix.rates[0], matrix.fault_free_duration), kind, setup,
                    rng, seed)))
        controllers = [c for c in matrix.controllers
                       if setup.controllers is None or c in setup.controllers]
        shift = auto_shift(setup)
        sensor_cases = drawn_sensor_cases(matrix, s, base, sensor_rng)
        for rate in matrix.rates:
            for c in sensor_cases:
                sensor_seed += 1      # a counter of its own: the other seeds stay as before
                raw = at_rate(base, rate, c.onset + matrix.after_onset)
                raw["seed"] = sensor_seed
                raw["events"] = [c.event()]
                eval_plan.append({"phase": "evaluation", "setup": s, "rate": rate,
                                  "controller": "ours", "kind": "sensor",
                                  "case": {**asdict(c), "true_class": c.true_class},
                                  "raw": raw, "cost": job_cost(raw, "ours")})
            for ctrl in controllers:
                for v in cal_variants:
                    raw = at_rate(v.raw, rate, matrix.calibration_duration)
                    cal_specs.append({"phase": "calibration", "setup": s, "rate": rate,
                                      "controller": ctrl, "kind": v.name, "case": None,
                                      "raw": raw, "cost": job_cost(raw, ctrl)})
                for c, case_seed in zip(cases, case_seeds, strict=True):
                    raw = at_rate(base, rate, c.onset + matrix.after_onset)
                    raw["seed"] = case_seed
                    raw["events"] = [{"t": c.onset, "module": c.module,
                                      "actuator_effectiveness": c.severity}]
                    eval_plan.append({"phase": "evaluation", "setup": s, "rate": rate,
                                      "controller": ctrl, "kind": "fault", "case": asdict(c),
                                      "raw": raw, "cost": job_cost(raw, ctrl)})
                for kind, variant in free:
                    raw = at_rate(variant, rate, matrix.fault_free_duration)
                    eval_plan.append({"phase": "evaluation", "setup": s, "rate": rate,
                                      "controller": ctrl, "kind": kind, "case": None,
                                      "raw": raw, "cost": job_cost(raw, ctrl)})
                if ctrl == "ours" and matrix.auto:
                    eval_plan += auto_specs(eval_plan, s, rate, shift)
    if matrix.envelope:     # the settings are filled in once the calibration has run
        eval_plan += [{**spec, "controller": ENVELOPE} for spec in eval_plan
                      if spec["controller"] == "ours"]
    bar = None
    if progress:
        from tqdm import tqdm  # noqa: PLC0415 (tqdm: loaded only for a progress bar)

        bar = tqdm(total=len(cal_specs) + len(eval_plan), desc="campaign", unit="run",
                   mininterval=0.5, disable=not sys.stderr.isatty())   # a TTY only
    try:
        cal_results = run_pool(cal_specs, workers, bar)
        thresholds: dict = {}
        sources: dict = {}     # the calibration variant that set each threshold
        for r in cal_results:
            key = (r["setup"], r["rate"], r["controller"])
            cell = thresholds.setdefault(key[0], {}).setdefault(key[1], {}) \
                .setdefault(key[2], {})
            for d, per_module in r["max_residual"].items():
                for n, v in per_module.items():
                    if v >= cell.setdefault(d, {}).get(n, 0.0):
                        cell[d][n] = v
                        sources[(*key, d, n)] = r["kind"]
        for cell in (c for s in thresholds.values() for r in s.values() for c in r.values()):
            for per_module in cell.values():
                for n, v in per_module.items():
                    per_module[n] = calibration.round_up(matrix.margin * v)
        envelopes = calibrated_envelopes(cal_results, bases, thresholds)
        for spec in eval_plan:
            ctrl = spec["controller"]
            thr = thresholds[spec["setup"]][spec["rate"]]["ours" if ctrl in NORMALISED
                                                           else ctrl]
            spec["thresholds"] = thr
            if ctrl == ENVELOPE:
                spec["raw"] = with_envelopes(spec["raw"],
                                             envelopes[spec["setup"]][spec["rate"]])
            elif ctrl != AUTO:
                spec["raw"] = with_thresholds(spec["raw"], thr["ours"])
        if mcap_dir is not None:
            Path(mcap_dir).mkdir(parents=True, exist_ok=True)
            for i, spec in enumerate(eval_plan):
                spec["mcap"] = str(Path(mcap_dir) / run_name(i, spec))
        all_runs = run_pool(eval_plan, workers, bar)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    runs = [r for r in all_runs if r["kind"] != "sensor"]
    sensor_runs = [r for r in all_runs if r["kind"] == "sensor"]
    summary = summarise(runs, matrix)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "report.md", out / "runs.json", out / "thresholds.json",
             out / "envelopes.json"]
    (out / "runs.json").write_text(json.dumps(runs, indent=1) + "\n")
    (out / "sensor_runs.json").write_text(json.dumps(sensor_runs, indent=1) + "\n")
    (out / "thresholds.json").write_text(json.dumps(_str_keys(thresholds), indent=1) + "\n")
    (out / "envelopes.json").write_text(json.dumps(_str_keys(envelopes), indent=1) + "\n")
    if plots:
        paths += write_plots(runs, summary, matrix, out)
    sim_time = sum(r["duration_s"] for r in cal_results + all_runs)
    cpu = sum(r["wall_time_s"] for r in cal_results + all_runs)
    (out / "report.md").write_text(report_text(
        summary, runs, thresholds, matrix, sources=sources, envelopes=envelopes,
        quick=quick, wall=wall,
        sim_time=sim_time,
        cpu=cpu, n_jobs=len(cal_results) + len(all_runs), workers=workers,
        plots=[p.name for p in paths[4:]]) + "\n" + "\n".join(
            isolation_section(runs, sensor_runs, matrix)) + "\n")
    return CampaignResult(matrix, thresholds, runs, summary, wall, paths, sensor_runs)


def calibrated_envelopes(cal_results: list[dict], bases: dict[str, dict],
                         thresholds: dict) -> dict:
    """Per set-up and rate, every module's envelope settings (``mrr calibrate``'s, its
    :func:`calibration.envelope_settings`) from our controller's calibration runs, merged,
    capped at our detector's calibrated single threshold (``thresholds``)."""
    fits: dict = {}
    for r in cal_results:
        if "fits" in r:
            cell = fits.setdefault(r["setup"], {}).setdefault(r["rate"], {})
            for n, f in r["fits"].items():
                cell[n] = cell[n].merge(f) if n in cell else f
    out: dict = {}
    for s, per_rate in fits.items():
        detectors = {m.hardware.name: m.config.detector
                     for m in scenario_mod.from_dict(bases[s]).modules}
        out[s] = {rate: {n: calibration.envelope_settings(
                             f, detectors[n], thresholds[s][rate]["ours"]["ours"][n])
                         for n, f in cell.items()} for rate, cell in per_rate.items()}
    return out


def auto_specs(plan: list[dict], setup: str, rate: float, shift: float) -> list[dict]:
    """The runs of our controller and detector with every module on ``threshold: auto``:
    each of this set-up's and rate's runs of our controller again, events ``shift`` later."""
    out = []
    for spec in plan:
        if (spec["setup"], spec["rate"], spec["controller"]) != (setup, rate, "ours"):
            continue
        raw = with_auto(spec["raw"], shift)
        case = None if spec["case"] is None else {**spec["case"],
                                                  "onset": spec["case"]["onset"] + shift}
        out.append({**spec, "controller": AUTO, "case": case, "raw": raw,
                    "cost": job_cost(raw, "ours")})
    return out


def _str_keys(d):
    return {str(k): _str_keys(v) for k, v in d.items()} if isinstance(d, dict) else d


def main_summary(result: CampaignResult) -> str:
    """The console summary of ``mrr campaign``: the headline tables."""
    lines = []
    for s in result.matrix.setups:
        for rate in result.matrix.rates:
            rows = method_rows(result.summary, s, rate)
            if rows:
                lines.append(f"\n{s} @ {rate:g} Hz")
                lines += headline_table(result.summary, s, rate)
    lines += ["", *isolation_section(result.runs, result.sensor_runs, result.matrix)]
    lines.append(f"\ncampaign: {len(result.runs) + len(result.sensor_runs)} evaluation runs in "
                 f"{result.wall_time_s:.0f} s wall")
    return "\n".join(lines)


__all__ = ["ABS_TIE", "CONTROLLERS", "CONTROLLER_LABEL", "DETECTORS", "DETECTOR_LABEL", "FULL",
           "QUICK", "SETUPS", "TIE", "CampaignResult", "FaultCase", "Matrix", "Setup",
           "base_raw", "default_workers", "fault_free_variant", "findings", "headline_table",
           "main_summary", "method_rows", "report_text", "run_campaign", "run_name", "summarise",
           "with_rate", "with_thresholds", "write_plots"]
