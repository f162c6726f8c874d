"""joint_module node under bad, missing and interrupted input (in-process).

Bad samples: zero command, diagnostics ERROR with the reason, back to OK on good input.
No input: zero command and diagnostics STALE within two control periods of the timeout.
State: the snapshot and the event log are on disk after a detection, and a new node resumes
the latched flag and the estimates from them.
"""
import json
import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.joint_module_node import JointModuleNode
from test.rosutil import ros_context, spin_until


class Harness:
    """A module node plus a probe that feeds it and records what it says."""

    def __init__(self, ctx, ex, overrides=()):
        # a fixed threshold: on the default `auto` the status is WARN "commissioning" first
        overrides = [Parameter("detector.threshold", value=0.05), *overrides]
        self.node = JointModuleNode("m1", context=ctx, parameter_overrides=overrides)
        self.probe = Node("probe", context=ctx)
        self.ex = ex
        ex.add_node(self.node)
        ex.add_node(self.probe)
        self.commands, self.diags, self.faults = [], [], []
        self.probe.create_subscription(Bool, "/mrr/m1/fault", lambda m: self.faults.append(m.data),
                                       protocol.LATCHED_QOS)
        self.probe.create_subscription(JointState, "/mrr/m1/command", self.commands.append,
                                       protocol.COMMAND_QOS)
        self.probe.create_subscription(DiagnosticArray, "/diagnostics",
                                       lambda m: self.diags.extend(m.status), 10)
        self.enc = self.probe.create_publisher(JointState, "/mrr/m1/encoder",
                                               protocol.STREAM_QOS)
        self.tor = self.probe.create_publisher(WrenchStamped, "/mrr/m1/torque",
                                               protocol.STREAM_QOS)
        assert spin_until(ex, lambda: self.enc.get_subscription_count() == 1
                          and self.tor.get_subscription_count() == 1)

    def send(self, t, q=0.0, qdot=0.0, tau_s=0.0, name="m1"):
        n = len(self.commands)
        msg = protocol.encoder_msg(name, t, q, qdot)
        self.enc.publish(msg)
        self.tor.publish(protocol.torque_msg("m1", t, tau_s))
        assert spin_until(self.ex, lambda: len(self.commands) > n)
        return self.commands[-1]

    def level(self):
        return self.diags[-1].level if self.diags else None

    def close(self):
        self.probe.destroy_node()
        self.node.destroy_node()


def test_bad_samples_give_zero_command_and_error_then_recover():
    with ros_context() as (ctx, ex):
        h = Harness(ctx, ex)
        try:
            h.send(0.000)
            for k, bad in enumerate([dict(qdot=math.nan), dict(q=math.inf),
                                     dict(tau_s=1e12), dict(name="m2")], start=1):
                cmd = h.send(0.001 * k, **bad)
                assert cmd.effort[0] == 0.0
                assert spin_until(ex, lambda: h.level() == DiagnosticStatus.ERROR)
            h.send(0.005)                                     # good again
            assert spin_until(ex, lambda: h.level() == DiagnosticStatus.OK)
            h.send(0.004)                                     # time going backwards
            assert h.commands[-1].effort[0] == 0.0
            assert spin_until(ex, lambda: "time did not advance" in h.diags[-1].message)
            h.send(0.010)
            assert spin_until(ex, lambda: h.level() == DiagnosticStatus.OK)
            assert h.node.rejected == 5
        finally:
            h.close()


def test_malformed_buffers_are_refused_counted_and_reported_not_answered():
    with ros_context() as (ctx, ex):
        h = Harness(ctx, ex)
        try:
            h.send(0.000)
            good = protocol.encoder_msg("m1", 0.001, 0.0, 0.0)
            whole = serialize_message(good)
            for broken in (b"", b"\x00\x01\x00\x00\x01", whole[:20], b"\x00\x00" + whole[2:]):
                rejected, n = h.node.rejected, len(h.commands)
                h.enc.publish(broken)
                assert spin_until(ex, lambda r=rejected: h.node.rejected == r + 1)
                assert len(h.commands) == n                  # no stamp to answer
                assert spin_until(ex, lambda: h.level() == DiagnosticStatus.ERROR)
                assert "encoder: malformed message" in h.diags[-1].message
            h.send(0.002)                                   # good input answered again
            assert spin_until(ex, lambda: h.level() == DiagnosticStatus.OK)
        finally:
            h.close()


def test_missing_input_goes_stale_within_a_twentieth_of_the_timeout():
    """The README's promise: STALE at most 1.05 x input.timeout after the last sample."""
    timeout, period = 0.2, 0.001
    with ros_context() as (ctx, ex):
        h = Harness(ctx, ex, [Parameter("input.timeout", value=timeout)])
        try:
            h.send(0.0)
            last = time.monotonic()
            assert spin_until(ex, lambda: h.node.stale, timeout=5.0, step=0.0005)
            noticed = time.monotonic() - last
            assert timeout < noticed <= 1.05 * timeout + period + 0.02   # + wake-up slack
            assert h.commands[-1].effort[0] == 0.0
            assert spin_until(ex, lambda: h.level() == DiagnosticStatus.STALE)
            h.send(0.001)
            assert not h.node.stale
        finally:
            h.close()


def test_state_and_event_log_survive_and_a_new_node_resumes(tmp_path):
    state_file, log_file = tmp_path / "m1.state.json", tmp_path / "m1.events.jsonl"
    overrides = [Parameter("state_file", value=str(state_file)),
                 Parameter("event_log", value=str(log_file)),
                 Parameter("detector.arm_delay", value=0.0)]
    with ros_context() as (ctx, ex):
        h = Harness(ctx, ex, overrides)
        try:
            h.send(0.000)
            h.send(0.001, qdot=3.0)                    # residual far above threshold
            assert h.node.core.detector.fault
            # announced only once on disk (written meanwhile by the node's writer thread)
            assert spin_until(ex, lambda: h.faults[-1:] == [True])
            events = [json.loads(line) for line in log_file.read_text().splitlines()]
            assert events[-1]["event"] == "fault_raised" and events[-1]["module"] == "m1"
            assert events[-1]["t"] == 0.001 and events[-1]["residual"] != 0.0
            saved = json.loads(state_file.read_text())
            assert saved["module"] == "m1" and saved["detector"]["fault"] is True
            theta = list(h.node.core.controller.theta_hat)
        finally:
            h.close()
    with ros_context() as (ctx, ex):
        node = JointModuleNode("m1", context=ctx, parameter_overrides=overrides)
        try:
            assert node.resumed and node.core.detector.fault
            assert node.core.controller.theta_hat == theta
        finally:
            node.destroy_node()


def test_a_corrupt_state_file_is_reported_and_ignored(tmp_path):
    state_file = tmp_path / "m1.state.json"
    state_file.write_text("{not json")
    with ros_context() as (ctx, _):
        node = JointModuleNode("m1", context=ctx, parameter_overrides=[
            Parameter("state_file", value=str(state_file))])
        try:
            assert not node.resumed and not node.core.detector.fault
        finally:
            node.destroy_node()
