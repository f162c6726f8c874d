"""The core reports its own status (waiting, tracking, fault, refused input, stale), and one
helper turns statuses into /diagnostics messages."""
import math

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus

from mrr_ftc_nodes.core import status as st
from mrr_ftc_nodes.core.module import INVALID_INPUT, JointModuleCore
from mrr_ftc_nodes.core.params import build_module_config
from mrr_ftc_nodes.core.trajectory import paper_sec5
from mrr_ftc_nodes.diagnostics import diagnostic_array, to_msg

DT = 0.001


def core(**detector):
    cfg = build_module_config({"detector": {"arm_delay": 0.0, "threshold": 0.01, **detector},
                               "input": {"timeout": 0.5}})
    return JointModuleCore(cfg, paper_sec5(), DT)


def test_waiting_then_tracking_with_its_values():
    c = core()
    s = c.status()
    assert (s.level, s.message, s.values["state"], s.values["samples"]) == (
        st.OK, "waiting for measurements", "waiting", "0")
    c.step(0.0, 0.0, 0.0, 0.0)
    s = c.status()
    assert (s.level, s.message, s.values["state"]) == (st.OK, "tracking", "ok")
    assert set(s.values) == {"residual", "threshold", "k_hat", "state", "samples", "rejected",
                            "gaps", "k_hat_valid", "fault_class", "fault_evidence",
                            "k_hat_detector", "k_threshold"}
    assert s.values["threshold"] == "0.01" and s.values["samples"] == "1"


def test_a_rejected_sample_is_an_error_until_one_is_accepted():
    c = core()
    c.step(0.0, 0.0, 0.0, 0.0)
    out = c.reject("encoder: expected name [m1]")
    assert out.state == INVALID_INPUT and out.tau_c == 0.0 and math.isnan(out.q_d)
    s = c.status()
    assert (s.level, s.message, s.values["state"]) == (st.ERROR, "encoder: expected name [m1]",
                                                      INVALID_INPUT)
    c.step(0.001, math.nan, 0.0, 0.0)                 # refused by the core itself
    assert c.status().message == "q is not finite (nan)"
    c.step(0.002, 0.0, 0.0, 0.0)
    assert c.status().level == st.OK
    assert (c.samples, c.rejected) == (4, 2)


def test_stale_until_the_next_sample_and_fault_is_warn():
    c = core(threshold=0.05)
    c.step(0.0, 0.0, 0.0, 0.0)
    c.mark_stale()
    s = c.status()
    assert (s.level, s.values["state"]) == (st.STALE, "stale")
    assert s.message == "no measurement for more than 0.5 s"
    c.step(0.001, 0.0, 0.0, 0.0)
    assert not c.stale and c.status().level == st.OK
    c.step(0.002, 0.0, 5.0, 0.0)                      # velocity the observer did not expect
    s = c.status()
    assert (s.level, s.values["state"]) == (st.WARN, "fault")
    # 5 rad/s while the position stood still: the encoder contradicts itself
    assert s.message == "encoder fault latched at t = 0.002 s"
    assert (s.values["fault_class"], s.values["k_hat_valid"]) == ("encoder", "false")


def test_commissioning_is_warn_until_the_window_of_motion_is_learned():
    c = core(threshold="auto", commissioning_time=0.5)
    c.step(0.0, 0.0, 0.0, 0.0)
    s = c.status()
    assert (s.level, s.values["state"], s.values["threshold"]) == (
        st.WARN, "commissioning", "nan")
    assert s.message == "commissioning: 0.0 of 0.5 s of motion learned"
    k = 1
    while c.detector.commissioning and k < 2000:     # on the reference, a live sensor
        q_d, qdot_d, _ = c.trajectory(k * DT)
        c.step(k * DT, q_d, qdot_d, 1e-3 * (k % 7))
        k += 1
    # armed after 0.5 s of motion (the reference's slow stretches near reversals do not count)
    assert 0.5 - DT <= (k - 1) * DT < 1.0
    s = c.status()
    assert (s.level, s.values["state"]) == (st.OK, "ok")
    assert float(s.values["threshold"]) > 0.0


def test_a_rebuilt_core_continues_the_report():
    old = core()
    old.step(0.0, 0.0, 0.0, 0.0)
    old.reject("bad")
    new = core()
    new.continue_status(old)
    s = new.status()
    assert (s.level, s.values["samples"], s.values["rejected"]) == (st.ERROR, "2", "1")


def test_statuses_become_diagnostic_messages():
    status = st.Status(st.STALE, "no data", {"step": 3, "rate": 1.5}).named("mrr/m1", "m1")
    msg = to_msg(status)
    assert msg.level == DiagnosticStatus.STALE
    assert (msg.name, msg.hardware_id, msg.message) == ("mrr/m1", "m1", "no data")
    assert [(kv.key, kv.value) for kv in msg.values] == [("step", "3"), ("rate", "1.5")]
    array = diagnostic_array([st.Status(level, "") for level in (st.OK, st.WARN, st.ERROR)],
                             stamp=Time(sec=7))
    assert [s.level for s in array.status] == [DiagnosticStatus.OK, DiagnosticStatus.WARN,
                                               DiagnosticStatus.ERROR]
    assert array.header.stamp.sec == 7



def held_commands(applied, steps: int = 100):
    """The joint stands still (braked) from 0.5 s while the reference moves on; each
    sample says ``applied(last command)`` was applied."""
    c = core(threshold=0.05)
    q0 = c.trajectory(0.5)[0]
    out, last = [], None
    for k in range(steps):
        last = c.step(0.5 + k * DT, q0, 0.0, 0.0, None if last is None else applied(last)).tau_c
        out.append(last)
    return out, c


def test_a_sample_that_says_the_command_was_not_applied_restarts_the_hand_over():
    free, c = held_commands(lambda tau: tau)            # applied, but the joint does not move
    assert not c.held and c.fault          # a joint that does not answer its commands: a fault
    blind, _ = held_commands(lambda tau: None)          # a drive that does not report it
    assert blind == free
    held, c = held_commands(lambda tau: 0.0)
    s = c.status()
    assert c.held and (s.level, s.values["state"]) == (st.WARN, "held")
    assert s.message == "joint held: the drive applies none of its commands"
    # not told, the blend runs on against the standing joint and the command winds up;
    # told, every command is the first of a hand-over from the joint's state (it moves
    # only with the reference's feed-forward)
    assert abs(free[-1] - free[0]) > 50.0 * abs(held[-1] - held[0])
    assert not c.fault and c.detector.detections == []
    q = c.trajectory(0.5)[0]                            # where the joint stands
    c.step(0.6, q, 0.0, 0.0, held[-1])                   # released: applied again
    assert not c.held and c.status().values["state"] == "ok"
    c.step(0.601, q, 0.0, 0.0, 0.0)
    assert c.held
    c.reject("bad")                                      # a zero command of its own: 0 applied
    c.step(0.602, q, 0.0, 0.0, 0.0)                      # is no hold
    assert not c.held


def test_a_rebuilt_core_continues_a_hold():
    _, old = held_commands(lambda tau: 0.0, steps=3)
    assert old.held
    new = core()
    new.continue_status(old)
    assert new.held
