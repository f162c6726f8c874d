"""Ten `mrr` commands started and stopped while three joint_module processes run in lockstep:
no module is reported lost, none raises a fault flag, no step is missed.

The failure this guards against: starting any ROS process during a run (a user following
the Commands table) once stalled healthy modules past their 200 ms liveliness lease, so the
bridge braked their joints and they latched false faults when they answered again. The
bridge runs in this process on its lean loop, as its main() runs it; the commands are the
README's (`fault` and `payload` with values that change nothing, graph listings, an echo).
"""
import os
import subprocess
import sys
import time

from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.lean_loop import LeanLoop
from mrr_sim_bridge import scenario
from mrr_sim_bridge.bridge_node import BridgeNode
from mrr_sim_bridge.scenario_files import resolve_config
from mrr_sim_bridge.tools.demo import _stop, module_command
from test.rosutil import as_node_main, domain_for, ros_context, spin_until

COMMANDS = [
    ["fault", "m1", "1.0"], ["node", "list"], ["topic", "list"], ["payload", "0.0"],
    ["topic", "echo", "/mrr/m2/fault", "--count", "1"], ["fault", "m3", "1.0"],
    ["node", "list"], ["topic", "echo", "/mrr/m1/fault", "--count", "1"],
    ["payload", "0.0"], ["topic", "list"],
]


def test_ten_cli_commands_during_a_run_lose_no_module_and_raise_no_fault(monkeypatch,
                                                                          tmp_path):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(20)))
    raw = scenario.load_raw(resolve_config("paper_sec5"))
    raw.update(duration=3600.0, events=[])
    scen = scenario.from_dict(raw)
    params = tmp_path / "params.yaml"
    params.write_text(scenario.params_file_text(scen, "test"))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log = (tmp_path / "modules.log").open("a")
    procs = {m: subprocess.Popen(module_command(m, params, tmp_path / "state"), env=env,
                                 stdout=log, stderr=subprocess.STDOUT) for m in scen.names}
    flags: dict[str, list[bool]] = {m: [] for m in scen.names}
    with as_node_main(), ros_context() as (ctx, ex):
        bridge = BridgeNode(scenario=scen, context=ctx, parameter_overrides=[
            Parameter("start_timeout", value=60.0)])
        probe = Node("flags", context=ctx)
        for m in scen.names:
            probe.create_subscription(Bool, protocol.topic(m, protocol.FAULT),
                                      lambda msg, m=m: flags[m].append(msg.data),
                                      protocol.LATCHED_QOS)
        ex.add_node(bridge)
        ex.add_node(probe)
        core = bridge.core
        cli: list[tuple[list[str], subprocess.Popen]] = []
        try:
            assert spin_until(ex, lambda: core.k > 500, timeout=90.0), core.summary()
            k_start, deadline = core.k, time.monotonic() + 240.0
            pending = list(COMMANDS)

            def orchestrate() -> bool:
                """Start the next command once the previous one ended; done after all."""
                if cli and cli[-1][1].poll() is None:
                    return time.monotonic() > deadline
                if not pending:
                    return core.k > k_start + 500 or time.monotonic() > deadline
                args = pending.pop(0)
                cli.append((args, subprocess.Popen(
                    [sys.executable, "-m", "mrr_sim_bridge.tools.cli", *args], env=env,
                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)))
                return False

            LeanLoop(bridge, bridge.lean_group, ex).run(stop=orchestrate)
            assert not pending and all(p.poll() is not None for _, p in cli), "time out"
            failed = [(a, p.returncode, p.stderr.read()) for a, p in cli if p.returncode]
            assert failed == []
            lost = [r.as_dict() for r in core.reconfigurations if r.kind == "lost"]
            assert lost == []
            assert {m: c.missed for m, c in core.counters.items()} == dict.fromkeys(
                scen.names, 0)
            assert core.locked == dict.fromkeys(scen.names, False)
            spin_until(ex, lambda: all(flags.values()), timeout=5.0)
            assert {m: any(v) for m, v in flags.items()} == dict.fromkeys(scen.names, False)
        finally:
            for _, p in cli:
                _stop(p)
            for p in procs.values():
                _stop(p)
            probe.destroy_node()
            bridge.destroy_node()
