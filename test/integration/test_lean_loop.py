"""The lean loop: per-step subscriptions served outside the executor, everything else by it.

Without a loop the per-step entities are ordinary (an executor delivers raw CDR bytes); while
a loop runs, the executor never takes their messages, and parameter services and timers of
the same node are still served."""
from __future__ import annotations

import time

import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import LivelinessPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from mrr_ftc_nodes.lean_loop import STALL_WARN_S, LeanGroup, LeanLoop
from test.rosutil import domain_for, ros_context, spin_until


def _nodes(executor):
    context = executor.context
    owner = Node("owner", context=context)
    peer = Node("peer", context=context)
    owner.declare_parameter("x", 1.0)
    group = LeanGroup()
    got, wrong = [], []
    sub = owner.create_subscription(JointState, "encoder", got.append, 64,
                                    callback_group=group, raw=True)
    other = owner.create_subscription(JointState, "other", wrong.append, 64)
    ticks = []
    owner.create_timer(0.005, lambda: ticks.append(1))
    pub = peer.create_publisher(JointState, "encoder", 64)
    for node in (owner, peer):
        executor.add_node(node)
    assert spin_until(executor, lambda: pub.get_subscription_count() == 1
                      and sub.handle.get_publisher_count() == 1)
    return owner, peer, group, sub, pub, got, ticks, other


def test_without_a_loop_the_executor_delivers_raw_bytes(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(70)))
    with ros_context() as (_context, executor):
        owner, peer, _group, _sub, pub, got, _ticks, _other = _nodes(executor)
        msg = JointState(name=["m1"], position=[0.25])
        pub.publish(serialize_message(msg))
        assert spin_until(executor, lambda: got)
        assert isinstance(got[0], bytes)
        assert deserialize_message(got[0], JointState).position.tolist() == [0.25]
        owner.destroy_node()
        peer.destroy_node()


def test_loop_takes_the_per_step_messages_and_the_executor_serves_the_rest(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(71)))
    with ros_context() as (_context, executor):
        owner, peer, group, sub, pub, got, ticks, _other = _nodes(executor)
        client = peer.create_client(SetParameters, "/owner/set_parameters")
        assert spin_until(executor, client.service_is_ready)
        future = client.call_async(SetParameters.Request(parameters=[ParameterMsg(
            name="x", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                           double_value=2.0))]))
        for k in range(20):
            pub.publish(serialize_message(JointState(name=["m1"], position=[float(k)])))
        taken = []
        loop = LeanLoop(owner, group, executor, handlers={sub: taken.append})
        loop.run(stop=lambda: future.done() and len(taken) == 20 and len(ticks) >= 2)
        assert future.result().results[0].successful
        assert owner.get_parameter("x").value == 2.0
        assert [deserialize_message(b, JointState).position[0] for b in taken] == \
            [float(k) for k in range(20)]
        assert got == []                       # the executor never took one
        assert loop.messages == 20 and loop.housekeeping >= 1
        assert group.served_by_executor        # handed back after the loop
        owner.destroy_node()
        peer.destroy_node()


def test_a_subscription_taking_message_objects_is_refused(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(72)))
    with ros_context() as (context, executor):
        node = Node("owner", context=context)
        group = LeanGroup()
        node.create_subscription(JointState, "encoder", lambda m: None, 1, callback_group=group)
        with pytest.raises(ValueError, match="encoder: a lean subscription must be raw"):
            LeanLoop(node, group, executor)
        node.destroy_node()


def test_a_handler_that_holds_the_loop_is_reported_by_name(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(73)))
    with ros_context() as (_context, executor):
        owner, peer, group, sub, pub, _got, _ticks, _other = _nodes(executor)
        taken = []

        def slow(data):            # a step that blocks, as an fsync on a busy disk did
            taken.append(data)
            time.sleep(1.5 * STALL_WARN_S)

        pub.publish(serialize_message(JointState(name=["m1"], position=[1.0])))
        loop = LeanLoop(owner, group, executor, handlers={sub: slow})
        loop.run(stop=lambda: len(taken) == 1)
        assert loop.stalls and loop.stalls[0][0] in ("the per-step work",
                                                     "the per-step messages")
        assert loop.stalls[0][1] >= 1.5 * STALL_WARN_S
        owner.destroy_node()
        peer.destroy_node()


def test_a_timer_cancelled_by_a_handler_of_the_same_round_is_not_called(monkeypatch):
    """Both timers are due when the loop waits; the first one's handler cancels the second
    (as the bridge's last command ends its run and cancels its step timer): the second is
    skipped, not called (rcl raises 'timer is canceled', which ended a realtime run)."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(76)))
    with ros_context() as (context, executor):
        node = Node("owner", context=context)
        group = LeanGroup()
        calls = []
        second = None

        def first():
            calls.append("first")
            second.cancel()

        timers = [node.create_timer(0.001, first, callback_group=group)]
        second = node.create_timer(0.001, lambda: calls.append("second"), callback_group=group)
        timers.append(second)
        deadline = time.monotonic() + 5.0
        while any(t.time_until_next_call() > 0 for t in timers):      # both due
            assert time.monotonic() < deadline
        LeanLoop(node, group, executor).run(stop=lambda: bool(calls))
        assert calls == ["first"]
        assert second.is_canceled()
        node.destroy_node()


def test_the_groups_liveliness_events_are_handled_by_the_loop_itself(monkeypatch):
    """A lost lease is handled as it fires, not at the next housekeeping: here there is
    none after the first (period 1000 s), so only the loop can have delivered it."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(74)))
    lease = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
                       liveliness_lease_duration=Duration(seconds=0.2))
    with ros_context() as (context, executor):
        owner, peer = Node("owner", context=context), Node("peer", context=context)
        group = LeanGroup()
        changes = []
        sub = owner.create_subscription(
            JointState, "command", lambda data: None, lease, callback_group=group, raw=True,
            event_callbacks=SubscriptionEventCallbacks(liveliness=changes.append,
                                                       use_default_callbacks=False))
        pub = peer.create_publisher(JointState, "command", lease)
        for node in (owner, peer):
            executor.add_node(node)
        assert spin_until(executor, lambda: sub.handle.get_publisher_count() == 1)
        pub.publish(JointState(name=["m1"]))                 # alive once, then silent
        assert spin_until(executor, lambda: any(c.alive_count for c in changes))
        deadline = time.monotonic() + 10.0
        loop = LeanLoop(owner, group, executor, housekeeping_s=1000.0)
        loop.run(stop=lambda: any(c.not_alive_count for c in changes)
                 or time.monotonic() > deadline)
        assert any(c.not_alive_count for c in changes), "the lost lease was not handled"
        assert loop.housekeeping == 1                  # the executor spun once, at the start
        owner.destroy_node()
        peer.destroy_node()


def test_the_other_qos_events_of_the_group_are_served_between_steps(monkeypatch):
    """An incompatible-QoS event of a per-step subscription is a warning for the executor
    (at a housekeeping), not a per-step entity: still delivered while the loop runs."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(75)))
    reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    with ros_context() as (context, executor):
        owner, peer = Node("owner", context=context), Node("peer", context=context)
        group = LeanGroup()
        warned = []
        owner.create_subscription(
            JointState, "encoder", lambda data: None, reliable, callback_group=group, raw=True,
            event_callbacks=SubscriptionEventCallbacks(incompatible_qos=warned.append))
        for node in (owner, peer):
            executor.add_node(node)
        loop = LeanLoop(owner, group, executor)
        peer.create_publisher(JointState, "encoder", best_effort)
        deadline = time.monotonic() + 10.0
        loop.run(stop=lambda: bool(warned) or time.monotonic() > deadline)
        assert warned and warned[0].total_count >= 1
        owner.destroy_node()
        peer.destroy_node()
