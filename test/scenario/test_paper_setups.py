"""The paper's two set-ups reproduced offline, with the shipped thresholds.

Targets (issue: core): Section V at 1 kHz and 500 Hz, both faults detected (<= 20 ms at
1 kHz, <= 25 ms at 500 Hz), no false alarm also with a 2 kg payload at 30 s in a fault-free
run, residual margin >= 1.5, tracking <= 0.3 mrad before 7 s, <= 2 mrad overall, <= 1 mrad
over the last 10 s, K_tau estimate within 0.1 of the truth 5 s after each fault. Section VI:
detected within 100 ms, no false alarm (also with a payload change, fault-free), last-5 s
tracking <= 20 mrad. These are behaviour, measured on the simulated closed loop.
"""
import pytest

from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.scenario_files import load_scenario_raw as _load_scenario_raw


def run(name, *overrides):
    return runner.run(scenario.from_dict(_load_scenario_raw(name, list(overrides))),
                      plots=False).metrics


@pytest.fixture(scope="module")
def sec5_1khz(paper_sec5_run):
    return paper_sec5_run.metrics


@pytest.fixture(scope="module")
def sec5_500hz():
    return run("paper_sec5", "control_rate=500",
               "thresholds_file=paper_sec5_500hz.thresholds.yaml")


def check_sec5(metrics, max_latency):
    m1, m2, m3 = metrics["m1"], metrics["m2"], metrics["m3"]
    assert m1["fault_onsets_s"] == [7.0] and m3["fault_onsets_s"] == [15.0]
    for m in (m1, m3):
        (latency,) = m["detection_latency_s"]
        assert latency is not None and 0.0 <= latency <= max_latency
        (k_err,) = m["actuator_effectiveness_error_5s_after_onsets"]
        assert k_err <= 0.1
    assert m2["detections_s"] == []
    for m in (m1, m2, m3):
        assert m["false_alarms"] == 0
        assert m["residual_margin"] >= 1.5
        assert m["max_abs_tracking_error_before_first_fault_rad"] <= 0.3e-3
        assert m["max_abs_tracking_error_rad"] <= 2e-3
        assert m["max_abs_tracking_error_last_10s_rad"] <= 1e-3


def test_section_v_at_1khz(sec5_1khz):
    check_sec5(sec5_1khz, 0.020)


def test_section_v_at_500hz(sec5_500hz):
    check_sec5(sec5_500hz, 0.025)


@pytest.mark.parametrize("rate, thresholds", [
    (1000, "paper_sec5.thresholds.yaml"), (500, "paper_sec5_500hz.thresholds.yaml")])
def test_section_v_payload_change_is_not_a_fault(rate, thresholds):
    metrics = run("paper_sec5", f"control_rate={rate}", f"thresholds_file={thresholds}",
                  "events=[{t: 30.0, payload_mass: 2.0}]")
    for name in ("m1", "m2", "m3"):
        assert metrics[name]["detections_s"] == []
        assert metrics[name]["residual_margin"] >= 1.5


def test_section_vi():
    m = run("paper_sec6")["m1"]
    (latency,) = m["detection_latency_s"]
    assert latency is not None and latency <= 0.100
    assert m["false_alarms"] == 0
    assert m["max_abs_tracking_error_last_5s_rad"] <= 20e-3


def test_section_vi_payload_change_is_not_a_fault():
    m = run("paper_sec6", "events=[{t: 8.0, payload_mass: 1.5}]")["m1"]
    assert m["detections_s"] == []


def test_literal_observer_reading_misses_the_joint_1_fault():
    """The comparison the README reports: sat(e) read as sign, integrated at the control
    rate. The joint-1 fault of Section V does not show in time (or at all)."""
    metrics = run("paper_sec5", "modules.*.observer.sign_width=0",
                  "modules.*.observer.substeps=1")
    (latency,) = metrics["m1"]["detection_latency_s"]
    assert latency is None or latency > 0.1
