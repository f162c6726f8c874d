"""`mrr calibrate` (mrr_sim_bridge/calibration.py): the envelope it writes next to the paper's
single threshold, and what a module then takes."""
import yaml

from mrr_sim_bridge import calibration, scenario
from mrr_sim_bridge.tools.cli import load_scenario_raw


def test_calibration_writes_an_envelope_below_the_single_threshold_away_from_stick(tmp_path):
    raw = load_scenario_raw("paper_sec6", ["duration=4.0"])
    record = calibration.calibrate(raw, seeds=1, payloads=(1.0,), workers=2)
    assert record["variants"] == ["clean", "noise_x3_seed1", "payload_1kg"]
    single = record["thresholds"]["m1"]
    assert single >= 1.6 * max(record["max_fault_free_residual_rad_s"]["m1"].values())
    env = record["envelopes"]["m1"]
    assert set(env) == {"threshold", "stick_threshold", "tracking_threshold",
                        "tracking_stick_threshold"}        # no K_tau channel (see module)
    # Section VI's largest fault-free residual is at stick: the level away from it is lower
    assert env["threshold"] < 0.5 * single
    assert env["threshold"] + env["stick_threshold"] > single      # and higher at a stick
    assert env["tracking_threshold"] > 0.0 and env["tracking_stick_threshold"] >= 0.0
    path = tmp_path / "sec6.thresholds.yaml"
    calibration.write(record, path)
    raw["thresholds_file"] = str(path)
    (module,) = scenario.from_dict(raw).modules
    assert module.config.detector.threshold == env["threshold"]
    assert module.config.detector.tracking_threshold == env["tracking_threshold"]
    assert yaml.safe_load(path.read_text())["thresholds"]["m1"] == single
