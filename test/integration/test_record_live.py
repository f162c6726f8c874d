"""``mrr record`` on a live graph: a short lockstep run of the sim_bridge and three
joint_module processes recorded into MCAP has every topic of the run, each message decoded
by ``rclpy``; Ctrl-C (SIGINT) and SIGTERM leave a complete file; a recorder SIGKILLed mid-run
leaves a file that reads up to its last chunk."""
import os
import signal
import subprocess
import sys
import time

from rclpy.node import Node
from sensor_msgs.msg import JointState

from mrr_ftc_nodes import protocol
from mrr_sim_bridge import scenario
from mrr_sim_bridge.tools import demo, recorder_node
from test.mcaputil import read_all, read_until_cut
from test.rosutil import domain_for, ros_context, spin_until

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def start(cmd, env, log):
    return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT)


def recorder_command(out):
    return [sys.executable, "-m", "mrr_sim_bridge.tools.cli", "record", "--out", str(out)]


def stop_all(procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.wait()


def wait_subscribed(ex, probe, topic, timeout=90.0):
    return spin_until(ex, lambda: probe.count_subscribers(topic) >= 1, timeout=timeout)


def test_a_live_lockstep_run_recorded_has_every_topic(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(80)))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    raw = scenario.load_raw(os.path.join(ROOT, "config/scenarios/paper_sec5.yaml"))
    raw["duration"] = 1.0
    raw["events"] = [{"t": 0.5, "module": "m1", "actuator_effectiveness": 0.3}]
    scen_file, params = demo.write_inputs(raw, tmp_path)
    log = (tmp_path / "log.txt").open("w")
    out = tmp_path / "live.mcap"
    procs = [start(demo.module_command(m, params, tmp_path), env, log)
             for m in ("m1", "m2", "m3")]
    try:
        procs.append(start(recorder_command(out), env, log))
        with ros_context() as (ctx, ex):
            probe = Node("probe", context=ctx)
            ex.add_node(probe)
            for m in ("m1", "m2", "m3"):       # the recorder has found every module
                assert wait_subscribed(ex, probe, protocol.topic(m, protocol.RESIDUAL))
            probe.destroy_node()
        bridge = start(demo.bridge_command(scen_file, "brake") + ["-p", "exit_on_done:=true"],
                       env, log)
        procs.append(bridge)
        assert bridge.wait(timeout=240) == 0
        procs[3].send_signal(signal.SIGINT)
        assert procs[3].wait(timeout=30) == 0
    finally:
        stop_all(procs)
    topics, summary = read_all(out)       # complete: summary, chunk indexes
    assert summary is not None and summary.chunk_indexes
    expected = {"/clock", "/diagnostics"} | {protocol.topic(m, kind) for m in ("m1", "m2", "m3")
                                             for kind in ("encoder", "torque", "command",
                                                          "residual", "fault")}
    assert expected <= set(topics), sorted(expected - set(topics))
    for m in ("m1", "m2", "m3"):
        for kind in ("encoder", "residual"):
            stamps = [x[1].header.stamp.sec + 1e-9 * x[1].header.stamp.nanosec
                      for x in topics[protocol.topic(m, kind)]]
            assert 0.0 <= min(stamps) and max(stamps) <= 1.0 + 1e-9
    assert any(x[1].data for x in topics["/mrr/m1/fault"])      # the fault flag was recorded
    hardware = {s.hardware_id for x in topics["/diagnostics"] for s in x[1].status}
    assert {"m1", "m2", "m3"} <= hardware


def test_sigterm_finishes_the_file_and_sigkill_loses_at_most_the_open_chunk(tmp_path,
                                                                              monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(81)))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    log = (tmp_path / "log.txt").open("w")
    topic = "/mrr/m9/encoder"
    rate = 200.0
    procs = []
    try:
        with ros_context() as (ctx, ex):
            probe = Node("probe", context=ctx)
            ex.add_node(probe)
            pub = probe.create_publisher(JointState, topic, protocol.STREAM_QOS)
            for sig, name in ((signal.SIGTERM, "term.mcap"), (signal.SIGKILL, "kill.mcap")):
                rec = start(recorder_command(tmp_path / name), env, log)
                procs.append(rec)
                assert wait_subscribed(ex, probe, topic)
                sent = []
                t0 = time.monotonic()
                while time.monotonic() - t0 < 3.0:              # 3 flush periods
                    k = len(sent)
                    pub.publish(protocol.encoder_msg("m9", k / rate, float(k), 0.0))
                    sent.append(time.monotonic())
                    ex.spin_once(timeout_sec=1.0 / rate)
                rec.send_signal(sig)
                rec.wait(timeout=30)
                if sig == signal.SIGTERM:
                    assert rec.returncode == 0
                    topics, summary = read_all(tmp_path / name)
                    assert summary is not None
                    assert len(topics[topic]) == len(sent)
            probe.destroy_node()
    finally:
        stop_all(procs)
    got, error = read_until_cut(tmp_path / "kill.mcap")
    assert error is not None                     # no footer: the writer was killed
    values = [m.position[0] for m in got[topic]]
    assert values == [float(k) for k in range(len(values))]     # a prefix of what was sent
    killed_at = sent[-1]
    lost = len(sent) - len(values)
    window = recorder_node.FLUSH_PERIOD_S + 0.5
    assert lost <= sum(1 for s in sent if s > killed_at - window), (lost, len(sent))
