"""Plug and play: chains the shipped calibration never saw (2, 4, 6 modules, other links,
payloads and trajectories; :mod:`mrr_sim_bridge.campaign.chains`), every module on
``threshold: auto``: no false alarm in 30 s fault-free runs (22 s armed) with two payload
changes and 3x the torque-sensor noise; faults detected on the base, a middle and the tip
module; a fault during commissioning raised through the K_tau guard (issue 11)."""
from __future__ import annotations

import math

import pytest

from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.campaign.chains import chain_raw

pytestmark = pytest.mark.slow


def run(raw):
    result = runner.run(scenario.from_dict(raw), plots=False)
    return result.metrics, result.cores


@pytest.mark.parametrize("n", [2, 4, 6], ids=["2-modules", "4-modules", "6-modules"])
def test_fault_free_chain_with_payload_changes_and_noise_raises_no_alarm(n):
    raw = chain_raw(n, duration=30.0, seed=3)
    for m in raw["modules"]:
        m["torque_sensor"]["noise_std"] = 0.06
    raw["events"] = [{"t": 12.0, "payload_mass": 3.0}, {"t": 21.0, "payload_mass": 0.2}]
    metrics, cores = run(raw)
    for name, core in zip([m["name"] for m in raw["modules"]], cores, strict=True):
        assert not core.detector.commissioning, f"{name} never armed"
        assert math.isfinite(core.detector.threshold)
        assert metrics[name]["detections_s"] == [], name
        assert metrics[name]["max_abs_tracking_error_rad"] < 1e-3, name


@pytest.mark.parametrize("module", ["m1", "m2", "m4"], ids=["base", "middle", "tip"])
def test_fault_after_commissioning_is_detected_on_its_module(module):
    onset = 10.3                               # commissioning: 8 s of motion from 0.25 s
    raw = chain_raw(4, duration=onset + 1.0, seed=5)
    raw["events"] = [{"t": onset, "module": module, "actuator_effectiveness": 0.5}]
    metrics, _ = run(raw)
    (latency,) = metrics[module]["detection_latency_s"]
    assert latency is not None and latency <= 0.1
    for name in ("m1", "m2", "m3", "m4"):
        assert all(t >= onset for t in metrics[name]["detections_s"]), name


def test_fault_during_commissioning_is_flagged_by_k_hat_and_commissioning_restarts():
    raw = chain_raw(2, duration=16.0, seed=7)
    raw["events"] = [{"t": 4.0, "module": "m2", "actuator_effectiveness": 0.3}]
    metrics, cores = run(raw)
    (t_flag,) = metrics["m2"]["detections_s"]
    assert 4.0 <= t_flag <= 5.0                     # K_tau estimate below the 0.7 guard
    assert metrics["m1"]["detections_s"] == []
    assert abs(metrics["m2"]["actuator_effectiveness_estimate_final"] - 0.3) <= 0.1
    # learned again on the faulted actuator: armed 8 s of motion after the flag, not before
    assert not cores[1].detector.commissioning
    assert not cores[0].detector.commissioning


def test_commissioning_recentres_k_hat_so_a_chain_module_reads_its_actuator_true():
    """The tip of a 2-module chain, whose nominal friction is far from its plant's, read a
    healthy actuator at 0.85 and a K_tau = 0.8 fault at 0.68 before commissioning re-centred
    the estimator's prior on its healthy fit (core/module.py)."""
    onset = 10.3
    raw = chain_raw(2, duration=onset + 5.5, seed=5)
    raw["events"] = [{"t": onset, "module": "m2", "actuator_effectiveness": 0.8}]
    result = runner.run(scenario.from_dict(raw), plots=False)
    rec = result.recorder
    t, k_hat = rec.t[:rec.size], rec.series("m2", "k_hat")
    before = k_hat[(t > onset - 2.0) & (t < onset)]
    assert abs(before - 1.0).max() < 0.05
    assert abs(k_hat[t >= onset + 5.0][0] - 0.8) < 0.05
    assert result.metrics["m2"]["detections_s"], "the mild fault was not detected"
    assert result.metrics["m1"]["detections_s"] == []


@pytest.mark.parametrize("payload", [1.0, 4.0], ids=["1-kg", "4-kg"])
def test_six_module_chain_at_200_hz_holds_with_gains_chosen_by_rate(payload):
    # with the paper's lambda = 100 1/s (lambda dt = 0.5) this chain breaks into a saturated
    # oscillation of every joint about 4 s into the run; with lambda = 20 alone it still does
    # at 4 kg (chains.py). The gains chosen by the rate keep it tracking, and no module flags.
    raw = chain_raw(6, duration=20.0, control_rate=200.0, payload_mass=payload, seed=3)
    assert {m["controller"]["lam"] for m in raw["modules"]} == {20.0}
    metrics, _ = run(raw)
    for name in (m["name"] for m in raw["modules"]):
        assert metrics[name]["detections_s"] == [], name
        assert metrics[name]["max_abs_tracking_error_last_10s_rad"] < 5e-3, name   # else > 0.1
