"""Section V at 1 kHz with 5 % of every message kind lost (encoder, torque and command, each
independently, per module and step): tracking stays bounded, no false fault, both faults
still detected about as fast as without loss. The loss-free run of the same file is the
reference. Bounds: tracking within 2 mrad overall (the loss-free target of
test_paper_setups.py) and within 1.5 times the loss-free error; each detection at most 10 ms
later than without loss. bench/bench_loss.py sweeps the loss level.
"""
import numpy as np
import pytest

from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.scenario_files import load_scenario_raw as _load_scenario_raw

LOSS = 0.05


def run(*overrides):
    return runner.run(scenario.from_dict(_load_scenario_raw("paper_sec5", list(overrides))),
                      plots=False)


@pytest.fixture(scope="module")
def loss_free(paper_sec5_run):
    return paper_sec5_run


@pytest.mark.parametrize("seed", [1, 2])
def test_five_percent_loss_keeps_tracking_bounded_and_raises_no_false_fault(loss_free, seed):
    lossy = run(*(f"message_loss.{kind}={LOSS}" for kind in ("encoder", "torque", "command")),
                f"message_loss.seed={seed}")
    assert not np.array_equal(lossy.recorder.series("m2", "q"),
                              loss_free.recorder.series("m2", "q")), "nothing was lost"
    for name in ("m1", "m2", "m3"):
        got, ref = lossy.metrics[name], loss_free.metrics[name]
        assert got["false_alarms"] == 0
        assert got["fault_onsets_s"] == ref["fault_onsets_s"]
        assert got["max_abs_tracking_error_rad"] <= 2e-3
        assert got["max_abs_tracking_error_before_first_fault_rad"] <= \
            1.5 * ref["max_abs_tracking_error_before_first_fault_rad"]
        assert got["rms_tracking_error_rad"] <= 1.5 * ref["rms_tracking_error_rad"]
        for lat, lat_ref in zip(got["detection_latency_s"], ref["detection_latency_s"],
                                strict=True):
            assert lat is not None and lat <= lat_ref + 0.010
    assert lossy.metrics["m2"]["detections_s"] == []


def test_self_commissioned_modules_raise_no_false_flag_under_five_percent_loss():
    # threshold: auto, the default. Before the K_tau estimator's filters stepped over the
    # time a lost sample leaves, its estimate fell to about 0.65 here, below the
    # commissioning's K_tau guard (0.7), and all three modules flagged at 1.9-2.1 s
    lossy = run("events=[]", "thresholds_file=null", "modules.*.detector.threshold=auto",
                "duration=12", "message_loss.seed=1",
                *(f"message_loss.{kind}={LOSS}" for kind in ("encoder", "torque", "command")))
    for name in ("m1", "m2", "m3"):
        assert lossy.metrics[name]["detections_s"] == [], name
        k_hat = lossy.recorder.series(name, "k_hat")[lossy.recorder.times > 2.0]
        assert k_hat.min() > 0.8, name          # healthy: 0.995 / 0.953 / 0.859 without loss
