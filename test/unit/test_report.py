"""metrics.json's detection and false-alarm counts (mrr_sim_bridge/report.py)."""
import numpy as np

from mrr_sim_bridge.report import CHANNELS, Recorder, compute_metrics


def metrics_of(flag_up_at: list[tuple[float, float]], onsets: list[float]) -> dict:
    """One module, 10 s at 100 Hz; its flag is up in each [start, end) interval."""
    t = np.arange(0.0, 10.0, 0.01)
    rec = Recorder(["m1"], t.size)
    for tk in t:
        up = any(a <= tk < b for a, b in flag_up_at)
        row = {ch: 0.0 for ch in CHANNELS} | {"fault": float(up), "k_true": 1.0,
                                              "k_hat": 1.0}
        rec.add(float(tk), {"m1": [row[ch] for ch in CHANNELS]})
    return compute_metrics(rec, onsets={"m1": onsets}, thresholds={"m1": 0.1},
                           duration=10.0, control_rate=100.0, wall_time=1.0)["m1"]


def test_a_late_detection_is_a_detection_not_also_a_false_alarm():
    m = metrics_of([(5.75, 10.0)], onsets=[2.0])         # found 3.75 s after the onset
    assert m["detections_s"] == [5.75]
    assert abs(m["detection_latency_s"][0] - 3.75) < 1e-9
    assert m["false_alarms"] == 0


def test_flags_before_the_onset_and_after_its_detection_are_false_alarms():
    # before the onset; the detection; cleared and raised again 3 s later
    m = metrics_of([(1.0, 1.5), (2.5, 3.0), (6.0, 10.0)], onsets=[2.0])
    assert abs(m["detection_latency_s"][0] - 0.5) < 1e-9
    assert m["false_alarms"] == 2


def test_a_flag_within_a_second_of_the_onset_after_its_detection_is_not_counted():
    m = metrics_of([(2.1, 2.4), (2.6, 10.0)], onsets=[2.0])    # chatter of one fault
    assert m["false_alarms"] == 0


def test_a_module_without_onset_counts_every_rising_edge():
    m = metrics_of([(1.0, 2.0), (4.0, 10.0)], onsets=[])
    assert m["detection_latency_s"] == [] and m["false_alarms"] == 2


def test_the_residual_margin_follows_a_threshold_raised_near_stick():
    t = np.arange(0.0, 1.0, 0.01)
    rec = Recorder(["m1"], t.size)
    residual = np.where(np.arange(t.size) == 50, 0.5, 0.01)      # one stick peak
    for tk, e in zip(t, residual, strict=True):
        row = {ch: 0.0 for ch in CHANNELS} | {"residual": e, "k_true": 1.0, "k_hat": 1.0}
        rec.add(float(tk), {"m1": [row[ch] for ch in CHANNELS]})
    thr = np.where(np.arange(t.size) == 50, 1.0, 0.016)          # the envelope there: 1.0
    common = dict(onsets={"m1": []}, thresholds={"m1": 0.016}, duration=1.0,
                  control_rate=100.0, wall_time=1.0)
    single = compute_metrics(rec, **common)["m1"]["residual_margin"]
    raised = compute_metrics(rec, **common, threshold_series={"m1": thr})["m1"]
    assert abs(single - 0.016 / 0.5) < 1e-12              # the single value sits below the peak
    assert abs(raised["residual_margin"] - 1.6) < 1e-12   # 0.016 / 0.01 away from it, 2 at it
