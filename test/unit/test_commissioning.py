"""The envelope test and the self-commissioning of the detector (threshold: auto), on
synthetic signals whose envelope is known: the stick indicator raises the residual threshold
while the joint is held and for a few stick_memory after; the learned thresholds are the
margins times what commissioning saw; a K_tau drop during commissioning raises the flag and
starts the window again."""
import math

import pytest

from mrr_ftc_nodes.core.commissioning import (
    BINS,
    Z_CUT,
    ChannelFit,
    Envelope,
    EnvelopeLearner,
)
from mrr_ftc_nodes.core.detector import K_CHANNEL_AFTER_S, FaultDetector
from mrr_ftc_nodes.core.params import ConfigError, DetectorConfig, build_module_config

DT = 0.001


def test_only_a_numeric_threshold_is_the_papers_test():
    envelope = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0))
    paper = FaultDetector(DetectorConfig(threshold=0.1, arm_delay=0.0, method="threshold"))
    samples = [(0.0, 0.5), (0.05, 0.0), (0.0999, 0.0), (0.1001, 0.0), (0.2, 1.0)]
    for k, (r, qdot) in enumerate(samples):
        assert envelope.update(k * DT, r, qdot, 0.01) == paper.update(k * DT, r, qdot, 0.01)
    assert envelope.detections == paper.detections == [3 * DT]


def test_stick_term_raises_the_threshold_while_stuck_and_decays_with_stick_memory():
    det = FaultDetector(DetectorConfig(threshold=0.01, stick_threshold=0.09, arm_delay=0.0,
                                       stick_speed=0.01, stick_memory=0.02))
    assert not det.update(0.0, 0.05, 0.0)           # stuck: threshold 0.01 + 0.09
    assert det.statistic == pytest.approx(0.5)
    # moving fast again: z decays as exp(-t/20 ms); 0.05 stays below 0.01 + 0.09 z until
    # z < 4/9, i.e. t > 20 ms * ln(9/4) = 16.2 ms
    t_flag = None
    for k in range(1, 40):
        if det.update(k * DT, 0.05, 1.0):
            t_flag = k * DT
            break
    assert t_flag == pytest.approx(0.02 * math.log(9 / 4), abs=1.5 * DT)


def test_the_residual_threshold_never_exceeds_its_ceiling():
    """threshold_ceiling (what mrr calibrate writes: the calibrated single threshold): the
    envelope test then flags whatever the single threshold flags, stuck or not."""
    capped = dict(threshold=0.01, stick_threshold=0.09, arm_delay=0.0, stick_speed=0.01)
    det = FaultDetector(DetectorConfig(**capped, threshold_ceiling=0.06))
    line = FaultDetector(DetectorConfig(**capped))
    assert not line.update(0.0, 0.07, 0.0)              # stuck: below 0.01 + 0.09
    assert det.update(0.0, 0.07, 0.0)                   # above the ceiling 0.06
    assert det.residual_threshold == pytest.approx(0.06)
    det = FaultDetector(DetectorConfig(**capped, threshold_ceiling=0.06))
    assert not det.update(0.0, 0.009, 1.0)              # moving: the line 0.01 holds
    assert det.residual_threshold == pytest.approx(0.01)
    assert Envelope(0.01, 0.09).at(1.0) == pytest.approx(0.1)          # no ceiling: the line


def test_tracking_error_and_k_hat_channels_each_raise_the_flag():
    cfg = dict(threshold=1.0, tracking_threshold=1e-3, k_threshold=0.8, arm_delay=0.0)
    det = FaultDetector(DetectorConfig(**cfg))
    assert not det.update(0.0, 0.0, 1.0, 0.9e-3, 0.81)
    assert det.update(DT, 0.0, 1.0, 1.1e-3, 0.81)
    det = FaultDetector(DetectorConfig(**cfg))
    # the K_tau channel is judged from K_CHANNEL_AFTER_S after arming (the estimate's start
    # transient reads low)
    assert not det.update(0.0, 0.0, 1.0, 0.0, 0.79)
    assert not det.update(K_CHANNEL_AFTER_S - DT, 0.0, 1.0, 0.0, 0.79)
    assert det.update(K_CHANNEL_AFTER_S, 0.0, 1.0, 0.0, 0.79)


def test_a_falling_tracking_stick_line_lowers_the_threshold_while_stuck():
    """tracking_stick_threshold < 0 (what mrr calibrate writes where the joint held by
    stiction tracks more closely than a moving one, Section VI): the tracking channel is
    tested at tracking_threshold + tracking_stick_threshold z while stuck, the moving level
    once z has decayed."""
    cfg = dict(threshold=1.0, tracking_threshold=6e-4, arm_delay=0.0, stick_speed=0.01)
    falling = FaultDetector(DetectorConfig(**cfg, tracking_stick_threshold=-4e-4))
    flat = FaultDetector(DetectorConfig(**cfg))
    assert falling.update(0.0, 0.0, 0.0, 2.5e-4)        # stuck: above 6e-4 - 4e-4
    assert not flat.update(0.0, 0.0, 0.0, 2.5e-4)
    moving = FaultDetector(DetectorConfig(**cfg, tracking_stick_threshold=-4e-4))
    assert not moving.update(0.0, 0.0, 1.0, 5.5e-4)     # moving: the level 6e-4 holds


@pytest.mark.parametrize("settings, field", [
    (dict(threshold=0.01, stick_threshold=-0.01), "detector.stick_threshold"),
    (dict(threshold=0.01, tracking_threshold=6e-4, tracking_stick_threshold=-6e-4),
     "detector.tracking_stick_threshold"),
])
def test_a_stick_line_reaching_zero_is_refused_naming_the_field(settings, field):
    with pytest.raises(ConfigError) as err:
        build_module_config({"detector": settings})
    assert field in str(err.value) and "must be > 0" in str(err.value)
    # just above zero is a valid line; tracking off (0) takes no rule
    ok = {k: v * 0.99 if "stick" in k else v for k, v in settings.items()}
    build_module_config({"detector": ok})
    build_module_config({"detector": {"tracking_stick_threshold": -1.0}})

def test_learner_takes_the_margins_over_the_window():
    learner = EnvelopeLearner(duration=1.0, margin=2.0, stick_margin=3.0, k_step=0.1,
                              motion_speed=0.01)
    done = False
    for k in range(2000):
        stuck = k % 100 == 0
        r = 0.06 if stuck else 0.004 + 0.001 * (k % 2)    # largest moving residual 0.005
        k_hat = 0.97 if k == 700 else 1.0                  # a dip in the second half
        done = learner.add(DT, r, 2e-4, 0.0 if stuck else 1.0, 1.0 if stuck else 0.0, k_hat)
        if done:
            break
    assert done and learner.motion_time == pytest.approx(1.0)
    residual, tracking = learner.envelopes()
    assert residual.c0 == pytest.approx(2.0 * 0.005)
    # the stuck samples (z = 1) fall in the top bin, read at its lower edge z = 0.95
    assert residual.at(0.95) == pytest.approx(3.0 * 0.06)
    assert residual.at(1.0) >= 3.0 * 0.06
    assert tracking.c0 == pytest.approx(4e-4)
    # 0.1 below the lowest estimate of the second half (1 - 2 x 0.03 = 0.94 is higher)
    assert learner.k_threshold() == pytest.approx(0.87)


def test_the_stick_margin_grows_with_z_so_a_sample_just_past_the_cut_does_not_steepen_it():
    fit = ChannelFit()
    fit.add(0.01, 0.0)              # moving maximum
    fit.add(0.0099, Z_CUT + 0.01)   # the joint slowing down: nearly the moving level
    fit.add(0.01, 1.0)              # held at a reversal
    env = fit.envelope(1.6, 3.0)
    assert env.c0 == pytest.approx(0.016)
    # with the stick margin 3 at every z past the cut, the first sample alone asked for
    # (3 x 0.0099 - 0.016) / Z_CUT: a line at 0.29 by z = 1, 29 times the samples there
    assert env.at(1.0) == pytest.approx(3.0 * 0.01, rel=0.06)
    width = (1.0 - Z_CUT) / BINS
    for z, a, m in ((Z_CUT, 0.0099, 1.6 + 1.4 / BINS), (1.0 - width, 0.01, 3.0)):
        assert env.at(z) >= m * a - 1e-12       # each covered at its bin's edge and margin


def detector_auto(**extra):
    return FaultDetector(DetectorConfig(arm_delay=0.0, commissioning_time=2.0, **extra))


def test_auto_arms_after_the_window_of_motion_and_detects_above_what_it_learned():
    det = detector_auto(commissioning_margin=2.0)
    k = 0
    while det.commissioning:
        assert not det.update(k * DT, 0.004 * math.sin(k * 0.01), 0.5, 1e-4, 1.0)
        k += 1
        assert k < 5000
    assert k * DT == pytest.approx(2.0, abs=2 * DT)
    assert det.threshold == pytest.approx(2.0 * 0.004, rel=1e-3)
    assert not det.update(k * DT, 0.0075, 0.5, 1e-4, 1.0)
    assert det.update((k + 1) * DT, 0.0085, 0.5, 1e-4, 1.0)


def test_fault_during_commissioning_flags_through_k_hat_and_restarts_the_window():
    det = detector_auto()
    for k in range(1500):                                # 1.5 s of motion learned
        det.update(k * DT, 0.004, 0.5, 1e-4, 1.0)
    assert det.commissioning and det.commissioned_time == pytest.approx(1.5, abs=2 * DT)
    assert det.update(1.5, 0.05, 0.5, 1e-4, 0.6)          # K_tau estimate 0.6 < guard 0.7
    assert det.fault and det.commissioning and det.commissioned_time == 0.0
    for k in range(1, 2100):           # the fault stays: learned as it is, armed after 2 s
        det.update(1.5 + k * DT, 0.004, 0.5, 1e-4, 0.6)
    assert not det.commissioning and det.detections == [1.5]


def test_threshold_is_a_number_or_auto():
    assert build_module_config({"detector": {"threshold": "auto"}}).detector.auto
    assert build_module_config({"detector": {"threshold": 0.02}}).detector.threshold == 0.02
    with pytest.raises(ConfigError, match=r"detector.threshold: must be > 0 or auto, got 'x'"):
        build_module_config({"detector": {"threshold": "x"}})
    with pytest.raises(ConfigError, match=r"detector.threshold: must be > 0 or auto"):
        build_module_config({"detector": {"threshold": -1.0}})


def _learn_tracking(moving, stuck, z_stuck):
    """A learner fed a tracking error of ``moving`` away from stick and ``stuck`` at z_stuck."""
    learner = EnvelopeLearner(duration=1.0, margin=2.0, stick_margin=3.0, k_step=0.1,
                              motion_speed=0.01)
    for k in range(1200):
        held = k % 50 == 0
        learner.add(DT, 0.0, stuck if held else moving, 0.0 if held else 1.0,
                    z_stuck if held else 0.0, 1.0)
    return learner.envelopes()[1]


def test_tracking_envelope_falls_toward_a_smaller_stuck_error_seen_at_full_stick():
    # stuck error 0.08 mrad against 0.3 mrad moving (a joint held at a reversal): the line
    # falls from 2 x 0.3 to 3 x 0.08 at z = 1 instead of keeping 0.6 mrad while stuck
    tracking = _learn_tracking(3e-4, 8e-5, 1.0)
    assert tracking.c0 == pytest.approx(6e-4)
    assert tracking.c1 < 0.0
    assert tracking.at(1.0) == pytest.approx(3.0 * 8e-5)
    assert tracking.at(0.95) >= 3.0 * 8e-5          # the whole top bin covered


def test_tracking_envelope_does_not_fall_toward_a_stick_level_never_seen():
    # stuck samples only half-way (z = 0.5): nothing says what the error is when held
    tracking = _learn_tracking(3e-4, 4e-5, 0.5)
    assert tracking.c0 == pytest.approx(6e-4) and tracking.c1 == 0.0
    # no stuck sample at all: the moving level everywhere
    learner = EnvelopeLearner(duration=1.0, margin=2.0, stick_margin=3.0, k_step=0.1,
                              motion_speed=0.01)
    learner.add(DT, 0.0, 3e-4, 1.0, 0.0, 1.0)
    assert learner.envelopes()[1][:2] == (pytest.approx(6e-4), 0.0)


def test_the_tracking_channel_has_its_own_margin():
    # residual and K_tau at commissioning_margin, the tracking error at its own (larger):
    # a payload step moves a base module's tracking error more than its residual
    learner = EnvelopeLearner(duration=1.0, margin=1.6, stick_margin=3.0, k_step=0.1,
                              motion_speed=0.01, tracking_margin=2.0)
    for k in range(1100):
        learner.add(DT, 0.005, 3e-4, 1.0, 0.0, 0.8 if k == 900 else 1.0)
    residual, tracking = learner.envelopes()
    assert residual.c0 == pytest.approx(1.6 * 0.005)
    assert tracking.c0 == pytest.approx(2.0 * 3e-4)
    assert learner.k_threshold() == pytest.approx(1.0 - 1.6 * 0.2)
    det = FaultDetector(DetectorConfig())
    assert det.learner.margin == 1.6 and det.learner.tracking_margin == 2.0


def test_tracking_envelope_falls_at_most_to_the_moving_level_over_the_stick_margin():
    # a stuck error 30 x smaller than the moving one: the line stops at c0 / 3, because the
    # error of the next stick depends on where the joint sticks against the reversal
    tracking = _learn_tracking(3e-4, 1e-5, 1.0)
    assert tracking.c0 == pytest.approx(6e-4)
    assert tracking.at(1.0) == pytest.approx(6e-4 / 3.0)


def test_the_residual_threshold_of_each_sample_is_raised_near_stick():
    det = FaultDetector(DetectorConfig(threshold=0.01, stick_threshold=0.2, arm_delay=0.1))
    det.update(0.0, 0.0, 1.0)
    assert math.isnan(det.residual_threshold)                # not armed yet
    det.update(0.1, 0.0, 0.0)                                # stuck: z = 1
    assert det.residual_threshold == pytest.approx(0.21)
    for k in range(1, 400):                                  # moving for 0.4 s: z decays
        det.update(0.1 + k * DT, 0.0, 1.0)
    assert det.residual_threshold == pytest.approx(0.01, abs=1e-6)
