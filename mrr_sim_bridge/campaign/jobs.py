"""The campaign's jobs: one closed loop reduced to the numbers the report needs
(:func:`run_job`), and the process pool that runs them, longest first (:func:`run_pool`)."""
from __future__ import annotations

import logging
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from mrr_sim_bridge import baselines, calibration
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.baselines.simulation import trace_recorder
from mrr_sim_bridge.campaign.matrix import DETECTORS
from mrr_sim_bridge.run_recording import write_mcap

AUTO = "ours_auto"     # our controller and detector, every module on threshold: auto
ENVELOPE = "ours_envelope"   # the same, every module on its calibrated envelope
NORMALISED = (AUTO, ENVELOPE)   # judged by the detector's normalised statistic (flag above 1)
SHORT_LABEL = {AUTO: "ours (auto)", ENVELOPE: "ours (envelope)"}   # in severity tables, plots
OBSERVABLE = 0.2       # lost torque / pre-fault peak |tau_c| from which a fault is observable


def _rms(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def _flag_edges(t: np.ndarray, flag: np.ndarray) -> list[float]:
    f = flag > 0.5
    return [float(t[i]) for i in np.flatnonzero(f[1:] & ~f[:-1]) + 1]


def module_view(trace, onset: float | None, module: str | None) -> dict:
    """The modules' own flags and classes (detector or sensor signature, core/isolation.py):
    detection latency and class on the faulted module, flags of the other modules after the
    onset, flags before it (false), K_hat after the onset against its value before."""
    t, names = trace.t, list(trace.names)
    out: dict = {"false_flags": 0, "other_flags": 0}
    for i, n in enumerate(names):
        edges = _flag_edges(t, trace.ours_fault[:, i])
        out["false_flags"] += sum(1 for e in edges if onset is None or e < onset)
        if onset is not None and n != module:
            out["other_flags"] += sum(1 for e in edges if e >= onset)
    if module is None:
        return out
    j = names.index(module)
    edges = [e for e in _flag_edges(t, trace.ours_fault[:, j]) if e >= onset]
    dets = [d for d in trace.cores[j].isolation.detections if d[0] >= onset]
    out["latency_s"] = edges[0] - onset if edges else None
    out["class"] = dets[0][1] if (edges and dets) else None
    k = trace.k_hat[:, j]
    before = k[t < onset]
    k0 = float(before[-1]) if before.size else 1.0
    out["k_hat_before"] = k0
    out["k_hat_max_dev_after"] = float(np.max(np.abs(k[t >= onset] - k0)))
    out["k_hat_valid_end"] = not trace.cores[j].sensor_suspect
    return out


def run_job(spec: dict) -> dict:
    """Run one closed loop (in a worker) and reduce it to the numbers the report needs;
    with ``spec["mcap"]`` (a path) also write the run there as MCAP, with our detector's
    residual and flag on the modules' topics (:mod:`mrr_sim_bridge.run_recording`)."""
    scenario_log = logging.getLogger(scenario_mod.__name__)
    level = scenario_log.level
    scenario_log.setLevel(logging.ERROR)   # a marginal-rate warning: once in the report
    try:
        scen = scenario_mod.from_dict(spec["raw"])
    finally:
        scenario_log.setLevel(level)
    normalised = spec["controller"] in NORMALISED
    trace = baselines.simulate(scen, "ours" if normalised else spec["controller"],
                               detectors=DETECTORS)
    if normalised:   # self-commissioned or envelope: its normalised test, flag above 1
        trace.residuals["ours"] = trace.statistic
    if spec.get("mcap"):
        write_mcap(Path(spec["mcap"]), scen,
                   trace_recorder(trace, trace.residuals["ours"], trace.ours_fault))
    t = trace.t
    names = list(trace.names)
    arm = scen.modules[0].config.detector.arm_delay
    armed = t >= t[0] + arm
    out = {k: spec[k] for k in ("phase", "setup", "rate", "controller", "kind", "case")}
    if spec.get("mcap"):
        out["mcap"] = Path(spec["mcap"]).name
    out["wall_time_s"] = trace.wall_time
    out["duration_s"] = scen.duration
    if spec["phase"] == "calibration":
        out["max_residual"] = {d: {n: float(np.max(np.abs(r[armed, i])))
                                   for i, n in enumerate(names)}
                               for d, r in trace.residuals.items()}
        if spec["controller"] == "ours":     # what the envelope is fitted on
            err = trace.q - trace.q_d
            out["fits"] = {n: calibration.module_fit(t, trace.residuals["ours"][:, i],
                                                     err[:, i], trace.qdot[:, i],
                                                     scen.modules[i].config.detector)
                           for i, n in enumerate(names)}
        return out
    thresholds = spec["thresholds"]
    if normalised:
        thresholds = {**thresholds, "ours": dict.fromkeys(names, 1.0)}
    err = trace.q - trace.q_d
    det: dict[str, dict] = {}
    case = spec["case"]
    if spec["kind"] == "sensor":
        j = names.index(case["module"])
        onset = case["onset"]
        out["module_view"] = module_view(trace, onset, case["module"])
        out["rms_before_rad"] = _rms(err[t < onset, j])
        out["rms_after_rad"] = _rms(err[t >= onset, j])
        out["max_after_rad"] = float(np.max(np.abs(err[t >= onset, j])))
        return out
    if spec["kind"] == "fault":
        j = names.index(case["module"])
        onset = case["onset"]
        pre = armed & (t < onset)
        post = armed & (t >= onset)
        out["fault_free_time_s"] = max(0.0, onset - arm)
        lost = (1.0 - case["severity"]) * np.abs(trace.tau_c[:, j])
        peak = float(np.max(np.abs(trace.tau_c[pre, j]))) if pre.any() else 0.0
        seen = np.flatnonzero(post & (lost >= OBSERVABLE * peak))
        t_obs = float(t[seen[0]]) if seen.size else None
        out["observable_s"] = None if t_obs is None else t_obs - onset
        for d, r in trace.residuals.items():
            thr = [thresholds[d][n] for n in names]
            alarms = sum(len(baselines.alarm_episodes(t, r[:, i], thr[i], pre))
                         for i in range(len(names)))
            hit = np.flatnonzero(post & (np.abs(r[:, j]) > thr[j]))
            isolation = any(np.any(post & (np.abs(r[:, i]) > thr[i]))
                            for i in range(len(names)) if i != j)
            det[d] = {"false_alarms": alarms,
                      "latency_s": float(t[hit[0]] - onset) if hit.size else None,
                      "obs_latency_s": (max(0.0, float(t[hit[0]]) - t_obs)
                                        if hit.size and t_obs is not None else None),
                      "isolation_error": bool(isolation),
                      "margin": float(thr[j] / np.max(np.abs(r[pre, j]))) if pre.any() else None}
        before, after = t < onset, t >= onset
        out["rms_before_rad"] = _rms(err[before, j])
        out["rms_after_rad"] = _rms(err[after, j])
        out["max_after_rad"] = float(np.max(np.abs(err[after, j])))
        idx = int(np.searchsorted(t, onset + 5.0))
        out["k_error_5s"] = (float(abs(trace.k_hat[idx, j] - case["severity"]))
                             if idx < t.size else None)
        out["module_view"] = module_view(trace, onset, case["module"])
    else:
        out["fault_free_time_s"] = float(t[-1] - t[0] - arm)
        for d, r in trace.residuals.items():
            thr = [thresholds[d][n] for n in names]
            det[d] = {"false_alarms": sum(len(baselines.alarm_episodes(t, r[:, i], thr[i], armed))
                                          for i in range(len(names)))}
        out["rms_rad"] = _rms(err)
        out["module_view"] = module_view(trace, None, None)
    out["detectors"] = det
    return out


def run_pool(specs: list[dict], workers: int, bar) -> list[dict]:
    """Run the jobs, longest first, on ``workers`` processes (in-process for workers <= 1)."""
    order = sorted(range(len(specs)), key=lambda k: -specs[k]["cost"])
    results: list[dict | None] = [None] * len(specs)
    if workers <= 1:
        for k in order:
            results[k] = run_job(specs[k])
            if bar is not None:
                bar.update(1)
        return results
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_job, specs[k]): k for k in order}
        for fut in as_completed(futures):
            results[futures[fut]] = fut.result()
            if bar is not None:
                bar.update(1)
    return results


def job_cost(raw: dict, controller: str) -> float:
    """Rough relative cost of a job (for scheduling only)."""
    n = len(raw["modules"])
    per_s = float(raw["control_rate"]) * (2.0 * n + 3.0) + 2000.0 * n
    return float(raw["duration"]) * per_s * (1.2 if controller == "computed_torque" else 1.0)


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))
