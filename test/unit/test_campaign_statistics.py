"""The campaign's summary statistics (campaign/statistics.py) on hand-built runs: the
median latency by severity, from onset and, for K_tau <= 0.6 (where issue 11 defines it),
from observability."""
import pytest

from mrr_sim_bridge import campaign
from mrr_sim_bridge.campaign.statistics import summarise


def fault_run(severity: float, latency: float | None, obs_latency: float | None) -> dict:
    view = {"latency_s": None, "obs_latency_s": None, "false_alarms": 0,
            "isolation_error": False}
    detectors = {d: dict(view) for d in campaign.DETECTORS}
    detectors["ours"].update(latency_s=latency, obs_latency_s=obs_latency)
    return {"setup": "chain2", "rate": 1000.0, "controller": "ours_auto", "kind": "fault",
            "case": {"severity": severity}, "fault_free_time_s": 10.0,
            "detectors": detectors, "rms_before_rad": 1e-4, "rms_after_rad": 2e-4,
            "max_after_rad": 3e-4, "k_error_5s": 0.01}


def test_severity_median_from_onset_and_from_observability():
    # a missed fault counts in the rate only; a mild one has no figure from observability
    runs = [fault_run(0.8, 0.2, 0.2), fault_run(0.8, 0.9, 0.1), fault_run(0.8, None, None),
            fault_run(0.4, 0.01, 0.01)]
    (row,) = [r for r in summarise(runs, campaign.FULL) if r["detector"] == "ours"]
    mild = row["by_severity"][0.8]
    assert mild["rate"] == 2 / 3
    assert mild["median_ms"] == pytest.approx(550.0)           # (200 + 900) / 2
    assert mild["obs_median_ms"] is None
    assert row["by_severity"][0.4] == pytest.approx(
        {"rate": 1.0, "median_ms": 10.0, "obs_median_ms": 10.0})
    runs = [fault_run(0.6, 0.9, 0.1), fault_run(0.6, 0.2, 0.2), fault_run(0.6, 0.02, 0.02)]
    (row,) = [r for r in summarise(runs, campaign.FULL) if r["detector"] == "ours"]
    assert row["by_severity"][0.6]["median_ms"] == pytest.approx(200.0)
    assert row["by_severity"][0.6]["obs_median_ms"] == pytest.approx(100.0)
