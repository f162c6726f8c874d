"""Property-based tests of the module core (hypothesis): for any bounded input stream the
command is finite and within saturation, the estimates stay in their projection bounds, and a
single bad sample neither crashes the core nor leaks NaN into later steps."""
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrr_ftc_nodes.core.module import INVALID_INPUT, OK, JointModuleCore
from mrr_ftc_nodes.core.params import build_module_config
from mrr_ftc_nodes.core.trajectory import paper_sec5

CONFIG = build_module_config({"controller": {"torque_limit": 50.0}})
DT = 0.001

sample = st.tuples(st.floats(-3.0, 3.0), st.floats(-20.0, 20.0), st.floats(-500.0, 500.0))
bad_value = st.sampled_from([math.nan, math.inf, -math.inf, 1e9])


def assert_sane(core, out):
    assert math.isfinite(out.tau_c) and abs(out.tau_c) <= CONFIG.controller.torque_limit
    assert math.isfinite(out.residual) and math.isfinite(out.k_hat)
    c = CONFIG.controller
    for v, lo, hi in zip(core.controller.theta_hat, c.theta_min, c.theta_max, strict=True):
        assert lo <= v <= hi
    assert 0.0 <= core.health.k_hat <= 1.5


@settings(max_examples=60, deadline=None)
@given(st.lists(sample, min_size=1, max_size=300))
def test_bounded_inputs_give_bounded_commands_and_estimates(stream):
    core = JointModuleCore(CONFIG, paper_sec5(), DT)
    for k, (q, qdot, tau_s) in enumerate(stream):
        out = core.step(k * DT, q, qdot, tau_s)
        assert out.state == OK
        assert_sane(core, out)


@settings(max_examples=60, deadline=None)
@given(st.lists(sample, min_size=2, max_size=120), st.integers(0, 119),
       st.integers(0, 2), bad_value)
def test_one_bad_sample_is_rejected_and_does_not_propagate(stream, at, field, bad):
    at = at % len(stream)
    core = JointModuleCore(CONFIG, paper_sec5(), DT)
    for k, values in enumerate(stream):
        values = list(values)
        if k == at:
            values[field] = bad
        out = core.step(k * DT, *values)
        if k == at:
            assert out.state == INVALID_INPUT and out.tau_c == 0.0 and out.reason
        else:
            assert out.state == OK
            assert_sane(core, out)


@settings(max_examples=30, deadline=None)
@given(st.lists(sample, min_size=3, max_size=50), st.integers(1, 49))
def test_time_that_does_not_advance_is_rejected(stream, at):
    at = 1 + at % (len(stream) - 1)
    core = JointModuleCore(CONFIG, paper_sec5(), DT)
    for k, values in enumerate(stream):
        t = (k - 1) * DT if k == at else k * DT       # a duplicated stamp
        out = core.step(t, *values)
        assert out.state == (INVALID_INPUT if k == at else OK)


def test_snapshot_restore_round_trip_resumes_estimates_and_latched_flag():
    core = JointModuleCore(build_module_config({"detector": {"arm_delay": 0.0,
                                                             "threshold": 0.01}}),
                           paper_sec5(), DT)
    for k in range(200):
        core.step(k * DT, 0.0, 0.0 if k < 150 else 3.0, 10.0)
    assert core.detector.fault
    state = core.snapshot()
    fresh = JointModuleCore(core.config, core.trajectory, DT)
    fresh.restore(state)
    assert fresh.controller.theta_hat == core.controller.theta_hat
    assert fresh.detector.fault and fresh.detector.detections == core.detector.detections
    assert fresh.health.k_hat == core.health.k_hat
    bad = dict(state, theta_hat=[1.0, 2.0])
    other = JointModuleCore(core.config, core.trajectory, DT)
    before = list(other.controller.theta_hat)
    try:
        other.restore(bad)
    except ValueError:
        pass
    else:
        raise AssertionError("a malformed state was accepted")
    assert other.controller.theta_hat == before       # nothing half-restored


def test_a_module_started_off_its_trajectory_blends_in_smoothly():
    core = JointModuleCore(build_module_config(), paper_sec5(), DT)
    q0 = 0.8                                   # far from q_d(5) with the joint at rest
    out = core.step(5.0, q0, 0.0, 0.0)
    assert abs(out.q_e) < 1e-12                # the reference starts where the joint is
    assert abs(out.tau_c) < 20.0               # no full-scale kick
    tau = core.config.controller.start_blend_time
    q_d_late = paper_sec5()(5.0 + 25 * tau)[0]
    core2 = JointModuleCore(build_module_config(), paper_sec5(), DT)
    core2.step(5.0, q0, 0.0, 0.0)
    assert core2.step(5.0 + 25 * tau, q_d_late, 0.0, 0.0).q_d == q_d_late  # blend is gone


def test_adaptation_holds_while_the_start_blend_is_far_from_the_trajectory():
    """A module restarted next to a braked joint: the joint does not follow the blend, yet
    the estimate stays as resumed until the blend offset is within start_adaptation_hold;
    then (22) runs again."""
    config = build_module_config()
    core = JointModuleCore(config, paper_sec5(), DT)
    resumed = list(core.controller.theta_hat)
    t0, q_braked = 5.0, 0.8
    offsets = []
    for k in range(int(1.0 / DT)):                     # 1 s on the brake
        out = core.step(t0 + k * DT, q_braked, 0.0, 0.0)
        offsets.append(abs(out.q_d - paper_sec5()(t0 + k * DT)[0]))
    assert min(offsets) > config.controller.start_adaptation_hold
    assert core.controller.theta_hat == resumed
    late = t0 + 25 * config.controller.start_blend_time   # blend over: tracking error adapts
    for k in range(int(1.0 / DT), int(round((late - t0) / DT))):   # samples without a gap
        core.step(t0 + k * DT, q_braked, 0.0, 0.0)
    traj = paper_sec5()
    for k in range(200):
        q_d, qdot_d, _ = traj(late + k * DT)
        core.step(late + k * DT, q_d + 0.01, qdot_d, 0.0)
    assert core.controller.theta_hat != resumed


@settings(max_examples=30, deadline=None)
@given(st.lists(sample, min_size=2, max_size=120))
def test_a_sample_that_reports_the_core_s_own_command_changes_nothing(stream):
    # lockstep: the drive applied exactly what the module sent (ROS lockstep == offline)
    told, untold = (JointModuleCore(CONFIG, paper_sec5(), DT) for _ in range(2))
    last = None
    for k, values in enumerate(stream):
        a = told.step(k * DT, *values, applied=last)
        b = untold.step(k * DT, *values)
        assert a == b
        last = a.tau_c if a.tau_c != 0.0 else None     # 0 would say "held" (docstring)


def test_the_torque_the_sample_says_was_applied_is_the_observers_input():
    # a command that came late or was lost: the drive kept the one before on the actuator
    cores = [JointModuleCore(CONFIG, paper_sec5(), DT) for _ in range(3)]
    first = [c.step(0.0, 0.0, 0.1, 5.0).tau_c for c in cores]
    assert first[0] == first[1] == first[2] != 0.0
    sent, other, untold = (c.step(DT, 1e-4, 0.1, 5.0, applied=a) for c, a in
                           zip(cores, (first[0], first[0] + 5.0, None), strict=True))
    assert sent.residual == untold.residual          # as it sent: the same as not told
    # 5 N m more on the actuator over one period moves the observer's estimate by about
    # DT * 5 / M (eqs. 35-38, M = I_m gamma of the nominal model; its gains take a little
    # of it back within the period's sub-steps)
    m = CONFIG.nominal.rotor_inertia * CONFIG.nominal.gear_ratio
    assert other.residual - sent.residual == pytest.approx(DT * 5.0 / m, rel=0.1)
