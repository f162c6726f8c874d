"""A joint_module process killed with SIGKILL right after a detection: the event is on disk,
and the restarted process reports the latched fault from its saved state."""
import json
import os
import signal
import subprocess
import sys

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from test.rosutil import domain_for, ros_context, spin_until


def start_module(tmp_path):
    return subprocess.Popen(
        [sys.executable, "-m", "mrr_ftc_nodes.joint_module_node", "--ros-args",
         "-p", "module:=m1", "-p", "detector.arm_delay:=0.0",
         "-p", f"state_file:={tmp_path / 'm1.state.json'}",
         "-p", f"event_log:={tmp_path / 'events.jsonl'}"],
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"),
        stdout=open(tmp_path / "m1.log", "a"), stderr=subprocess.STDOUT)


def test_sigkill_after_detection_keeps_the_event_and_the_latched_flag(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(9)))
    procs = [start_module(tmp_path)]
    try:
        with ros_context() as (ctx, ex):
            probe = Node("probe", context=ctx)
            ex.add_node(probe)
            faults, commands = [], []
            probe.create_subscription(Bool, "/mrr/m1/fault", faults.append,
                                      protocol.LATCHED_QOS)
            probe.create_subscription(JointState, "/mrr/m1/command", commands.append,
                                      protocol.COMMAND_QOS)
            enc = probe.create_publisher(JointState, "/mrr/m1/encoder", protocol.STREAM_QOS)
            tor = probe.create_publisher(WrenchStamped, "/mrr/m1/torque", protocol.STREAM_QOS)
            assert spin_until(ex, lambda: enc.get_subscription_count() == 1
                              and tor.get_subscription_count() == 1 and faults, timeout=20)
            for k, qdot in enumerate([0.0, 3.0]):
                enc.publish(protocol.encoder_msg("m1", 0.001 * k, 0.0, qdot))
                tor.publish(protocol.torque_msg("m1", 0.001 * k, 0.0))
                assert spin_until(ex, lambda n=k: len(commands) > n, timeout=10)
            assert spin_until(ex, lambda: faults[-1].data is True, timeout=10)
            procs[0].send_signal(signal.SIGKILL)
            procs[0].wait(timeout=10)
            events = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
            assert [e["event"] for e in events] == ["fault_raised"]
            assert events[0]["module"] == "m1" and events[0]["t"] == 0.001

            faults.clear()
            procs.append(start_module(tmp_path))
            # the restarted module publishes its resumed, latched flag without any sample
            assert spin_until(ex, lambda: faults and faults[-1].data is True, timeout=20)
            probe.destroy_node()
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
