"""Threshold detector: arming, confirmation, latch and clear policy, rising edges."""
from mrr_ftc_nodes.core.detector import FaultDetector
from mrr_ftc_nodes.core.params import DetectorConfig


def feed(det, samples, dt=0.001, t0=0.0):
    return [det.update(t0 + k * dt, r) for k, r in enumerate(samples)]


def test_not_armed_during_arm_delay():
    det = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.05))
    edges = feed(det, [1.0] * 40)          # 0 .. 39 ms: still arming
    assert not any(edges) and not det.fault
    edges = feed(det, [1.0] * 20, t0=0.05)
    assert edges[0] and det.detections == [0.05]


def test_latched_flag_stays_until_reset_and_then_rises_again():
    det = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0, latch=True))
    feed(det, [0.0, 0.5, 0.0, 0.0])
    assert det.fault and det.detections == [0.001]
    feed(det, [0.0] * 3000, t0=0.01)
    assert det.fault
    det.reset()
    assert not det.fault
    assert det.update(5.0, 0.5) and det.detections == [0.001, 5.0]


def test_unlatched_flag_clears_after_quiet_time():
    det = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0, latch=False,
                                       clear_after=0.1))
    feed(det, [0.5])
    feed(det, [0.0] * 99, t0=0.001)
    assert det.fault                        # 98 ms below threshold: still set
    feed(det, [0.0] * 5, t0=0.1)
    assert not det.fault


def test_confirm_samples_needs_consecutive_exceedances():
    det = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0, confirm_samples=3))
    feed(det, [0.5, 0.5, 0.0, 0.5, 0.5])
    assert not det.fault
    edges = feed(det, [0.5], t0=0.005)
    assert edges == [True] and det.detections == [0.005]


def test_negative_residual_counts_by_magnitude():
    det = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0))
    assert feed(det, [-0.2]) == [True]


def test_acknowledge_is_refused_while_the_residual_is_above_the_threshold():
    det = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0))
    feed(det, [0.0, 0.5])
    assert det.fault
    assert "|e| = 0.5 rad/s is still above the threshold 0.1" in det.acknowledge(0.001)
    assert det.fault and det.resets == []
    det.update(0.002, -0.1)                  # at the threshold: not above it
    assert det.acknowledge(0.002) == "" and not det.fault and det.resets == [0.002]
    assert det.acknowledge(0.002) == "" and det.resets == [0.002]   # nothing latched


def test_acknowledge_needs_a_residual_after_a_resume_and_resets_survive_a_restart():
    det = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0))
    feed(det, [0.5, 0.0])
    assert det.acknowledge(0.001) == ""
    feed(det, [0.5], t0=0.002)
    resumed = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0))
    resumed.load_state(det.state())
    assert resumed.fault and resumed.resets == [0.001] and resumed.detections == [0.0, 0.002]
    assert "no residual evaluated since the start" in resumed.acknowledge(None)
    assert resumed.fault
