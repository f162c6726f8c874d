"""Sensor faults in the physics and scenario events, and their isolation by the module."""
import copy
import math

import numpy as np
import pytest

from mrr_ftc_nodes.core.isolation import CLASSES, LineStepFit
from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.campaign.matrix import SETUPS, auto_shift, base_raw, with_auto, with_rate
from mrr_sim_bridge.scenario_files import resolve_config

ONSET = 1.5


def shipped(name, events, duration, seed=None):
    """The shipped scenario ``name`` with these events and duration (and noise seed)."""
    raw = copy.deepcopy(scenario.load_raw(resolve_config(name)))
    raw["duration"], raw["events"] = duration, events
    if seed is not None:
        raw["seed"] = seed
    return scenario.from_dict(raw)


def sec5(events, duration=2.0, seed=None):
    return shipped("paper_sec5", events, duration, seed)


@pytest.mark.parametrize(("event", "message"), [
    ({"torque_sensor_gain": 0.0}, "torque_sensor_gain: 0.0 is less than or equal to the "
                                  "minimum of 0.0"),
    ({"torque_sensor_stuck": 1}, "torque_sensor_stuck: 1 is not of type 'boolean'"),
    ({"encoder_offset": 1e9}, "encoder_offset: 1000000000.0 is greater than the maximum"),
    ({"encoder_stuck": True, "torque_sensor_stuck": True}, "an event needs either"),
])
def test_sensor_fault_events_are_validated_naming_the_field(event, message):
    with pytest.raises(ConfigError, match=r"events\[0\]"):
        sec5([{"t": 1.0, "module": "m1", **event}])
    with pytest.raises(ConfigError) as err:
        sec5([{"t": 1.0, "module": "m1", **event}])
    assert message in str(err.value)


def test_onset_kinds_are_the_truth_of_every_onset():
    s = sec5([{"t": 0.5, "module": "m1", "torque_sensor_offset": 0.5, "drift": True},
              {"t": 0.6, "module": "m1", "torque_sensor_gain": 1.2},
              {"t": 0.7, "module": "m2", "encoder_stuck": True},
              {"t": 0.8, "module": "m2", "encoder_stuck": False},
              {"t": 0.9, "module": "m3", "actuator_effectiveness": 0.5},
              {"t": 1.0, "module": "m3", "actuator_effectiveness": 0.8}])
    assert s.fault_onset_kinds("m1") == [(0.6, "torque_sensor")]
    assert s.fault_onset_kinds("m2") == [(0.7, "encoder")]
    assert s.fault_onset_kinds("m3") == [(0.9, "actuator")]


def test_plant_sensor_faults_change_the_readings():
    res = runner.run(sec5([{"t": 1.0, "module": "m2", "torque_sensor_stuck": True},
                           {"t": 1.0, "module": "m3", "encoder_offset": 0.01}], 1.05),
                     plots=False)
    rec, t = res.recorder, res.recorder.times
    tau = rec.series("m2", "tau_s")[t >= 0.999]
    assert len(set(tau.tolist())) == 1                 # held at the reading before 1.0 s
    q3 = rec.series("m3", "q")
    k = int(round(1.0 * 1000))
    assert q3[k] - q3[k - 1] == pytest.approx(0.01, abs=2e-3)


@pytest.mark.parametrize(("event", "module", "expected"), [
    ({"actuator_effectiveness": 0.5}, "m1", "actuator"),
    ({"actuator_effectiveness": 0.3}, "m3", "actuator"),
    ({"torque_sensor_stuck": True}, "m1", "torque_sensor"),
    ({"torque_sensor_offset": 8.0}, "m3", "torque_sensor"),
    ({"encoder_stuck": True}, "m2", "encoder"),
    ({"encoder_offset": 0.005}, "m1", "encoder"),
    ({"torque_sensor_noise": 5.0}, "m2", "torque_sensor"),
])
def test_each_fault_is_detected_and_named(event, module, expected):
    res = runner.run(sec5([{"t": ONSET, "module": module, **event}]), plots=False)
    m = res.metrics[module]
    assert m["fault_onset_kinds"] == [expected]
    assert len(m["detections_s"]) == 1 and m["detections_s"][0] - ONSET <= 0.1
    assert m["detection_classes"] == [expected] and expected in CLASSES
    others = [n for n in res.scenario.names if n != module]
    assert all(res.metrics[n]["detections_s"] == [] for n in others)
    k_final = m["actuator_effectiveness_estimate_final"]
    if expected != "actuator":                 # K_tau frozen at its pre-fault fit
        t = res.recorder.times
        k_before = res.recorder.series(module, "k_hat")[t < ONSET][-1]
        assert abs(k_final - k_before) <= 0.02
        assert res.cores[res.scenario.names.index(module)].status().values[
            "k_hat_valid"] == "false"


def sec6(events, duration, seed=None):
    return shipped("paper_sec6", events, duration, seed)


@pytest.mark.parametrize(("onset", "event"), [
    (2.0, {"torque_sensor_offset": 1.0}), (3.0, {"torque_sensor_offset": 1.0}),
    (2.5, {"torque_sensor_gain": 115.0}),            # 1.25 x the sensor's 92
])
def test_a_section_vi_sensor_step_near_the_noise_is_detected_and_named(onset, event):
    # Section VI's sensor reads in its own unit (eta = 90.9): a 1 N m offset moves the
    # reading by 0.011 and the torque balance by 0.01 N m (motor side), below the white-noise
    # estimate of the test's statistic and 7 times its measured noise
    res = runner.run(sec6([{"t": onset, "module": "m1", **event}], onset + 0.3), plots=False)
    m = res.metrics["m1"]
    assert m["fault_onset_kinds"] == ["torque_sensor"]
    assert len(m["detections_s"]) == 1 and m["detections_s"][0] - onset <= 0.1
    assert m["detection_classes"] == ["torque_sensor"]


def test_a_section_vi_noise_burst_is_named_and_k_hat_frozen():
    # the campaign's Section VI burst: 0.5 (the sensor's unit) against 0.0005 of its noise
    res = runner.run(sec6([{"t": 2.0, "module": "m1", "torque_sensor_noise": 0.5}], 2.5),
                     plots=False)
    m = res.metrics["m1"]
    assert len(m["detections_s"]) == 1 and m["detections_s"][0] - 2.0 <= 0.1
    assert m["detection_classes"] == ["torque_sensor"]
    assert "noise burst" in res.cores[0].isolation.evidence
    t, k_hat = res.recorder.times, res.recorder.series("m1", "k_hat")
    assert abs(m["actuator_effectiveness_estimate_final"] - k_hat[t < 2.0][-1]) <= 0.02


def test_a_section_vi_actuator_fault_is_still_named_actuator():
    res = runner.run(sec6([{"t": 3.0, "module": "m1", "actuator_effectiveness": 0.5}], 3.5),
                     plots=False)
    assert res.metrics["m1"]["detection_classes"] == ["actuator"]


@pytest.mark.parametrize(("onset", "severity", "seed"), [(4.76, 0.4, 1060), (6.546, 0.2, 1061)])
def test_a_fault_as_the_joint_comes_to_rest_is_named_actuator(onset, severity, seed):
    """Two cases of the full campaign, as drawn there: the fault lands as the joint slows
    into a stick, and the tracking channel's falling stick line flags it within 15 ms. The
    sensor dips at the onset (the link's share of the lost torque) and jumps back as the
    joint comes to rest (stiction holds the link); the return is the larger jump, and taken
    as the onset it read as a sensor step (ratio 1.14 and 1.27: torque_sensor). The onset
    jump is not taken at a stick transition."""
    event = {"t": onset, "module": "m1", "actuator_effectiveness": severity}
    m = runner.run(sec6([event], onset + 0.5, seed), plots=False).metrics["m1"]
    assert len(m["detections_s"]) == 1 and m["detections_s"][0] - onset <= 0.015
    assert m["detection_classes"] == ["actuator"]


@pytest.mark.parametrize(("onset", "module", "seed"),
                         [(8.383, "m1", 8383), (6.751, "m1", 6751), (7.782, "m2", 7782)])
def test_a_mild_fault_flagged_at_a_velocity_reversal_is_named_actuator(onset, module, seed):
    """Section V's joints reverse together at 8.378 s. A mild fault (K_tau = 0.8) there, or
    one flagged there 0.6 and 1.6 s after its onset, saw in its window the link torque swing
    through the stuck joints' reversal and break away (m1's reading by -85 -> -34 -> -15
    N m in two samples at rest, then by -19 and -25 as it sped up by less than half per
    sample): ratio 0.82, 1.02 and 1.25 against the balance, named torque_sensor. Only the
    one-way motion before a reversal in the window is looked at."""
    event = {"t": onset, "module": module, "actuator_effectiveness": 0.8}
    m = runner.run(sec5([event], 8.6, seed), plots=False).metrics[module]
    assert len(m["detections_s"]) == 1 and 8.38 <= m["detections_s"][0] <= 8.4
    assert m["detection_classes"] == ["actuator"]


def test_a_sensor_offset_below_the_reversals_increment_noise_is_found_by_the_step_test():
    """A 10 N m offset on Section V's m1 jumps the reading by 8.8 N m at its sample: below
    6 sigma of tau_s's plain increment noise there (9.6 N m, swollen by the stiction spikes
    of the velocity reversals), above 6 sigma of its robust estimate. Found after the step
    window and named; nobody else flagged."""
    res = runner.run(sec5([{"t": 3.0, "module": "m1", "torque_sensor_offset": 10.0}], 3.5),
                     plots=False)
    m = res.metrics["m1"]
    assert len(m["detections_s"]) == 1 and m["detections_s"][0] - 3.0 <= 0.06
    assert m["detection_classes"] == ["torque_sensor"]
    assert all(res.metrics[n]["detections_s"] == [] for n in ("m2", "m3"))


def test_a_sensor_offset_after_a_reversals_transient_is_found_on_the_robust_balance_floor():
    """A 17 N m offset on Section V's m1 at 6.751 s, 1.5 s after a velocity reversal: the
    torque balance moves by 1.72 N m, below 6 sigma of the step statistic as a plain average
    learned it (1.97 N m, swollen by the post-reversal transients' tails), above 6 sigma of
    its robust estimate. Found after the step window and named; nobody else flagged."""
    event = {"t": 6.751, "module": "m1", "torque_sensor_offset": 17.0}
    res = runner.run(sec5([event], 7.05, 6751), plots=False)
    m = res.metrics["m1"]
    assert len(m["detections_s"]) == 1 and m["detections_s"][0] - 6.751 <= 0.06
    assert m["detection_classes"] == ["torque_sensor"]
    assert all(res.metrics[n]["detections_s"] == [] for n in ("m2", "m3"))


def test_a_section_vi_offset_below_one_samples_jump_is_found_as_a_fitted_level_step():
    """The full campaign's Section VI offset that no row found (0.05 -> 0.587 N m at 6.041 s,
    drawn with seed 50078): the reading falls by 0.0058 over two samples (the onset lands
    inside a control period), each increment below 6 sigma of the reading's second
    difference. A line with a level step fitted across the step window finds it; the
    torque balance moves by its share and the step is named."""
    event = {"t": 6.041, "module": "m1", "torque_sensor_offset": 0.587}
    res = runner.run(sec6([event], 6.3, 50078), plots=False)
    m = res.metrics["m1"]
    assert len(m["detections_s"]) == 1 and m["detections_s"][0] - 6.041 <= 0.06
    assert m["detection_classes"] == ["torque_sensor"]
    assert "level step fitted" in res.cores[0].isolation.evidence


def test_the_sliding_line_step_fit_is_the_least_squares_fit_of_its_window():
    # numpy's least squares as the oracle, at every sample of a sliding window over a trend
    # with steps and noise and a large mean (the running sums re-summed every window)
    n, k = 22, 11
    rng = np.random.default_rng(3)
    t = np.arange(200)
    y = 150.0 + 0.02 * t + 0.5 * (t >= 60) - 0.3 * (t >= 140) + rng.normal(0, 0.01, t.size)
    x = np.arange(n)
    design = np.stack([np.ones(n), x, (x >= k).astype(float)], 1)
    fit = LineStepFit(n, k)
    assert fit.step_sd == pytest.approx(np.sqrt(np.linalg.inv(design.T @ design)[2, 2]))
    for i, v in enumerate(y):
        fit.push(float(v))
        assert fit.full() == (i >= n - 1)
        if not fit.full():
            continue
        window = y[i - n + 1:i + 1]
        beta, rss = np.linalg.lstsq(design, window, rcond=None)[:2]
        a, b, c, r = fit.solve()
        assert (a, b, c) == pytest.approx(tuple(beta), abs=1e-9)
        assert fit.step() == pytest.approx(beta[2], abs=1e-9)
        assert r == pytest.approx(float(rss[0]), rel=1e-6, abs=1e-12)
    with pytest.raises(ValueError, match="0 < k < n"):
        LineStepFit(10, 10)


def test_no_sensor_signature_in_a_fault_free_run_with_a_payload_step():
    s = sec5([{"t": 0.8, "payload_mass": 3.0}], 2.0)
    res = runner.run(s, plots=False)
    assert all(res.metrics[n]["detections_s"] == [] for n in s.names)


def test_snapshot_keeps_the_class_and_reset_ends_the_policy():
    res = runner.run(sec5([{"t": ONSET, "module": "m2", "encoder_stuck": True}]), plots=False)
    core = res.cores[1]
    assert core.fault and core.encoder_off and core.sensor_suspect
    fresh = runner.build_cores(res.scenario)[1]
    fresh.restore(core.snapshot())
    assert fresh.fault and fresh.fault_class == "encoder" and fresh.encoder_off
    old = core.snapshot()
    del old["isolation"]                     # a snapshot of before isolation still loads
    runner.build_cores(res.scenario)[1].restore(old)
    ok, why = fresh.reset_fault()        # nothing known yet about the fault being gone
    assert not ok and "no residual" in why and fresh.fault
    fresh.step(core.last_time + fresh.control_period, 0.0, 0.0, 0.0)   # one sample, then
    ok, why = fresh.reset_fault()                                      # the rule can judge
    assert ok, why
    assert not fresh.fault and not fresh.encoder_off and fresh.fault_class == "encoder"


def test_no_signature_is_judged_while_the_detector_is_not_armed():
    """A position step the velocity does not explain is an encoder jump when judged, and
    nothing while the module's detector is not armed (its start, a hand-over)."""
    def run(judge_at_jump: bool) -> list[str]:
        iso = runner.build_cores(sec5([], 0.1))[0].isolation
        dt, v, q, found = 1e-3, 0.5, 0.0, []
        for k in range(20):
            q += v * dt + (0.01 if k == 10 else 0.0)       # a 10 mrad slip at sample 10
            judge = judge_at_jump or k != 10
            found.append(iso.observe(dt, q, v, 1.0 + 0.01 * k, 0.0, v, judge=judge))
        return [c for c in found if c]
    assert run(True) == ["encoder"]
    assert run(False) == []


def test_a_frozen_encoder_at_speed_is_named_at_its_first_frozen_sample():
    """Position and velocity repeated while the velocity says the joint moved more than
    encoder_jump: the first frozen sample names the encoder; at a crawl (less than
    encoder_jump per period) the frozen test takes frozen_samples."""
    frozen_samples = runner.build_cores(sec5([], 0.1))[0].config.isolation.frozen_samples

    def first_found(v: float, dt: float) -> int | None:
        iso = runner.build_cores(sec5([], 0.1))[0].isolation
        q = 0.0
        for k in range(20):
            if k < 10:
                q += v * dt                      # frozen from sample 10 on
            if iso.observe(dt, q, v, 1.0 + 0.01 * k, 0.0, v, judge=True):
                return k
        return None
    assert first_found(1.95, 0.005) == 10       # 9.7 mrad per period at 200 Hz
    assert first_found(1.0, 0.001) == 10        # 1 mrad per period at 1 kHz
    # 0.2 mrad per period: the frozen test, at the frozen_samples-th identical reading
    assert first_found(0.2, 0.001) == 10 + frozen_samples - 2


@pytest.mark.parametrize("victim", ["m1", "m2"])
def test_a_frozen_encoder_at_200_hz_does_not_flag_the_other_modules(victim):
    """Frozen at speed and caught only after frozen_samples, the module's controller drove
    its joint into saturation against the frozen position meanwhile (5 periods at 200 Hz),
    and the jolt flagged its neighbours (27 flags in 18 such runs); caught at the first
    sample, none."""
    setup = SETUPS["sec5"]                # as the campaign runs it, every module on auto
    raw = with_rate(base_raw(setup), 200.0, 3.0, setup.gains_for_rate)
    raw["events"] = [{"t": 2.37, "module": victim, "encoder_stuck": True}]
    shift = auto_shift(setup)
    res = runner.run(scenario.from_dict(with_auto(raw, shift)), plots=False)
    m = res.metrics[victim]
    onset = 2.37 + shift
    assert m["detection_classes"] == ["encoder"] and m["detections_s"][0] - onset <= 0.0051
    others = [n for n in res.scenario.names if n != victim]
    assert {n: res.metrics[n]["detections_s"] for n in others} == dict.fromkeys(others, [])


def test_an_encoder_frozen_just_after_a_reversal_is_named_at_the_residual_detection():
    """m1 freezes at 4.206 s, about 15 ms after its velocity reversed (0.026 rad/s: 0.13 mrad a
    period, below encoder_jump), so the frozen test needs frozen_samples; the residual rose
    at the first frozen sample, and the stiction transient in the window read as a
    torque-sensor step (named torque_sensor, both neighbours flagged 33 and 48 ms later, as
    in the full campaign at 200 Hz). A detection at a repeated reading names the encoder."""
    setup = SETUPS["sec5"]
    raw = with_rate(base_raw(setup), 200.0, 5.2, setup.gains_for_rate)
    raw["events"] = [{"t": 4.206, "module": "m1", "encoder_stuck": True}]
    shift = auto_shift(setup)
    res = runner.run(scenario.from_dict(with_auto(raw, shift)), plots=False)
    m = res.metrics["m1"]
    assert m["detection_classes"] == ["encoder"]
    assert m["detections_s"][0] - (4.206 + shift) <= 0.0051
    assert res.metrics["m2"]["detections_s"] == res.metrics["m3"]["detections_s"] == []


def test_a_jump_during_a_reversals_break_away_is_no_onset_evidence():
    """A detection whose window holds a velocity reversal looks only at the one-way motion
    before it. Here the joint reverses and breaks away, speeding up by less than half per
    sample (no stick transition by the speed rule), and the reading swings by 30 during the
    break-away with the torque balance by exactly its share (the command chosen so): ratio
    1, which read as a sensor step before."""
    iso = runner.build_cores(sec5([], 0.1))[0].isolation
    n, dt = iso.nominal, 1e-3
    kappa = n.sensor_gain / n.gear_ratio
    speeds = [0.5] * 20 + [0.004, -0.003] + [-0.004 * 1.4 ** i for i in range(8)]
    q, v0, tau = 0.0, speeds[0], 10.0
    for k, v in enumerate(speeds):
        if k == 26:
            tau += 30.0                  # the link swings as the joint breaks away
        d = 0.0 if k < 26 else -kappa * 30.0
        s = (v > 0.0) - (v < 0.0)
        command = (d + n.rotor_inertia * n.gear_ratio * (v - v0) / dt + n.viscous * v
                   + (n.coulomb + n.static * math.exp(-n.stribeck * v * v)) * s
                   + (n.sensor_gain * tau + n.sensor_offset) / n.gear_ratio)
        q += v * dt
        iso.observe(dt, q, v, tau + 1e-3 * (k % 3), command, v, judge=False)
        v0 = v
    assert iso.classify() == "actuator"
    assert abs(float(iso.evidence.split()[3])) < 0.01     # the noise before the reversal
    # a reversal between two samples, none slower than moving_velocity: the look-back ends
    # at the sign change
    iso = runner.build_cores(sec5([], 0.1))[0].isolation
    q = 0.0
    for k, v in enumerate([0.5] * 20 + [-0.5] * 10):
        q += v * dt
        iso.observe(dt, q, v, 10.0 + 1e-3 * (k % 3), 0.0, v, judge=False)
    assert iso.classify() in ("actuator", "unknown", "torque_sensor")


def test_a_k_hat_above_one_names_the_torque_sensor_once_the_estimate_settled():
    """An actuator delivers at most its command (K_tau <= 1): an estimate above k_above
    (1.1) is a sensor reading high. Not before K_SETTLE_S of armed time (the estimate's start
    transient), not from an estimate at or below the bound, not while not judged."""
    def first_found(k_hat_at, judge=True, samples=3000):
        iso = runner.build_cores(sec5([], 0.1))[0].isolation
        dt, v, q = 1e-3, 0.5, 0.0
        for k in range(samples):
            q += v * dt
            found = iso.observe(dt, q, v, 1.0 + 0.01 * k, 0.0, v, judge=judge,
                                k_hat=k_hat_at(k))
            if found:
                return k, found, iso.evidence
        return None
    assert first_found(lambda k: 1.1) is None
    k, found, why = first_found(lambda k: 1.12)
    assert found == "torque_sensor" and "reads high" in why
    assert k == pytest.approx(1000, abs=2)          # after 1 s armed, not at the first sample
    assert first_found(lambda k: 1.12, judge=False) is None
    k, found, _ = first_found(lambda k: 1.2 if k >= 2000 else 1.0)
    assert found == "torque_sensor" and k == 2000


def test_a_gain_that_fell_on_the_tip_module_is_named_the_torque_sensor_through_k_hat():
    # Section V's tip carries a tenth of the base's link torque (9 against 98 N m RMS), so
    # a gain step of 0.8 has no onset jump the step test sees; the K_tau fit rises instead
    # (the sensor reads a quarter more than the link gets), which no actuator fault can do
    raw = copy.deepcopy(scenario.load_raw(resolve_config("paper_sec5")))
    gain = raw["modules"][2]["torque_sensor"]["gain"]
    raw["duration"], raw["events"] = 7.5, [{"t": 3.0, "module": "m3",
                                            "torque_sensor_gain": 0.8 * gain}]
    res = runner.run(scenario.from_dict(raw), plots=False)
    m = res.metrics["m3"]
    assert len(m["detections_s"]) == 1 and m["detection_classes"] == ["torque_sensor"]
    assert "reads high" in res.cores[2].isolation.evidence
    assert res.metrics["m1"]["detections_s"] == res.metrics["m2"]["detections_s"] == []
    t, k_hat = res.recorder.times, res.recorder.series("m3", "k_hat")
    frozen = k_hat[t > m["detections_s"][0] + 0.01]
    assert frozen.max() - frozen.min() == 0.0 and frozen.max() <= 1.1
    assert res.cores[2].status().values["k_hat_valid"] == "false"
