"""`mrr calibrate` (mrr_sim_bridge/calibration.py): the envelope it writes next to the paper's
single threshold, and what a module then takes."""
import yaml

from mrr_sim_bridge import calibration, scenario
from mrr_sim_bridge.tools import cli
from mrr_sim_bridge.tools.cli import load_scenario_raw


def test_calibration_writes_an_envelope_below_the_single_threshold_away_from_stick(tmp_path):
    raw = load_scenario_raw("paper_sec6", ["duration=4.0"])
    record = calibration.calibrate(raw, seeds=1, payloads=(1.0,), workers=2)
    assert record["variants"] == ["clean", "noise_x3_seed1", "payload_1kg"]
    single = record["thresholds"]["m1"]
    assert single >= 1.6 * max(record["max_fault_free_residual_rad_s"]["m1"].values())
    env = record["envelopes"]["m1"]
    assert set(env) == {"threshold", "stick_threshold", "threshold_ceiling",
                        "tracking_threshold", "tracking_stick_threshold"}  # no K_tau channel
    # Section VI's largest fault-free residual is at stick: the level away from it is lower
    assert env["threshold"] < 0.5 * single
    assert env["threshold"] + env["stick_threshold"] > single      # the line higher at a stick,
    assert env["threshold_ceiling"] == single                      # capped at the single one
    # the joint held by stiction tracks its slow reference more closely than a moving one:
    # the tracking line falls while stuck, at most to c0 / stick_margin (3)
    assert env["tracking_threshold"] > 0.0 and env["tracking_stick_threshold"] < 0.0
    assert (env["tracking_threshold"] + env["tracking_stick_threshold"]
            >= env["tracking_threshold"] / 3.0 * (1.0 - 1e-6))
    path = tmp_path / "sec6.thresholds.yaml"
    calibration.write(record, path)
    raw["thresholds_file"] = str(path)
    (module,) = scenario.from_dict(raw).modules
    assert module.config.detector.threshold == env["threshold"]
    assert module.config.detector.tracking_threshold == env["tracking_threshold"]
    assert module.config.detector.threshold_ceiling == single
    assert yaml.safe_load(path.read_text())["thresholds"]["m1"] == single


def test_the_command_prints_both_tests_and_writes_what_it_printed(tmp_path, capsys):
    out = tmp_path / "sec6.thresholds.yaml"
    assert cli.main(["calibrate", "paper_sec6", "--set", "duration=3.0", "--seeds", "1",
                     "--payload", "1.0", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    record = yaml.safe_load(out.read_text())
    env = record["envelopes"]["m1"]
    assert f"m1: threshold {record['thresholds']['m1']:.6g} rad/s" in printed
    assert env["stick_threshold"] > 0.0 > env["tracking_stick_threshold"]   # both signs shown
    assert (f"|e| > min({env['threshold']:.6g} + {env['stick_threshold']:.6g} z, "
            f"{env['threshold_ceiling']:.6g}) rad/s or "
            f"|q - q_d| > {env['tracking_threshold']:.6g} - "
            f"{-env['tracking_stick_threshold']:.6g} z rad") in printed
    assert "method: envelope, the default" in printed


def test_round_up_never_shrinks_a_threshold_or_a_stick_slope():
    """Toward +inf, also for a falling stick slope (a negative one rounded toward zero)."""
    for x in (0.0148862123, 1.23456789, -0.000405519456, -1.23456789):
        r = calibration.round_up(x)
        assert r >= x and abs(r - x) <= 1e-5 * abs(x), x
    assert calibration.round_up(0.0148862123) == 0.0148863
    assert calibration.round_up(-0.000405519456) == -0.000405519
    assert calibration.round_up(0.0) == 0.0
