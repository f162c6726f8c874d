"""The campaign (mrr_sim_bridge/campaign/) end to end on a small matrix: the files it
writes, and behaviour that can fail — our detector finds both Section V faults quickly, the
centralised momentum observer finds the joint-1 fault, and the tracking-error detector,
calibrated on its own fault-free runs, raises no alarm in other fault-free runs (payload
change, offset drift), nor does ours."""
from __future__ import annotations

import json
import math
import re

import pytest

from mrr_sim_bridge import campaign
from mrr_sim_bridge.campaign.report import gains_note
from mrr_sim_bridge.tools import cli

SMALL = campaign.Matrix(
    setups=("sec5",), rates=(1000.0,), controllers=("ours", "computed_torque"),
    severities=(0.5, 0.3),
    cases=(campaign.FaultCase("sec5", "m1", 0.5, 7.0),     # the paper's two faults
           campaign.FaultCase("sec5", "m3", 0.3, 15.0)),
    after_onset=1.0, fault_free=("payload", "offset_drift"), fault_free_repeats=1,
    fault_free_duration=6.0, calibration_duration=8.0, calibration_seeds=1,
    calibration_payloads=1, sensor_kinds=("torque_sensor_stuck", "encoder_offset"),
    sensor_repeats={"sec5": 1}, onset_range=(2.0, 4.0))


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    return campaign.run_campaign(True, out, matrix=SMALL, workers=2, progress=False), out


def row(summary, controller, detector):
    (r,) = [x for x in summary if x["controller"] == controller and x["detector"] == detector]
    return r


def test_writes_report_runs_thresholds_and_plots(result):
    res, out = result
    report = (out / "report.md").read_text()
    assert "## Section V chain (3 modules), 1000 Hz" in report
    for label in ("| ours, self-commissioned (threshold: auto) |",
                  "| ours, calibrated envelope (mrr calibrate) |",
                  "| ours, calibrated threshold (paper's test) |",
                  "GMO (centralised)", "tracking-error threshold",
                  "paper observer", "computed torque (centralised)",
                  "## Where a baseline beats ours", "## Where ours is ahead"):
        assert label in report
    runs = json.loads((out / "runs.json").read_text())
    # 2 controllers x (2 faults + 2 fault-free runs), and ours again on threshold: auto
    # and on the calibrated envelope
    assert len(runs) == len(res.runs) == 16
    for name in ("latency.png", "false_alarms.png", "tracking_rms.png"):
        assert (out / name).stat().st_size > 10_000
    thresholds = json.loads((out / "thresholds.json").read_text())
    for ctrl in ("ours", "computed_torque"):
        cell = thresholds["sec5"]["1000.0"][ctrl]
        assert set(cell) == set(campaign.DETECTORS)
        assert all(v > 0 for per in cell.values() for v in per.values())
    assert len(res.summary) == 4 * len(campaign.DETECTORS)
    # sensor rows: 3 modules x 2 kinds, ours with the calibrated threshold and on
    # threshold: auto; each named by the faulted module
    sensor = json.loads((out / "sensor_runs.json").read_text())
    assert len(sensor) == len(res.sensor_runs) == 18
    assert sorted(r["controller"] for r in sensor) == \
        ["ours"] * 6 + ["ours_auto"] * 6 + ["ours_envelope"] * 6
    for r in sensor:
        assert r["module_view"]["class"] == r["case"]["true_class"], r["case"]
        assert r["module_view"]["latency_s"] <= 0.1
    assert "## Sensor faults and isolation (ours)" in report
    for label in ("calibrated threshold", "calibrated envelope", "threshold: auto"):
        cell = report[report.index(f"### sec5 @ 1000 Hz, {label}"):]
        cell = cell[:cell.index("Correct class")]
        assert "| actuator (actuator) | 2 | 2 | 0 | 0 | 0 | 0 |" in cell, label
    assert report.count("Correct class: 8/8 (100 %)") == 3
    # by severity: from onset, and (both severities <= 0.6) from observability in brackets
    assert re.search(r"\| sec5 \| 1000 \| ours \(auto\) \| 100%, \d+ ms \(\d+\) \| "
                     r"100%, \d+ ms \(\d+\) \|", report), report


def test_ours_detects_both_section_v_faults(result):
    res, _ = result
    faults = [r for r in res.runs if r["controller"] == "ours" and r["kind"] == "fault"]
    assert len(faults) == 2
    for r in faults:
        latency = r["detectors"]["ours"]["latency_s"]
        assert latency is not None and latency <= 0.020, r["case"]
        assert r["detectors"]["ours"]["false_alarms"] == 0
        assert not r["detectors"]["ours"]["isolation_error"]
    assert row(res.summary, "ours", "ours")["detection_rate"] == 1.0


def test_self_commissioned_detector_finds_both_faults_with_no_false_alarm(result):
    res, _ = result
    runs = [r for r in res.runs if r["controller"] == "ours_auto"]
    shift = 4.0 * math.pi               # two periods of the Section V trajectory
    assert sorted(r["case"]["onset"] for r in runs if r["kind"] == "fault") == \
        pytest.approx([7.0 + shift, 15.0 + shift])
    for r in runs:
        assert r["detectors"]["ours"]["false_alarms"] == 0, r["kind"]
        if r["kind"] == "fault":
            latency = r["detectors"]["ours"]["latency_s"]
            assert latency is not None and latency <= 0.020, r["case"]


def test_calibrated_envelope_finds_both_faults_with_no_false_alarm(result):
    """The envelope is fitted on our controller's calibration runs (a rising residual stick term, a
    tracking-error channel), and judged by the detector's normalised statistic."""
    res, out = result
    envelopes = json.loads((out / "envelopes.json").read_text())["sec5"]["1000.0"]
    assert set(envelopes) == {"m1", "m2", "m3"}
    thresholds = res.thresholds["sec5"][1000.0]["ours"]["ours"]
    for n, e in envelopes.items():
        assert 0.0 < e["threshold"] <= thresholds[n], n   # the single one sits at the peaks
        assert e["stick_threshold"] >= 0.0 and e["tracking_threshold"] > 0.0, n
    runs = [r for r in res.runs if r["controller"] == "ours_envelope"]
    assert sorted(r["kind"] for r in runs) == ["fault", "fault", "offset_drift", "payload"]
    for r in runs:
        assert r["detectors"]["ours"]["false_alarms"] == 0, r["kind"]
        if r["kind"] == "fault":
            latency = r["detectors"]["ours"]["latency_s"]
            assert latency is not None and latency <= 0.020, r["case"]


def test_momentum_observer_detects_the_joint_1_fault(result):
    res, _ = result
    for ctrl in ("ours", "computed_torque"):
        (r,) = [x for x in res.runs if x["controller"] == ctrl and x["kind"] == "fault"
                and x["case"]["module"] == "m1"]
        latency = r["detectors"]["gmo"]["latency_s"]
        assert latency is not None and latency <= 0.1


def test_no_false_alarm_on_fault_free_runs_with_own_calibration(result):
    res, _ = result
    free = [r for r in res.runs if r["kind"] != "fault" and r["controller"] == "ours"]
    assert {r["kind"] for r in free} == {"payload", "offset_drift"}
    for r in free:
        assert r["detectors"]["tracking_error"]["false_alarms"] == 0, r["kind"]
        assert r["detectors"]["ours"]["false_alarms"] == 0, r["kind"]
    summary = row(res.summary, "ours", "tracking_error")
    assert summary["false_alarms_per_hour"] == 0.0 and summary["fault_free_hours"] > 0


def test_cli_parses_the_campaign_command():
    args = cli.build_parser().parse_args(["campaign", "--quick", "--out", "x"])
    assert args.func is cli.cmd_campaign and args.quick and args.out == "x"
    assert args.workers == 2


def test_the_chains_take_their_gains_by_rate_and_the_papers_set_ups_keep_them():
    chain, sec5 = (campaign.base_raw(campaign.SETUPS[s]) for s in ("chain6", "sec5"))
    by_rate = campaign.SETUPS["chain6"].gains_for_rate
    for rate, lam, kappa_rate in ((1000.0, 100.0, 0.05), (200.0, 20.0, 0.01)):
        raw = campaign.with_rate(chain, rate, 5.0, by_rate)
        assert {m["controller"]["lam"] for m in raw["modules"]} == {lam}
        assert [m["controller"]["adaptation_rates"][4] for m in raw["modules"]] == \
            [pytest.approx(kappa_rate)] * 6
        raw = campaign.with_rate(sec5, rate, 5.0, campaign.SETUPS["sec5"].gains_for_rate)
        assert all("lam" not in m.get("controller", {}) for m in raw["modules"])
    note = gains_note(campaign.FULL)
    assert "chain6 λ 100 1/s, κ rate 0.05 at 1000 Hz, λ 20 1/s, κ rate 0.01 at 200 Hz" in note
    assert "λ·dt = 0.5 is above the schema's marginal limit 0.125" in note
