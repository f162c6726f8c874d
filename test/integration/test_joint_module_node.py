"""The joint_module node in-process: its interface, its parameters, one closed step."""
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core import params
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.joint_module_node import HELD_WATCH_SAMPLES, NODE_PARAMS, JointModuleNode
from test.rosutil import ros_context, spin_until

ROOT = Path(__file__).resolve().parents[2]


def test_subscribes_only_to_its_own_topics_and_clock():
    with ros_context() as (ctx, ex):
        node = JointModuleNode("m2", context=ctx,
                               parameter_overrides=[Parameter("use_sim_time", value=True)])
        try:
            subs = {name for name, _ in node.get_subscriber_names_and_types_by_node(
                "joint_module", "/mrr/m2")}
            assert subs == {"/mrr/m2/encoder", "/mrr/m2/torque", "/clock"}
            pubs = {name for name, _ in node.get_publisher_names_and_types_by_node(
                "joint_module", "/mrr/m2")}
            assert {"/mrr/m2/command", "/mrr/m2/fault", "/mrr/m2/residual",
                    "/diagnostics"} <= pubs
            assert not [p for p in pubs if p.startswith("/mrr/") and "/m2/" not in p]
        finally:
            node.destroy_node()


def test_declared_parameters_equal_the_schema():
    with ros_context() as (ctx, _):
        node = JointModuleNode("m1", context=ctx)
        try:
            declared = set(node._parameters) - {"use_sim_time", "start_type_description_service"}
            schema = {name for name, _, _ in params.parameter_specs()}
            assert declared == schema | set(NODE_PARAMS) | {"module"}
            desc = node.describe_parameter("controller.k_d")
            assert "K_D" in desc.description and desc.floating_point_range[0].from_value == 0.0
        finally:
            node.destroy_node()


@pytest.mark.parametrize("override, message", [
    (Parameter("controller.k_d", value=-1.0), "controller.k_d: must be >= 0, got -1.0"),
    (Parameter("observer.k1", value=0.0), "observer.k1: must be > 0, got 0.0"),
    (Parameter("controller.adaptation_rates", value=[1.0]),
     "controller.adaptation_rates: expected 6 numbers"),
    (Parameter("trajectory.type", value="ramp"), "trajectory.type: must be one of"),
])
def test_invalid_parameters_are_refused_at_start_up(override, message):
    with ros_context() as (ctx, _):
        with pytest.raises(ConfigError, match=message.replace("[", r"\[")):
            JointModuleNode("m1", context=ctx, parameter_overrides=[override])


def test_params_file_of_the_paper_is_loaded():
    args = ["--ros-args", "--params-file", str(ROOT / "config/params/paper_sec6.yaml")]
    with ros_context(args) as (ctx, _):
        node = JointModuleNode("m1", context=ctx)
        try:
            assert node.get_parameter("controller.lam").value == 40.0
            assert node.core.config.observer.k2 == 20.0
            assert node.core.trajectory(1.0) != (0.0, 0.0, 0.0)
        finally:
            node.destroy_node()


def test_answers_each_measurement_with_a_command_of_the_same_stamp_and_latches_fault():
    with ros_context() as (ctx, ex):
        node = JointModuleNode("m1", context=ctx, parameter_overrides=[
            Parameter("detector.threshold", value=0.05),
            Parameter("detector.arm_delay", value=0.0)])
        probe, commands, enc, tor = sample_probe(ctx, ex, node)
        faults = []
        probe.create_subscription(Bool, "/mrr/m1/fault", faults.append, protocol.LATCHED_QOS)
        try:
            assert spin_until(ex, lambda: enc.get_subscription_count() == 1
                              and tor.get_subscription_count() == 1 and faults)
            assert faults[-1].data is False          # latched state seen by a late joiner
            for k, (qdot, tau_s) in enumerate([(0.0, 0.0), (0.0, 0.0), (5.0, 0.0)]):
                t = 0.001 * k
                tor.publish(protocol.torque_msg("m1", t, tau_s))   # order must not matter
                enc.publish(protocol.encoder_msg("m1", t, 0.0, qdot))
                assert spin_until(ex, lambda n=k: len(commands) == n + 1)
                assert protocol.stamp_key(commands[-1].header.stamp) == \
                    protocol.stamp_key(protocol.to_stamp(t))
            assert spin_until(ex, lambda: faults and faults[-1].data is True)
            # a run-time parameter change rebuilds the core: the latched flag and the learned
            # estimates go on (latched until reset, not until the next parameter change)
            k_hat = node.core.health.k_hat
            assert node.set_parameters([Parameter("detector.threshold", value=0.06)])[0] \
                .successful
            assert node.core.fault and node.core.detector.threshold == 0.06
            assert node.core.health.k_hat == k_hat
            assert spin_until(ex, lambda: len(faults) >= 2)       # the heartbeat after it
            assert faults[-1].data is True
        finally:
            probe.destroy_node()
            node.destroy_node()


def test_an_encoder_saying_the_command_was_not_applied_makes_a_held_joint():
    """The bridge's encoder effort (the command applied over the last period): 0 while the
    module's last command was not is a hold (WARN held), applied again is not; an effort
    of two values is refused like any malformed sample."""
    with ros_context() as (ctx, ex):
        node = JointModuleNode("m1", context=ctx, parameter_overrides=[
            Parameter("detector.threshold", value=0.05)])
        probe, commands, enc, tor = sample_probe(ctx, ex, node)
        statuses = []
        probe.create_subscription(DiagnosticArray, "/diagnostics",
                                  lambda m: statuses.extend(m.status), 10)

        def sample(k, applied):
            t = 0.5 + 0.001 * k
            q = node.core.trajectory(0.5)[0]
            many = isinstance(applied, list)
            msg = protocol.encoder_msg("m1", t, q, 0.0, None if many else applied)
            if many:
                msg.effort = applied
            tor.publish(protocol.torque_msg("m1", t, 0.0))
            enc.publish(msg)
            n = len(commands)
            assert spin_until(ex, lambda: len(commands) > n)
            return commands[-1].effort[0]

        def state():
            return {v.key: v.value for v in statuses[-1].values}["state"] if statuses else None

        try:
            assert spin_until(ex, lambda: enc.get_subscription_count() == 1
                              and tor.get_subscription_count() == 1)
            tau = sample(0, None)
            assert tau != 0.0 and not node.core.held
            sample(1, 0.0)
            assert node.core.held
            assert spin_until(ex, lambda: state() == "held")
            assert statuses[-1].level == DiagnosticStatus.WARN
            tau = sample(2, 0.0)
            tau = sample(3, tau)                       # released: its command was applied
            assert not node.core.held
            assert spin_until(ex, lambda: state() == "ok")
            rejected = node.core.rejected
            assert sample(4, [tau, tau]) == 0.0 and node.core.rejected == rejected + 1
        finally:
            probe.destroy_node()
            node.destroy_node()


def test_rejects_parameter_change_out_of_range_at_run_time():
    with ros_context() as (ctx, ex):
        node = JointModuleNode("m1", context=ctx)
        probe = rclpy_node(ctx)
        ex.add_node(node)
        ex.add_node(probe)
        client = probe.create_client(SetParameters, "/mrr/m1/joint_module/set_parameters")
        try:
            assert spin_until(ex, client.service_is_ready)
            future = client.call_async(SetParameters.Request(parameters=[
                Parameter("detector.threshold", value=-1.0).to_parameter_msg()]))
            assert spin_until(ex, future.done)
            result = future.result().results[0]
            assert not result.successful and "detector.threshold" in result.reason
            future = client.call_async(SetParameters.Request(parameters=[
                Parameter("detector.threshold", value=0.5).to_parameter_msg()]))
            assert spin_until(ex, future.done) and future.result().results[0].successful
            assert node.core.detector.threshold == 0.5
        finally:
            probe.destroy_node()
            node.destroy_node()


def test_an_unstable_rate_is_refused_and_a_marginal_one_reported_warn():
    with ros_context() as (ctx, ex):
        with pytest.raises(ConfigError, match=r"controller\.lam \* \(1/control_rate\) = 1\.0 "
                                              r"must be < 1"):
            JointModuleNode("m1", context=ctx, parameter_overrides=[
                Parameter("control_rate", value=100.0)])
        node = JointModuleNode("m1", context=ctx)
        probe = rclpy_node(ctx)
        ex.add_node(node)
        ex.add_node(probe)
        statuses = []
        probe.create_subscription(DiagnosticArray, "/diagnostics",
                                  lambda m: statuses.extend(m.status), 10)
        try:
            result = node.set_parameters([Parameter("control_rate", value=100.0)])[0]
            assert not result.successful and "must be < 1" in result.reason
            assert node.core.control_period == 0.001
            assert node.set_parameters([Parameter("controller.lam", value=70.0)])[0].successful
            assert node.set_parameters([Parameter("control_rate", value=100.0)])[0].successful
            assert node.core.control_period == 0.01
            assert spin_until(ex, lambda: any(s.name == "mrr/m1/configuration"
                                              for s in statuses), timeout=5.0)
            config = next(s for s in statuses if s.name == "mrr/m1/configuration")
            assert config.level == DiagnosticStatus.WARN and "marginal" in config.message
            assert config.hardware_id == "m1"
        finally:
            probe.destroy_node()
            node.destroy_node()


def rclpy_node(ctx):
    return Node("probe", context=ctx)


def sample_probe(ctx, ex, node):
    """A probe node next to module m1's ``node``, both on ``ex``: the commands it receives
    (a list) and publishers of m1's encoder and torque."""
    probe = rclpy_node(ctx)
    ex.add_node(node)
    ex.add_node(probe)
    commands = []
    probe.create_subscription(JointState, "/mrr/m1/command", commands.append,
                              protocol.COMMAND_QOS)
    enc = probe.create_publisher(JointState, "/mrr/m1/encoder", protocol.STREAM_QOS)
    tor = probe.create_publisher(WrenchStamped, "/mrr/m1/torque", protocol.STREAM_QOS)
    return probe, commands, enc, tor


def test_steps_missed_after_a_silence_past_the_lease_are_a_hand_over():
    """The bridge brakes a module it noticed lost (liveliness lease): samples that come back
    after a wall-clock silence of about the lease with more than HELD_MIN_PERIODS steps missed
    start a new time base, even when the simulated gap is shorter than input.max_gap (a slow
    lockstep run), and also when the gap comes only after the sample queued during the
    silence (the module itself stalled); a silence without missed steps (lockstep waiting for
    another module) or with one (message loss), or missed steps without a silence, do not."""
    with ros_context() as (ctx, ex):
        node = JointModuleNode("m1", context=ctx)
        probe, commands, enc, tor = sample_probe(ctx, ex, node)

        def sample(t):
            tor.publish(protocol.torque_msg("m1", t, 0.0))
            enc.publish(protocol.encoder_msg("m1", t, 0.0, 0.0))
            n = len(commands)
            assert spin_until(ex, lambda: len(commands) > n)

        try:
            assert spin_until(ex, lambda: enc.get_subscription_count() == 1
                              and tor.get_subscription_count() == 1)
            assert node.core.gaps == 0
            for t in (0.0, 0.001, 0.002, 0.010):   # seven samples lost: no silence
                sample(t)
            assert node.core.gaps == 0
            time.sleep(protocol.LIVELINESS_LEASE_S + 0.05)   # the silence is the stimulus
            sample(0.011)                               # no step missed: no hand-over
            sample(0.013)                               # one lost: a loss, not a hold
            t = 0.014
            for _ in range(HELD_WATCH_SAMPLES):
                sample(t)
                t = round(t + 0.001, 6)
            assert node.core.gaps == 0
            t -= 0.001
            time.sleep(protocol.LIVELINESS_LEASE_S + 0.05)
            sample(round(t + 0.034, 6))      # 33 steps missed, 0.034 s < input.max_gap
            assert node.core.gaps == 1
            t += 0.034
            time.sleep(protocol.LIVELINESS_LEASE_S + 0.05)     # the module stalled: it
            sample(round(t + 0.001, 6))                        # answers the queued sample
            sample(round(t + 0.085, 6))      # then the bridge's hold, with no silence
            assert node.core.gaps == 2
        finally:
            probe.destroy_node()
            node.destroy_node()
