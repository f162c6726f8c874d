"""A bridge restarted under running modules: each module goes safe (stale, zero command)
while the bridge is away and resumes without a manual step when a new bridge starts its
clock again at t = 0 (new time base, estimates kept), without a false fault.

The Section V chain, its three joint_module nodes in this process (one executor with the
bridge, so the test can read their cores), 1 kHz lockstep."""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.joint_module_node import JointModuleNode
from mrr_sim_bridge import scenario
from mrr_sim_bridge.bridge_node import BridgeNode
from mrr_sim_bridge.tools.demo import _stop, module_command
from test.integration.test_lockstep_determinism import flat_parameters
from test.rosutil import domain_for, ros_context, spin_until

ROOT = Path(__file__).resolve().parents[2]


def test_modules_go_safe_and_resume_under_a_restarted_bridge(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(10)))
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw.update(duration=30.0, events=[])
    scen = scenario.from_dict(raw)
    with ros_context() as (ctx, ex):
        modules = [JointModuleNode(name, context=ctx, parameter_overrides=[
            *flat_parameters(scenario.module_parameters(scen, name)),
            Parameter("input.timeout", value=0.3)]) for name in scen.names]
        for module in modules:
            ex.add_node(module)
        first = BridgeNode(scenario=scen, context=ctx)
        ex.add_node(first)
        second = None
        try:
            assert spin_until(ex, lambda: first.core.k > 1500, timeout=60.0)
            t_before = {m.module: m.core.last_time for m in modules}
            ex.remove_node(first)
            first.destroy_node()
            assert spin_until(ex, lambda: all(m.stale for m in modules), timeout=5.0)
            second = BridgeNode(scenario=scen, context=ctx)
            ex.add_node(second)
            assert spin_until(ex, lambda: all(c.accepted > 700
                                              for c in second.core.counters.values()),
                              timeout=60.0)
            for m in modules:
                assert not m.stale, m.module
                assert m.core.last_time < t_before[m.module]          # new time base
                assert m.rejected == 0
                assert not m.core.detector.fault
                assert abs(m._last.q_e) < 5e-3
        finally:
            if second is not None:
                second.destroy_node()
            for m in modules:
                m.destroy_node()


# The SIGKILL case was an xfail on the shared-memory transport (eProsima/Fast-DDS#5469: a
# killed peer left other readers deaf to new writers, 1 of 5 runs). On the project's UDP
# profile (config/fastdds_profile.xml) it is an ordinary test.


@pytest.mark.parametrize("stop", [
    signal.SIGINT,
    signal.SIGKILL,
], ids=["stopped", "crashed"])
def test_module_processes_go_safe_and_resume_under_a_restarted_bridge(
        tmp_path, monkeypatch, stop):
    """The same with every node its own process, as deployed: the bridge process stopped
    (SIGINT) or SIGKILLed mid-run, a new one started (2 s run, summary to a file). Each
    module reports STALE and sends a zero command while no bridge runs, answers every step
    of the new bridge, and is OK again on /diagnostics; no fault event is logged. Its
    commands of the old run reach the new bridge too (COMMAND_QOS keeps a history) and are
    ignored as late or wrong stamps."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(15 if stop == signal.SIGINT else 17)))
    scen_file = ROOT / "config/scenarios/paper_sec5.yaml"
    params = ROOT / "config/params/paper_sec5.yaml"
    state = tmp_path / "state"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log = (tmp_path / "processes.log").open("a")
    names = ("m1", "m2", "m3")

    def start(cmd):
        return subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)

    def bridge(*extra):
        return start([sys.executable, "-m", "mrr_sim_bridge.bridge_node", "--ros-args",
                      "-p", f"scenario:={scen_file}", *extra])

    procs = [start([*module_command(name, params, state), "-p", "input.timeout:=0.3"])
             for name in names]
    try:
        with ros_context() as (ctx, ex):
            probe = Node("probe", context=ctx)
            ex.add_node(probe)
            levels, commands = {}, {name: [] for name in names}
            ok_again: set[str] = set()      # OK reported while the second bridge runs

            def on_diagnostics(msg):
                levels.update({s.hardware_id: s.level for s in msg.status})
                if second_started:
                    ok_again.update(s.hardware_id for s in msg.status
                                    if s.level == DiagnosticStatus.OK)
            second_started = False
            probe.create_subscription(DiagnosticArray, protocol.DIAGNOSTICS, on_diagnostics,
                                      50)
            for name in names:
                probe.create_subscription(JointState, protocol.topic(name, protocol.COMMAND),
                                          commands[name].append, protocol.COMMAND_QOS)
            first = bridge()
            procs.append(first)
            assert spin_until(ex, lambda: all(len(c) > 500 for c in commands.values()),
                              timeout=60.0)
            first.send_signal(stop)
            first.wait(timeout=10)
            stale = DiagnosticStatus.STALE
            assert spin_until(ex, lambda: all(levels.get(n) == stale for n in names),
                              timeout=5.0), levels
            # the safe command (another topic: it may arrive after the diagnostics)
            assert spin_until(ex, lambda: all(commands[n][-1].effort[0] == 0.0
                                              for n in names), timeout=5.0)
            summary_file = tmp_path / "summary.json"
            second_started = True
            second = bridge("-p", "duration:=2.0", "-p", "exit_on_done:=true",
                            "-p", f"summary_file:={summary_file}")
            procs.append(second)
            assert spin_until(ex, lambda: second.poll() is not None, timeout=120.0), \
                "the new bridge did not finish its 2 s run"
            assert second.returncode == 0
            # OK while it ran (once it is done they go STALE again: no bridge)
            assert spin_until(ex, lambda: ok_again >= set(names), timeout=5.0), \
                (ok_again, levels)
            probe.destroy_node()
    finally:
        for proc in procs:
            _stop(proc)
    summary = json.loads(summary_file.read_text())
    assert summary["steps"] == summary["steps_planned"] == 2001
    for name in names:
        counters = summary["counters"][name]
        assert counters["accepted"] == summary["steps"] and counters["missed"] == 0, counters
    assert not (state / "fault_events.jsonl").exists() or \
        not (state / "fault_events.jsonl").read_text().strip()
