"""~/reset_fault of a module process started as the README starts it (`mrr module`, its
main() serving the per-step path from the lean loop): refused while the residual is above the
threshold, accepted once it is below, through `mrr reset`; logged in the event log and the
state file under the default per-module folder, and the cleared flag is published; the same
command started again resumes from that folder."""
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from mrr_ftc_nodes import protocol
from test.rosutil import domain_for, ros_context, spin_until

MRR = Path(sys.executable).parent / "mrr"
SERVICE = "/mrr/m1/joint_module/reset_fault"


def test_reset_fault_refused_while_the_residual_is_high_then_accepted_and_logged(
        tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(84)))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log = open(tmp_path / "m1.log", "w")
    proc = subprocess.Popen([str(MRR), "module", "m1", "--ros-args",
                             "-p", "detector.arm_delay:=0.0", "-p", "detector.threshold:=0.01"],
                            cwd=tmp_path, env=env, stdout=log, stderr=subprocess.STDOUT)
    folder = tmp_path / "results/modules/m1"          # the documented default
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
            client = probe.create_client(Trigger, SERVICE)
            assert spin_until(ex, lambda: enc.get_subscription_count() == 1
                              and tor.get_subscription_count() == 1 and faults
                              and client.service_is_ready(), timeout=30)

            def sample(k, qdot):
                enc.publish(protocol.encoder_msg("m1", 0.001 * k, 0.0, qdot))
                tor.publish(protocol.torque_msg("m1", 0.001 * k, 0.0))
                assert spin_until(ex, lambda: len(commands) > k, timeout=10)

            sample(0, 0.0)
            sample(1, 3.0)                 # a velocity jump the observer cannot explain
            assert spin_until(ex, lambda: faults[-1].data is True, timeout=10)

            future = client.call_async(Trigger.Request())
            assert spin_until(ex, future.done, timeout=10)
            refused = future.result()
            assert not refused.success
            assert "still above the threshold 0.01 rad/s" in refused.message
            assert faults[-1].data is True

            for k in range(2, 22):         # at rest: the residual decays below the threshold
                sample(k, 0.0)
            faults.clear()
            out = subprocess.run([str(MRR), "reset", "m1"], env=env, capture_output=True,
                                 text=True, timeout=60)
            assert out.returncode == 0, out.stderr
            assert out.stdout.startswith("m1: fault reset at t = 0.021 s")
            assert spin_until(ex, lambda: faults and faults[-1].data is False, timeout=10)
            probe.destroy_node()
        events = [json.loads(x) for x in (folder / "fault_events.jsonl").read_text()
                  .splitlines()]
        assert [(e["event"], e["t"]) for e in events] == [("fault_raised", 0.001),
                                                          ("fault_reset", 0.021)]
        detector = json.loads((folder / "state.json").read_text())["detector"]
        assert detector["fault"] is False and detector["resets"] == [0.021]
        assert detector["detections"] == [0.001]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
        again = subprocess.Popen([str(MRR), "module", "m1"], cwd=tmp_path, env=env,
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        guard = threading.Timer(30.0, again.kill)          # bounded: a hung start fails
        guard.start()
        lines = []
        for line in again.stdout:
            lines.append(line)
            if "ready, threshold" in line:
                break
        again.send_signal(signal.SIGINT)
        again.wait(timeout=20)
        guard.cancel()
        assert any(f"resumed from {folder / 'state.json'}: fault latched = False" in x
                   for x in lines), lines
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(timeout=10)
        log.close()
