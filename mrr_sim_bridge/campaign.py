"""Fault-scenario campaign: every controller and detector of :mod:`mrr_sim_bridge.baselines`
on one seeded matrix of runs, summarised in ``report.md`` with plots.

    mrr campaign [--quick] [--out results/campaign]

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
3. **Fault-free runs** (for false alarms), other seeds than the calibration: ``payload``
   (a payload change at a random time, removed again later), ``offset_drift`` (every torque
   sensor's offset ramps to a random +-value in ``offset_range``, as 50 ms steps),
   ``noise`` (torque-sensor noise x5 and half the encoder resolution).

The onsets, payloads, drifts and noise seeds are drawn once per case from ``seed`` and
shared by all controllers and rates (paired comparison). The detectors are passive, so all
four watch each closed loop; the controller changes the loop (tracking and what each
residual sees).

Definitions used in the report

* detection: the first armed sample at or after the onset with |r_i| > threshold_i on the
  faulted module; latency = its time - onset; missed: none before the run ends.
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

import copy
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from mrr_sim_bridge import baselines, calibration
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.report import save_figure
from mrr_sim_bridge.scenario_files import resolve_config

DETECTORS = baselines.DETECTORS
CONTROLLERS = baselines.CONTROLLERS
DETECTOR_LABEL = {"ours": "ours (velocity observer)", "paper_observer": "paper observer "
                  "(sign, Euler)", "tracking_error": "tracking-error threshold",
                  "gmo": "GMO (centralised)"}
CONTROLLER_LABEL = {"ours": "ours (adaptive)", "pd": "PD (eq. 21, no adaptation)",
                    "pid": "PID", "computed_torque": "computed torque (centralised)"}


@dataclass(frozen=True)
class Setup:
    """One chain of the campaign and the ranges its random cases are drawn from."""

    scenario: str                       # name under config/scenarios or a path
    calibration_payloads: tuple[float, ...]
    payload_range: tuple[float, float]  # kg added in the payload variant
    offset_range: tuple[float, float]   # |final offset| of the drift variant [N m]
    onset_range: tuple[float, float]


SETUPS = {
    "sec5": Setup("paper_sec5", (1.0, 2.0), (0.5, 3.0), (1.0, 4.0), (3.0, 12.0)),
    "sec6": Setup("paper_sec6", (0.5, 1.0), (0.25, 1.5), (0.05, 0.3), (2.0, 8.0)),
}


@dataclass(frozen=True)
class FaultCase:
    setup: str
    module: str
    severity: float
    onset: float


@dataclass(frozen=True)
class Matrix:
    """The campaign's matrix; :data:`FULL` and :data:`QUICK` are the two presets."""

    setups: tuple[str, ...] = ("sec5", "sec6")
    rates: tuple[float, ...] = (1000.0, 200.0)
    controllers: tuple[str, ...] = CONTROLLERS
    severities: tuple[float, ...] = (0.8, 0.6, 0.4, 0.2)
    repeats: dict = field(default_factory=lambda: {"sec5": 3, "sec6": 5})
    after_onset: float = 8.0
    fault_free: tuple[str, ...] = ("payload", "offset_drift", "noise")
    fault_free_repeats: int = 3
    fault_free_duration: float = 30.0
    calibration_duration: float = 30.0
    calibration_seeds: int = 2
    calibration_payloads: int = 2       # how many of the set-up's calibration payloads
    margin: float = calibration.DEFAULT_MARGIN
    onset_range: tuple[float, float] | None = None   # None: the set-up's
    cases: tuple[FaultCase, ...] | None = None       # explicit fault cases instead of drawn
    seed: int = 0


FULL = Matrix()
QUICK = Matrix(severities=(0.8, 0.4), repeats={"sec5": 1, "sec6": 1}, after_onset=5.0,
               fault_free_repeats=1, fault_free_duration=10.0, calibration_duration=8.0,
               calibration_seeds=1, calibration_payloads=1, onset_range=(2.0, 4.0))


# --------------------------------------------------------------------------- scenarios
def base_raw(setup: Setup) -> dict:
    """The set-up's scenario file without its faults and threshold file."""
    raw = scenario_mod.load_raw(resolve_config(setup.scenario))
    raw = calibration.fault_free(raw)
    raw.pop("evaluation", None)
    return raw


def with_rate(raw: dict, rate: float, duration: float) -> dict:
    out = copy.deepcopy(raw)
    out["control_rate"] = float(rate)
    out["duration"] = float(duration)
    return out


def with_thresholds(raw: dict, thresholds: dict[str, float]) -> dict:
    out = copy.deepcopy(raw)
    for m in out["modules"]:
        m.setdefault("detector", {})["threshold"] = float(thresholds[m["name"]])
    return out


def fault_free_variant(raw: dict, kind: str, setup: Setup, rng: np.random.Generator,
                       seed: int) -> dict:
    """One fault-free evaluation run of ``kind`` (payload / offset_drift / noise)."""
    out = copy.deepcopy(raw)
    out["seed"] = int(seed)
    duration = float(out["duration"])
    events = list(out.get("events", []))
    if kind == "payload":
        m0 = float(out.get("payload_mass", 0.0))
        added = float(rng.uniform(*setup.payload_range))
        t_on = float(rng.uniform(0.2, 0.5)) * duration
        t_off = float(rng.uniform(0.65, 0.9)) * duration
        events += [{"t": round(t_on, 3), "payload_mass": m0 + added},
                   {"t": round(t_off, 3), "payload_mass": m0}]
    elif kind == "offset_drift":
        start = float(rng.uniform(0.1, 0.3)) * duration
        ramp = float(rng.uniform(0.3, 0.5)) * duration
        for m in out["modules"]:
            mu0 = float(m.get("torque_sensor", {}).get("offset", 0.0))
            final = float(rng.uniform(*setup.offset_range)) * float(rng.choice([-1.0, 1.0]))
            steps = max(1, int(ramp / 0.05))
            events += [{"t": round(start + k * ramp / steps, 4), "module": m["name"],
                        "torque_sensor_offset": mu0 + final * k / steps}
                       for k in range(1, steps + 1)]
    elif kind == "noise":
        for m in out["modules"]:
            sensor = m.setdefault("torque_sensor", {})
            std = float(sensor.get("noise_std", 0.0))
            sensor["noise_std"] = 5.0 * std if std > 0.0 else 0.1
            enc = m.setdefault("encoder", {})
            cpr = int(enc.get("counts_per_rev", 1_048_576))
            if cpr:
                enc["counts_per_rev"] = max(1, cpr // 2)
    else:
        raise ValueError(f"fault-free variant: unknown kind {kind!r}")
    out["events"] = sorted(events, key=lambda e: e["t"])
    return out


# --------------------------------------------------------------------------- jobs
def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def _job(spec: dict) -> dict:
    """Run one closed loop (in a worker) and reduce it to the numbers the report needs."""
    scen = scenario_mod.from_dict(spec["raw"])
    trace = baselines.simulate(scen, spec["controller"], detectors=DETECTORS)
    t = trace.t
    names = list(trace.names)
    arm = scen.modules[0].config.detector.arm_delay
    armed = t >= t[0] + arm
    out = {k: spec[k] for k in ("phase", "setup", "rate", "controller", "kind", "case")}
    out["wall_time_s"] = trace.wall_time
    out["duration_s"] = scen.duration
    if spec["phase"] == "calibration":
        out["max_residual"] = {d: {n: float(np.max(np.abs(r[armed, i])))
                                   for i, n in enumerate(names)}
                               for d, r in trace.residuals.items()}
        return out
    thresholds = spec["thresholds"]
    err = trace.q - trace.q_d
    det: dict[str, dict] = {}
    if spec["kind"] == "fault":
        case = spec["case"]
        j = names.index(case["module"])
        onset = case["onset"]
        pre = armed & (t < onset)
        post = armed & (t >= onset)
        out["fault_free_time_s"] = max(0.0, onset - arm)
        for d, r in trace.residuals.items():
            thr = [thresholds[d][n] for n in names]
            alarms = sum(len(baselines.alarm_episodes(t, r[:, i], thr[i], pre))
                         for i in range(len(names)))
            hit = np.flatnonzero(post & (np.abs(r[:, j]) > thr[j]))
            isolation = any(np.any(post & (np.abs(r[:, i]) > thr[i]))
                            for i in range(len(names)) if i != j)
            det[d] = {"false_alarms": alarms,
                      "latency_s": float(t[hit[0]] - onset) if hit.size else None,
                      "isolation_error": bool(isolation),
                      "margin": float(thr[j] / np.max(np.abs(r[pre, j]))) if pre.any() else None}
        before, after = t < onset, t >= onset
        out["rms_before_rad"] = _rms(err[before, j])
        out["rms_after_rad"] = _rms(err[after, j])
        out["max_after_rad"] = float(np.max(np.abs(err[after, j])))
        idx = int(np.searchsorted(t, onset + 5.0))
        out["k_error_5s"] = (float(abs(trace.k_hat[idx, j] - case["severity"]))
                             if idx < t.size else None)
    else:
        out["fault_free_time_s"] = float(t[-1] - t[0] - arm)
        for d, r in trace.residuals.items():
            thr = [thresholds[d][n] for n in names]
            det[d] = {"false_alarms": sum(len(baselines.alarm_episodes(t, r[:, i], thr[i], armed))
                                          for i in range(len(names)))}
        out["rms_rad"] = _rms(err)
    out["detectors"] = det
    return out


def _pool_map(specs: list[dict], workers: int, bar) -> list[dict]:
    """Run the jobs, longest first, on ``workers`` processes (in-process for workers <= 1)."""
    order = sorted(range(len(specs)), key=lambda k: -specs[k]["cost"])
    results: list[dict | None] = [None] * len(specs)
    if workers <= 1:
        for k in order:
            results[k] = _job(specs[k])
            if bar is not None:
                bar.update(1)
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(_job, specs[k]): k for k in order}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            if bar is not None:
                bar.update(1)
    return results


def _cost(raw: dict, controller: str) -> float:
    """Rough relative cost of a job (for scheduling only)."""
    n = len(raw["modules"])
    per_s = float(raw["control_rate"]) * (2.0 * n + 3.0) + 2000.0 * n
    return float(raw["duration"]) * per_s * (1.2 if controller == "computed_torque" else 1.0)


def _drawn_cases(matrix: Matrix, setup_key: str, raw: dict, rng: np.random.Generator
                 ) -> list[FaultCase]:
    setup = SETUPS[setup_key]
    lo, hi = matrix.onset_range or setup.onset_range
    cases = []
    for m in raw["modules"]:
        for sev in matrix.severities:
            for _ in range(matrix.repeats.get(setup_key, 1)):
                cases.append(FaultCase(setup_key, m["name"], float(sev),
                                       round(float(rng.uniform(lo, hi)), 3)))
    return cases


# --------------------------------------------------------------------------- the campaign
@dataclass
class CampaignResult:
    matrix: Matrix
    thresholds: dict          # [setup][rate][controller][detector][module]
    runs: list[dict]          # every evaluation job's reduced result
    summary: list[dict]       # one row per setup, rate, controller, detector
    wall_time_s: float
    paths: list[Path]


def run_campaign(quick: bool, out: Path, *, matrix: Matrix | None = None, workers: int = 2,
                 progress: bool = True, plots: bool = True) -> CampaignResult:
    """Calibrate every detector, run the matrix, write ``report.md`` (+ plots, runs.json)."""
    matrix = matrix or (QUICK if quick else FULL)
    out = Path(out)
    wall0 = time.perf_counter()
    rng = np.random.default_rng(matrix.seed)
    bases = {s: base_raw(SETUPS[s]) for s in matrix.setups}
    cal_specs, eval_plan = [], []
    seed = 1000
    for s in matrix.setups:
        setup, base = SETUPS[s], bases[s]
        cal_variants = calibration.variants(
            with_rate(base, matrix.rates[0], matrix.calibration_duration),
            seeds=matrix.calibration_seeds,
            payloads=setup.calibration_payloads[:matrix.calibration_payloads])
        cases = ([c for c in matrix.cases if c.setup == s] if matrix.cases is not None
                 else _drawn_cases(matrix, s, base, rng))
        case_seeds = []
        for _ in cases:
            seed += 1
            case_seeds.append(seed)     # one noise seed per case, shared by rates/controllers
        free = []
        for kind in matrix.fault_free:
            for _ in range(matrix.fault_free_repeats):
                seed += 1
                free.append((kind, fault_free_variant(
                    with_rate(base, matrix.rates[0], matrix.fault_free_duration), kind, setup,
                    rng, seed)))
        for rate in matrix.rates:
            for ctrl in matrix.controllers:
                for v in cal_variants:
                    raw = with_rate(v.raw, rate, matrix.calibration_duration)
                    cal_specs.append({"phase": "calibration", "setup": s, "rate": rate,
                                      "controller": ctrl, "kind": v.name, "case": None,
                                      "raw": raw, "cost": _cost(raw, ctrl)})
                for c, case_seed in zip(cases, case_seeds, strict=True):
                    raw = with_rate(base, rate, c.onset + matrix.after_onset)
                    raw["seed"] = case_seed
                    raw["events"] = [{"t": c.onset, "module": c.module,
                                      "actuator_effectiveness": c.severity}]
                    eval_plan.append({"phase": "evaluation", "setup": s, "rate": rate,
                                      "controller": ctrl, "kind": "fault", "case": asdict(c),
                                      "raw": raw, "cost": _cost(raw, ctrl)})
                for kind, variant in free:
                    raw = with_rate(variant, rate, matrix.fault_free_duration)
                    eval_plan.append({"phase": "evaluation", "setup": s, "rate": rate,
                                      "controller": ctrl, "kind": kind, "case": None,
                                      "raw": raw, "cost": _cost(raw, ctrl)})
    bar = None
    if progress:
        from tqdm import tqdm  # noqa: PLC0415 (tqdm: loaded only for a progress bar)

        bar = tqdm(total=len(cal_specs) + len(eval_plan), desc="campaign", unit="run",
                   mininterval=0.5)
    try:
        cal_results = _pool_map(cal_specs, workers, bar)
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
        for spec in eval_plan:
            thr = thresholds[spec["setup"]][spec["rate"]][spec["controller"]]
            spec["thresholds"] = thr
            spec["raw"] = with_thresholds(spec["raw"], thr["ours"])
        runs = _pool_map(eval_plan, workers, bar)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - wall0
    summary = summarise(runs, matrix)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "report.md", out / "runs.json", out / "thresholds.json"]
    (out / "runs.json").write_text(json.dumps(runs, indent=1) + "\n")
    (out / "thresholds.json").write_text(json.dumps(_str_keys(thresholds), indent=1) + "\n")
    if plots:
        paths += write_plots(runs, summary, matrix, out)
    sim_time = sum(r["duration_s"] for r in cal_results + runs)
    cpu = sum(r["wall_time_s"] for r in cal_results + runs)
    (out / "report.md").write_text(report_text(
        summary, runs, thresholds, matrix, sources=sources, quick=quick, wall=wall,
        sim_time=sim_time,
        cpu=cpu, n_jobs=len(cal_results) + len(runs), workers=workers,
        plots=[p.name for p in paths[3:]]))
    return CampaignResult(matrix, thresholds, runs, summary, wall, paths)


def _str_keys(d):
    return {str(k): _str_keys(v) for k, v in d.items()} if isinstance(d, dict) else d


# --------------------------------------------------------------------------- summary
def _pct(values: list[float], q: float) -> float | None:
    return float(np.percentile(values, q)) if values else None


def _median(values) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def summarise(runs: list[dict], matrix: Matrix) -> list[dict]:
    """One row per (setup, rate, controller, detector)."""
    rows = []
    groups: dict[tuple, list[dict]] = {}
    for r in runs:
        groups.setdefault((r["setup"], r["rate"], r["controller"]), []).append(r)
    for (s, rate, ctrl), rs in groups.items():
        faults = [r for r in rs if r["kind"] == "fault"]
        free_time = sum(r["fault_free_time_s"] for r in rs)
        for d in DETECTORS:
            lat = [r["detectors"][d]["latency_s"] for r in faults]
            hits = [v for v in lat if v is not None]
            fa = sum(r["detectors"][d]["false_alarms"] for r in rs)
            fa_kind = {k: sum(r["detectors"][d]["false_alarms"] for r in rs if r["kind"] == k)
                       for k in ("fault", *matrix.fault_free)}
            by_sev = {}
            for sev in sorted({r["case"]["severity"] for r in faults}):
                sl = [r["detectors"][d]["latency_s"] for r in faults
                      if r["case"]["severity"] == sev]
                sh = [v for v in sl if v is not None]
                by_sev[sev] = {"rate": len(sh) / len(sl), "median_ms": _ms(_median(sh))}
            rows.append({
                "setup": s, "rate": rate, "controller": ctrl, "detector": d,
                "faults": len(faults), "detected": len(hits),
                "detection_rate": len(hits) / len(faults) if faults else None,
                "missed": len(faults) - len(hits),
                "median_latency_ms": _ms(_median(hits)),
                "p95_latency_ms": _ms(_pct(hits, 95.0)),
                "false_alarms": fa, "fault_free_hours": free_time / 3600.0,
                "false_alarms_per_hour": fa / (free_time / 3600.0) if free_time > 0 else None,
                "false_alarms_by_kind": fa_kind,
                "isolation_errors": sum(r["detectors"][d]["isolation_error"] for r in faults),
                "rms_before_mrad": _mrad(_median([r["rms_before_rad"] for r in faults])),
                "rms_after_mrad": _mrad(_median([r["rms_after_rad"] for r in faults])),
                "max_after_mrad": _mrad(_median([r["max_after_rad"] for r in faults])),
                "k_error": _median([r["k_error_5s"] for r in faults]),
                "by_severity": by_sev,
            })
    return rows


def _ms(x):
    return None if x is None else 1e3 * x


def _mrad(x):
    return None if x is None else 1e3 * x


def method_rows(summary: list[dict], setup: str, rate: float) -> list[tuple[str, dict]]:
    """The headline's methods: our controller with each detector, each baseline controller
    with our detector, and the fully centralised pair."""
    cell = {(r["controller"], r["detector"]): r for r in summary
            if r["setup"] == setup and r["rate"] == rate}
    out = []
    for label, key in (("ours", ("ours", "ours")),
                       ("paper observer (sign, Euler)", ("ours", "paper_observer")),
                       ("tracking-error threshold", ("ours", "tracking_error")),
                       ("GMO (centralised)", ("ours", "gmo")),
                       ("PD, eq. (21) w/o adaptation", ("pd", "ours")),
                       ("PID", ("pid", "ours")),
                       ("computed torque (centralised)", ("computed_torque", "ours")),
                       ("computed torque + GMO (all centralised)", ("computed_torque", "gmo"))):
        if key in cell:
            out.append((label, cell[key]))
    return out


def _f(x, fmt="{:.3g}", none="–"):
    return none if x is None else fmt.format(x)


def headline_table(summary: list[dict], setup: str, rate: float) -> list[str]:
    lines = ["| method (controller / detector) | detection rate | median latency ms | "
             "p95 latency ms | false alarms /h | missed | isolation errors | "
             "RMS before mrad | RMS after mrad | K̂_τ error |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for label, r in method_rows(summary, setup, rate):
        lines.append(
            f"| {label} | {r['detected']}/{r['faults']} ({_f(r['detection_rate'], '{:.0%}')})"
            f" | {_f(r['median_latency_ms'], '{:.0f}')} | {_f(r['p95_latency_ms'], '{:.0f}')} "
            f"| {_f(r['false_alarms_per_hour'], '{:.0f}')} ({r['false_alarms']} in "
            f"{60 * r['fault_free_hours']:.0f} min) | {r['missed']} | {r['isolation_errors']} "
            f"| {_f(r['rms_before_mrad'], '{:.3f}')} | {_f(r['rms_after_mrad'], '{:.3f}')} "
            f"| {_f(r['k_error'], '{:.3f}')} |")
    return lines


TIE = 0.10  # relative difference below which two continuous figures count as a tie


# differences below these absolute amounts are ties too
ABS_TIE = {"median_latency_ms": 2.0, "p95_latency_ms": 2.0, "rms_before_mrad": 0.005,
           "rms_after_mrad": 0.005, "k_error": 0.01}


def _better(theirs, mine, higher_better: bool, continuous: bool, abs_tie: float = 0.0
            ) -> bool | None:
    """True/False when one is better, None for a tie or a missing figure."""
    if theirs is None or mine is None:
        return None
    if continuous and (abs(theirs - mine) <= TIE * max(abs(theirs), abs(mine))
                       or abs(theirs - mine) <= abs_tie):
        return None
    if theirs == mine:
        return None
    return theirs > mine if higher_better else theirs < mine


def findings(summary: list[dict], matrix: Matrix) -> tuple[list[str], list[str]]:
    """Plain sentences: where a baseline beats ours, and where ours is ahead. Detectors are
    compared on our controller's loop (detection figures), controllers with our detector in
    their loop (tracking, K_tau, and how well our detector does there). Differences within
    10 % (or below :data:`ABS_TIE`) count as ties and are not listed."""
    detector_checks = [("detection rate", "detection_rate", True, True, "{:.0%}"),
                       ("median latency", "median_latency_ms", False, True, "{:.0f} ms"),
                       ("p95 latency", "p95_latency_ms", False, True, "{:.0f} ms"),
                       ("false alarms", "false_alarms_per_hour", False, False, "{:.0f}/h"),
                       ("isolation errors", "isolation_errors", False, False, "{:d}")]
    controller_checks = [
        ("tracking RMS before the fault", "rms_before_mrad", False, True, "{:.3f} mrad"),
        ("tracking RMS after the fault", "rms_after_mrad", False, True, "{:.3f} mrad"),
        ("K̂_τ error", "k_error", False, True, "{:.3f}"),
        ("detection rate of our detector in its loop", "detection_rate", True, True,
         "{:.0%}"),
        ("false alarms of our detector in its loop", "false_alarms_per_hour", False, False,
         "{:.0f}/h")]
    loses, wins = [], []
    for s in matrix.setups:
        for rate in matrix.rates:
            rows = method_rows(summary, s, rate)
            if not rows:
                continue
            ours = rows[0][1]
            where = f"{s} @ {rate:g} Hz"
            for label, r in rows[1:]:
                is_detector = r["controller"] == "ours"
                both = r["controller"] != "ours" and r["detector"] != "ours"
                checks = (detector_checks + controller_checks[:3] if both
                          else detector_checks if is_detector else controller_checks)
                for what, key, higher_better, continuous, fmt in checks:
                    if "latency" in key and (r["detection_rate"] or 0) < (
                            ours["detection_rate"] or 0):
                        continue   # a faster median over fewer detections is no win
                    better = _better(r[key], ours[key], higher_better, continuous,
                                     ABS_TIE.get(key, 0.0))
                    if better is None:
                        continue
                    text = (f"{where}: **{label}** {'beats' if better else 'is behind'} ours "
                            f"on {what}: {fmt.format(r[key])} vs {fmt.format(ours[key])}")
                    (loses if better else wins).append(text)
    return loses, wins


def report_text(summary, runs, thresholds, matrix: Matrix, *, quick: bool, wall: float,
                sim_time: float, cpu: float, n_jobs: int, workers: int, plots: list[str],
                sources: dict | None = None) -> str:
    lines = ["# Campaign: ours vs baselines", "",
             f"{'Quick' if quick else 'Full'} matrix; {n_jobs} runs ({sim_time:.0f} s "
             f"simulated, {cpu:.0f} s of closed-loop CPU) in **{wall:.0f} s wall** on "
             f"{workers} worker processes. Generated by `mrr campaign"
             f"{' --quick' if quick else ''}` (`mrr_sim_bridge/campaign.py`, definitions in "
             "its docstring; methods in `mrr_sim_bridge/baselines.py`).", "",
             f"Matrix: set-ups {', '.join(matrix.setups)}; control rates "
             f"{', '.join(f'{r:g} Hz' for r in matrix.rates)}; controllers "
             f"{', '.join(matrix.controllers)}; severities K_τ ∈ "
             f"{{{', '.join(f'{s:g}' for s in matrix.severities)}}}"
             + (" (explicit cases)" if matrix.cases is not None else
                ", every module, " + ", ".join(f"{n} random onsets ({k})" for k, n
                                               in matrix.repeats.items()) + " each")
             + f", {matrix.after_onset:g} s after the onset; fault-free runs "
             f"{', '.join(matrix.fault_free)} x {matrix.fault_free_repeats} of "
             f"{matrix.fault_free_duration:g} s; thresholds = {matrix.margin:g} x fault-free "
             f"max over {matrix.calibration_duration:g} s calibration runs, per set-up, rate "
             f"and controller. Seed {matrix.seed}.", ""]
    lines += ["Methods: the detectors are compared on our controller's closed loop; the "
              "baseline controllers with our detector (recalibrated on their loop). RMS = "
              "median over faulted runs of the faulted joint's tracking RMS; latency over "
              "detected faults; K̂_τ error = median |K̂_τ − K_τ| 5 s after the onset (our "
              "module's estimator).", ""]
    for s in matrix.setups:
        for rate in matrix.rates:
            if not method_rows(summary, s, rate):
                continue
            title = {"sec5": "Section V chain (3 modules)", "sec6": "Section VI module"}[s]
            lines += [f"## {title}, {rate:g} Hz", ""] + headline_table(summary, s, rate) + [""]
    loses, wins = findings(summary, matrix)
    lines += ["## Where a baseline beats ours", ""]
    lines += [f"- {x}" for x in loses] or ["- nowhere in this matrix"]
    lines += ["", "## Where ours is ahead", ""]
    lines += [f"- {x}" for x in wins] or ["- nowhere in this matrix"]
    lines += ["", "## Detection rate and median latency by severity (our controller)", "",
              "| set-up | rate | detector | " + " | ".join(
                  f"K_τ={s:g}" for s in matrix.severities) + " |",
              "|---|---|---|" + "---|" * len(matrix.severities)]
    for r in summary:
        if r["controller"] != "ours":
            continue
        cells = []
        for sev in matrix.severities:
            b = r["by_severity"].get(float(sev))
            cells.append("–" if b is None else
                         f"{b['rate']:.0%}, {_f(b['median_ms'], '{:.0f}')} ms")
        lines.append(f"| {r['setup']} | {r['rate']:g} | {r['detector']} | "
                     + " | ".join(cells) + " |")
    lines += ["", "## False alarms by fault-free condition (every controller × detector)", "",
              "Alarm episodes; `before onset` = the fault-free part of the faulted runs.", "",
              "| set-up | rate | controller | detector | before onset | "
              + " | ".join(matrix.fault_free) + " | per hour |",
              "|---|---|---|---|---|" + "---|" * len(matrix.fault_free) + "---|"]
    for r in summary:
        k = r["false_alarms_by_kind"]
        lines.append(f"| {r['setup']} | {r['rate']:g} | {r['controller']} | {r['detector']} | "
                     f"{k.get('fault', 0)} | "
                     + " | ".join(str(k.get(x, 0)) for x in matrix.fault_free)
                     + f" | {_f(r['false_alarms_per_hour'], '{:.0f}')} |")
    lines += ["", "## Full grid: detection rate / false alarms per hour", "",
              "| set-up | rate | controller | " + " | ".join(DETECTORS) + " |",
              "|---|---|---|" + "---|" * len(DETECTORS)]
    cells: dict[tuple, dict] = {}
    for r in summary:
        cells.setdefault((r["setup"], r["rate"], r["controller"]), {})[r["detector"]] = r
    for (s, rate, ctrl), per in cells.items():
        lines.append(f"| {s} | {rate:g} | {ctrl} | " + " | ".join(
            f"{_f(per[d]['detection_rate'], '{:.0%}')} / "
            f"{_f(per[d]['false_alarms_per_hour'], '{:.0f}')}" for d in DETECTORS) + " |")
    lines += ["", "## Calibrated thresholds", "",
              "Units: ours and paper observer rad/s, tracking error rad, GMO N·m (joint side). "
              "In brackets: the calibration run whose residual set the threshold.",
              "", "| set-up | rate | controller | detector | per module |",
              "|---|---|---|---|---|"]
    sources = sources or {}
    for s, per_rate in thresholds.items():
        for rate, per_ctrl in per_rate.items():
            for ctrl, per_det in per_ctrl.items():
                for d, per_mod in per_det.items():
                    lines.append(f"| {s} | {rate:g} | {ctrl} | {d} | " + ", ".join(
                        f"{n} {v:.4g} ({sources.get((s, rate, ctrl, d, n), '?')})"
                        for n, v in per_mod.items()) + " |")
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    lines += ["", "Per-run numbers: `runs.json`; thresholds: `thresholds.json`.", ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- plots
def write_plots(runs: list[dict], summary: list[dict], matrix: Matrix, out: Path) -> list[Path]:
    """Latency distributions, false-alarm counts and tracking RMS per method (Agg PNGs)."""
    import matplotlib  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    cells = [(s, r) for s in matrix.setups for r in matrix.rates
             if any(x["setup"] == s and x["rate"] == r for x in runs)]
    paths = []
    ncol = len(cells)

    fig, axes = plt.subplots(1, ncol, figsize=(4.2 * ncol, 4.0), squeeze=False)
    for ax, (s, rate) in zip(axes[0], cells, strict=True):
        data, labels = [], []
        for d in DETECTORS:
            lat = [1e3 * x["detectors"][d]["latency_s"] for x in runs
                   if x["setup"] == s and x["rate"] == rate and x["controller"] == "ours"
                   and x["kind"] == "fault" and x["detectors"][d]["latency_s"] is not None]
            n = sum(1 for x in runs if x["setup"] == s and x["rate"] == rate
                    and x["controller"] == "ours" and x["kind"] == "fault")
            data.append(lat or [np.nan])
            labels.append(f"{d}\n{len(lat)}/{n}")
        for k, lat in enumerate(data):
            jitter = np.linspace(-0.15, 0.15, len(lat)) if len(lat) > 1 else [0.0]
            ax.scatter(k + 1 + np.asarray(jitter), lat, s=10, alpha=0.6)
        ax.boxplot([[v for v in x if np.isfinite(v)] or [np.nan] for x in data],
                   showfliers=False)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_yscale("log")
        ax.set(title=f"{s} @ {rate:g} Hz", ylabel="detection latency [ms]")
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("Detection latency per detector (our controller; detected/faults)")
    paths.append(save_figure(fig, out / "latency.png"))

    fig, axes = plt.subplots(1, ncol, figsize=(4.6 * ncol, 4.6), squeeze=False)
    kinds = ("fault", *matrix.fault_free)
    for ax, (s, rate) in zip(axes[0], cells, strict=True):
        rows = [r for r in summary if r["setup"] == s and r["rate"] == rate]
        rows.sort(key=lambda r: (DETECTORS.index(r["detector"]),
                                 CONTROLLERS.index(r["controller"])))
        bottom = np.zeros(len(rows))
        for kind in kinds:
            vals = np.array([r["false_alarms_by_kind"].get(kind, 0) for r in rows], float)
            ax.bar(range(len(rows)), vals, bottom=bottom,
                   label="before onset" if kind == "fault" else kind)
            bottom += vals
        ax.set_xticks(range(len(rows)), [f"{r['detector']} / {r['controller']}"
                                         for r in rows], fontsize=6, rotation=90)
        hours = max((r["fault_free_hours"] for r in rows), default=0.0)
        ax.set(title=f"{s} @ {rate:g} Hz ({60 * hours:.0f} fault-free min each)",
               ylabel="false-alarm episodes", ylim=(0, max(1.0, 1.15 * bottom.max())))
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("False alarms per detector / controller")
    paths.append(save_figure(fig, out / "false_alarms.png"))

    fig, axes = plt.subplots(1, ncol, figsize=(4.2 * ncol, 4.0), squeeze=False)
    for ax, (s, rate) in zip(axes[0], cells, strict=True):
        ctrls = [c for c in matrix.controllers
                 if any(x["controller"] == c and x["setup"] == s for x in runs)]
        for k, c in enumerate(ctrls):
            rs = [x for x in runs if x["setup"] == s and x["rate"] == rate
                  and x["controller"] == c and x["kind"] == "fault"]
            for off, key, colour in ((-0.18, "rms_before_rad", "C0"),
                                     (0.18, "rms_after_rad", "C3")):
                vals = [1e3 * x[key] for x in rs if x[key] is not None]
                if vals:
                    ax.boxplot([vals], positions=[k + off], widths=0.3, showfliers=False,
                               boxprops={"color": colour}, medianprops={"color": colour})
        ax.set_xticks(range(len(ctrls)), ctrls, fontsize=7)
        ax.set_yscale("log")
        ax.set(title=f"{s} @ {rate:g} Hz", ylabel="faulted joint RMS [mrad]")
        ax.plot([], [], color="C0", label="before onset")
        ax.plot([], [], color="C3", label="after onset")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("Tracking RMS per controller")
    paths.append(save_figure(fig, out / "tracking_rms.png"))
    return paths


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def main_summary(result: CampaignResult) -> str:
    """The console summary of ``mrr campaign``: the headline tables."""
    lines = []
    for s in result.matrix.setups:
        for rate in result.matrix.rates:
            rows = method_rows(result.summary, s, rate)
            if rows:
                lines.append(f"\n{s} @ {rate:g} Hz")
                lines += headline_table(result.summary, s, rate)
    lines.append(f"\ncampaign: {len(result.runs)} evaluation runs in "
                 f"{result.wall_time_s:.0f} s wall")
    return "\n".join(lines)


__all__ = ["FULL", "QUICK", "FaultCase", "Matrix", "run_campaign"]
