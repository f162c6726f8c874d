"""Summary statistics of the campaign's runs: one row per set-up, rate, controller and
detector (detection rate, latency median and p95, false alarms per hour, tracking RMS, K_tau
error, by severity)."""
from __future__ import annotations

import numpy as np

from mrr_sim_bridge.campaign.matrix import DETECTORS, Matrix

STRONG = 0.6   # severities K_tau <= this: the latency-from-observability figure (issue 11)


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
            obs = [r["detectors"][d].get("obs_latency_s") for r in faults
                   if r["case"]["severity"] <= STRONG]
            obs = [v for v in obs if v is not None]
            strong = [r["detectors"][d]["latency_s"] for r in faults
                      if r["case"]["severity"] <= STRONG]
            strong_hits = [v for v in strong if v is not None]
            fa = sum(r["detectors"][d]["false_alarms"] for r in rs)
            fa_kind = {k: sum(r["detectors"][d]["false_alarms"] for r in rs if r["kind"] == k)
                       for k in ("fault", *matrix.fault_free)}
            by_sev = {}
            for sev in sorted({r["case"]["severity"] for r in faults}):
                views = [r["detectors"][d] for r in faults if r["case"]["severity"] == sev]
                sl = [v["latency_s"] for v in views]
                sh = [v for v in sl if v is not None]
                # from observability only where the issue defines it: for a mild fault
                # (1 - K_tau)|tau_c| reaches 20 % of the peak only with |tau_c| near that peak
                so = [v.get("obs_latency_s") for v in views] if sev <= STRONG else []
                by_sev[sev] = {"rate": len(sh) / len(sl), "median_ms": _ms(_median(sh)),
                               "obs_median_ms": _ms(_median(so))}
            rows.append({
                "setup": s, "rate": rate, "controller": ctrl, "detector": d,
                "faults": len(faults), "detected": len(hits),
                "detection_rate": len(hits) / len(faults) if faults else None,
                "missed": len(faults) - len(hits),
                "median_latency_ms": _ms(_median(hits)),
                "p95_latency_ms": _ms(_pct(hits, 95.0)),
                "p95_obs_latency_ms": _ms(_pct(obs, 95.0)),
                "strong_faults": len(strong), "strong_detected": len(strong_hits),
                "strong_median_ms": _ms(_median(strong_hits)),
                "strong_p95_ms": _ms(_pct(strong_hits, 95.0)),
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
