"""The ``mrr`` command: what ``ros2 run``/``ros2 topic``/``ros2 node`` would give on a full
install, plus the offline tools.

    mrr module NAME [--params-file F]    run one joint_module node (ros2 run mrr_ftc joint_module)
    mrr bridge [--scenario F]            run the sim_bridge node (ros2 run mrr_ftc sim_bridge)
    mrr up SCENARIO [--only m1,m2]       the bridge and the modules, one run folder
    mrr topic list | echo TOPIC | hz TOPIC | info TOPIC
    mrr node list | info NODE
    mrr param list | get | set NODE [NAME [VALUE]]
    mrr fault MODULE K                   set a module's actuator effectiveness in the bridge
    mrr payload KG                       set the tip payload in the bridge
    mrr reset MODULE                     acknowledge a module's latched fault
    mrr scenario FILE.yaml --out DIR     run a scenario offline (no ROS), write results
                         [--mcap]        and the run as ROS topics in DIR/run.mcap
    mrr calibrate FILE.yaml --out FILE   detector thresholds from fault-free variants
    mrr params FILE.yaml --out FILE      joint_module params file of a scenario
    mrr demo                             the main job (see README)
    mrr deploy DEPLOYMENT [--scenario S] one host per module in network namespaces (root)
    mrr campaign [--quick] [--out DIR]   baselines and fault-scenario campaign, report.md
    mrr record [--out F] [--duration S]  record /mrr/**, /diagnostics, /clock into MCAP
    mrr dataset --out DIR [--quick]      the campaign's runs: one MCAP each, index.csv

User errors (bad files, bad values) print one line naming the field and exit with status 2;
no traceback.
"""
from __future__ import annotations

import argparse
import os
import sys
import textwrap
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from mrr_ftc_nodes import joint_module_node, protocol
from mrr_ftc_nodes.core.names import MODES, MODULE_NAME, POLICIES
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.share import configure_dds
from mrr_sim_bridge import (
    baselines,
    bridge_node,
    bridge_params,
    calibration,
    campaign,
    runner,
    scenario,
)
from mrr_sim_bridge.campaign import dataset
from mrr_sim_bridge.run_recording import write_mcap
from mrr_sim_bridge.scenario_files import load_scenario_raw, resolve_config
from mrr_sim_bridge.tools import (
    demo,
    deploy,
    deployment,
    param_client,
    recorder_node,
    ros_graph,
    teardown,
    topic_hz,
    up,
)
from mrr_sim_bridge.tools.ros_graph import BRIDGE_NODE

HELP_WIDTH = 90
MODE_HELP = ("lockstep (default): every step waits for every live module's command, "
             "reproducible; realtime: the bridge steps on the wall clock and applies the "
             "latest commands (a live run)")


def print_summary(metrics: dict, names, out=sys.stdout) -> None:
    """One line per module: tracking, residual margin, detections, K_tau estimate."""
    print(f"{'module':8} {'max|e| mrad':>11} {'last10s':>8} {'margin':>7} "
          f"{'latency ms':>11} {'false':>5} {'K_hat':>6}", file=out)
    for name in names:
        m = metrics[name]
        lat = ",".join("miss" if v is None else f"{1e3 * v:.0f}"
                       for v in m["detection_latency_s"]) or "-"
        margin = m["residual_margin"]
        print(f"{name:8} {1e3 * m['max_abs_tracking_error_rad']:11.3f} "
              f"{1e3 * m['max_abs_tracking_error_last_10s_rad']:8.3f} "
              f"{margin if margin is not None else float('nan'):7.2f} {lat:>11} "
              f"{m['false_alarms']:5d} {m['actuator_effectiveness_estimate_final']:6.3f}",
              file=out)


def cmd_scenario(args) -> int:
    scen = scenario.from_dict(load_scenario_raw(args.file, args.set))
    ours = scen.evaluation is None
    run = runner.run if ours else baselines.run
    extra = {"keep_statuses": True} if ours and args.mcap else {}
    result = run(scen, Path(args.out), progress=not args.quiet, plots=not args.no_plots,
                 csv_rate=args.csv_rate, **extra)
    if args.mcap:          # a baseline run keeps no module statuses: no /diagnostics
        result.paths.append(write_mcap(Path(args.out) / "run.mcap", scen, result.recorder,
                                       result.statuses))
    print(f"{scen.name}: {scen.duration:g} s at {scen.control_rate:g} Hz simulated in "
          f"{result.metrics['wall_time_s']:.1f} s")
    print_summary(result.metrics, scen.names)
    for p in result.paths:
        print(f"wrote {p}")
    return 0


def _signed(x: float) -> str:
    """``x`` as the second term of a sum: ``+ 0.1`` or ``- 0.1``."""
    return f"{'-' if x < 0 else '+'} {abs(x):.6g}"


def cmd_calibrate(args) -> int:
    raw = load_scenario_raw(args.file, args.set)
    margin = calibration.DEFAULT_MARGIN if args.margin is None else args.margin
    record = calibration.calibrate(raw, margin=margin, seeds=args.seeds,
                                   payloads=tuple(args.payload), workers=args.workers)
    record = {"overrides": list(args.set), **record}     # what the thresholds hold for
    calibration.write(record, Path(args.out))
    for name, thr in record["thresholds"].items():
        worst = max(record["max_fault_free_residual_rad_s"][name].items(), key=lambda kv: kv[1])
        env = record["envelopes"][name]
        print(f"{name}: threshold {thr:.6g} rad/s (max fault-free |e| {worst[1]:.6g} in "
              f"variant {worst[0]}; method: threshold)\n"
              f"    envelope (method: envelope, the default): |e| > min({env['threshold']:.6g} "
              f"{_signed(env['stick_threshold'])} z, {env['threshold_ceiling']:.6g}) rad/s or "
              f"|q - q_d| > {env['tracking_threshold']:.6g} "
              f"{_signed(env['tracking_stick_threshold'])} z rad")
    print(f"wrote {args.out} (a module takes the envelope unless its detector.method is "
          "'threshold')")
    return 0


def cmd_params(args) -> int:
    scen = scenario.from_dict(load_scenario_raw(args.file, args.set))
    text = scenario.params_file_text(scen, f"config/scenarios/{Path(args.file).name}")
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")
    return 0


MODULE_STATE_DIR = "results/modules/{name}"     # mrr module's default per-module folder
STATE_FILE, EVENT_LOG = "state.json", "fault_events.jsonl"
STATE_HELP_DIR = MODULE_STATE_DIR.format(name="NAME")


def cmd_module(args, ros_args) -> int:
    argv = ["--ros-args", "-p", f"module:={args.name}"]
    if not args.no_state:        # a restarted module resumes: the state is on by default
        folder = Path(args.state_dir or MODULE_STATE_DIR.format(name=args.name)).resolve()
        argv += ["-p", f"state_file:={folder / STATE_FILE}",
                 "-p", f"event_log:={folder / EVENT_LOG}"]
    if args.params_file:
        argv += ["--params-file", str(resolve_config(args.params_file, "params"))]
    if args.sim_time:
        argv += ["-p", "use_sim_time:=true"]
    return joint_module_node.main(argv + ros_args)


def cmd_bridge(args, ros_args) -> int:
    argv = ["--ros-args", "-p", f"scenario:={resolve_config(args.scenario).resolve()}",
            "-p", f"exit_on_done:={str(not args.stay_up).lower()}"]
    if args.mode:
        argv += ["-p", f"mode:={args.mode}"]
    if args.policy:
        argv += ["-p", f"detach_policy:={args.policy}"]
    if args.duration is not None:
        argv += ["-p", f"duration:={float(args.duration)}"]
    return bridge_node.main(argv + ros_args)


def bridge_parameters_text() -> str:
    """The sim_bridge's parameters with their descriptions, from its schema (--help)."""
    lines = ["sim_bridge parameters (after --ros-args as -p NAME:=VALUE, e.g. -p "
             "summary_file:=summary.json):"]
    for spec in bridge_params.PARAMETERS:
        lines += textwrap.wrap(f"{spec.name} (default {spec.default!r}): {spec.description}",
                               HELP_WIDTH, initial_indent="  ", subsequent_indent="      ")
    lines.append("  fault.<module>, payload_mass: set while running (mrr fault, mrr payload)")
    return "\n".join(lines)


def _with_node(fn):
    rclpy.init()
    node = Node(f"mrr_cli_{os.getpid()}")
    code = 2         # an exception that escapes: main() reports a ConfigError with status 2
    try:
        code = fn(node)
    except (LookupError, TimeoutError) as exc:
        print(f"mrr: error: {exc}", file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    finally:
        teardown.bounded(code, node.destroy_node, rclpy.try_shutdown)   # it may hang
    return code


def cmd_topic(args, _ros_args) -> int:
    def run(node):
        if args.action == "list":
            lines = ros_graph.topic_list(node, args.wait, with_types=args.show_types)
        elif args.action == "info":
            lines = ros_graph.topic_info(node, args.topic, args.wait)
        elif args.action == "hz":
            topic_hz.measure(node, args.topic, duration=args.duration, wait=args.wait,
                             window=args.window)
            return 0
        else:
            bounded = args.wait is not None
            ros_graph.echo(node, args.topic, args.count, wait=args.wait if bounded else 10.0,
                           first_within=args.wait)
            return 0
        for line in lines:
            print(line)
        return 0

    return _with_node(run)


def cmd_node(args, _ros_args) -> int:
    def run(node):
        if args.action == "info":
            lines = ros_graph.node_info(node, ros_graph.resolve_node(args.node), args.wait)
        else:
            lines = ros_graph.node_list(node, args.wait)
        for line in lines:
            print(line)
        return 0

    return _with_node(run)


def cmd_param(args, _ros_args) -> int:
    target = ros_graph.resolve_node(args.node)

    def run(node):
        if args.action == "list":
            for name in param_client.list_parameters(node, target, args.timeout):
                print(name)
            return 0
        if not args.name:
            raise ConfigError(f"param {args.action}: give a parameter NAME "
                              f"(mrr param list {args.node} lists them)")
        if args.action == "get":
            value = param_client.get_parameters(node, target, [args.name], args.timeout)
            print(ros_graph.value_text(value[args.name]))
            return 0
        if args.value is None:
            raise ConfigError(f"param set: give a VALUE for {args.name}")
        ok, reason, value = param_client.set_from_text(node, target, args.name, args.value,
                                                       args.timeout)
        if not ok:
            print(f"mrr: error: {args.name} refused by {target}: {reason}", file=sys.stderr)
            return 2
        print(f"{args.name} = {ros_graph.value_text(value)} set on {target}")
        return 0

    return _with_node(run)


def _set_bridge(values: dict) -> int:
    def run(node):
        results = param_client.set_parameters(node, BRIDGE_NODE, values)
        failed = [(name, r.reason) for name, r in zip(values, results, strict=True)
                  if not r.successful]
        for name, reason in failed:
            if "undeclared" in reason:
                reason = "no such parameter (is the module in the running scenario?)"
            print(f"mrr: error: {name} refused by {BRIDGE_NODE}: {reason}", file=sys.stderr)
        if not failed:
            print(", ".join(f"{k} = {v:g}" for k, v in values.items()) + f" set on {BRIDGE_NODE}")
        return 2 if failed else 0

    return _with_node(run)


def cmd_fault(args, _ros_args) -> int:
    if not 0.0 <= args.effectiveness <= 1.0:
        raise ConfigError(f"effectiveness: must be in [0, 1], got {args.effectiveness:g}")
    return _set_bridge({f"fault.{args.module}": float(args.effectiveness)})


def cmd_payload(args, _ros_args) -> int:
    if not args.mass >= 0.0:
        raise ConfigError(f"mass: must be >= 0 kg, got {args.mass:g}")
    return _set_bridge({"payload_mass": float(args.mass)})


def cmd_reset(args, _ros_args) -> int:
    if not MODULE_NAME.match(args.module):
        raise ConfigError(f"module: must match {MODULE_NAME.pattern}, got {args.module!r}")
    service = f"{protocol.namespace(args.module)}/{protocol.MODULE_NODE}/reset_fault"

    def run(node):
        response = ros_graph.trigger(node, service, timeout=args.wait)
        print(f"{args.module}: {response.message}",
              file=sys.stdout if response.success else sys.stderr)
        return 0 if response.success else 2

    return _with_node(run)


def cmd_demo(args) -> int:
    if args.offline:
        ns = argparse.Namespace(file="paper_sec5", out=args.out, set=[], quiet=False,
                                no_plots=False, csv_rate=200.0, mcap=False)
        return cmd_scenario(ns)
    thresholds = {1000.0: "paper_sec5.thresholds.yaml", 500.0: "paper_sec5_500hz.thresholds.yaml"}
    plan = demo.DemoPlan(scenario=resolve_config("paper_sec5").resolve(),
                         thresholds_file=resolve_config(thresholds[args.rate]).resolve(),
                         control_rate=args.rate, kill_at=args.kill_at,
                         restart_at=args.restart_at, policy=args.policy, mode=args.mode,
                         mcap=not args.no_mcap)
    result = demo.run_demo(plan, Path(args.out))
    m = result.metrics
    print(f"\n{m['scenario']}: {m['duration_s']:g} s at {m['control_rate_hz']:g} Hz simulated in "
          f"{plan.mode} with one process per module in {m['wall_time_s']:.0f} s; "
          f"{plan.kill_module} killed at "
          f"{plan.kill_at:g} s, restarted at {plan.restart_at:g} s")
    print_summary(m, [n for n in m if isinstance(m[n], dict) and "false_alarms" in m[n]])
    for p in result.paths:
        print(f"wrote {p}")
    print(f"logs (one per process): {result.logs}\nfault-event log: {result.event_log}\n"
          f"state snapshots: {result.state_dir}")
    return 0


def cmd_deploy(args) -> int:
    dep = deployment.load(args.deployment)
    name = args.scenario or dep.scenario
    if not name:
        raise ConfigError(f"scenario: {args.deployment} names none; give --scenario")
    raw = load_scenario_raw(name, args.set)
    partitions = [deploy.parse_partition(p) for p in args.partition]
    try:
        return deploy.run_cli(dep, raw, Path(args.out), mode=args.mode, policy=args.policy,
                              partitions=partitions, timeout=args.timeout)
    except PermissionError as exc:
        print(f"mrr: error: {exc}", file=sys.stderr)
        return 2
    except deploy.Terminated:
        print("mrr deploy: terminated; everything it started is stopped and removed",
              file=sys.stderr)
        return 143


def cmd_campaign(args) -> int:
    result = campaign.run_campaign(args.quick, Path(args.out), workers=args.workers,
                                   mcap_dir=Path(args.out) / "runs" if args.mcap else None)
    print(campaign.main_summary(result))
    for p in result.paths:
        print(f"wrote {p}")
    return 0


def cmd_dataset(args) -> int:
    result, paths = dataset.write_dataset(Path(args.out), quick=args.quick,
                                          workers=args.workers)
    print(f"dataset: {len(result.runs)} runs in {result.wall_time_s:.0f} s wall")
    for p in paths[:3]:
        print(f"wrote {p}")
    return 0


def cmd_record(args, _ros_args) -> int:
    if args.duration is not None and not args.duration > 0:
        raise ConfigError(f"duration: must be > 0 s, got {args.duration:g}")
    out = Path(args.out or time.strftime("recording_%Y%m%d_%H%M%S.mcap"))
    recorder_node.record(out, args.duration)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mrr", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def scenario_args(p):
        p.add_argument("file", help="scenario YAML (path, or a name under config/scenarios)")
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a scenario field, e.g. control_rate=500 or "
                            "modules.*.detector.threshold=0.02 (repeatable)")

    p = sub.add_parser("scenario", help="run a scenario offline (no ROS)")
    scenario_args(p)
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--csv-rate", type=float, default=200.0,
                   help="sample rate of timeseries.csv in Hz (0 = every control step)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--mcap", action="store_true",
                   help="also write run.mcap: the run's ROS topics and the ground truth")
    p.set_defaults(func=cmd_scenario)

    p = sub.add_parser("calibrate", help="detector thresholds from fault-free variants")
    scenario_args(p)
    p.add_argument("--out", required=True, help="thresholds YAML to write")
    p.add_argument("--margin", type=float, default=None,
                   help="threshold = margin x max fault-free |e| (default 1.6: the 1.5 the "
                        "targets ask for, plus room for runs the variants did not cover)")
    p.add_argument("--seeds", type=int, default=2, help="noisy variants (default 2)")
    p.add_argument("--payload", type=float, action="append", default=None,
                   help="payload variant in kg (repeatable; default 1 and 2)")
    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser(
        "module", help="run one joint_module node",
        description="Run one joint_module node (ros2 run mrr_ftc joint_module). Its state "
        f"snapshot (estimates, latched flag) goes to {STATE_HELP_DIR}/{STATE_FILE} and "
        f"its fault-event log to {STATE_HELP_DIR}/{EVENT_LOG}; started again with the "
        "same folder, the module resumes from the snapshot. Any node parameter can follow "
        "--ros-args (-p name:=value); a name the node does not declare is refused.",
        epilog="example: mrr module m2 --params-file paper_sec5 --ros-args -p "
               "record_period:=0.01")
    p.add_argument("name", help="module name, e.g. m2 (node /mrr/m2/joint_module)")
    p.add_argument("--params-file", help="ROS params file: a path, or a name under "
                                         "config/params (e.g. paper_sec5)")
    p.add_argument("--sim-time", action="store_true", help="use_sim_time:=true")
    p.add_argument("--state-dir", metavar="DIR",
                   help=f"folder of the state file and the fault-event log (default "
                        f"{STATE_HELP_DIR}, relative to the working folder)")
    p.add_argument("--no-state", action="store_true",
                   help="no state file and no event log: a restart starts afresh")
    p.set_defaults(func=cmd_module, ros=True)

    p = sub.add_parser(
        "bridge", help="run the sim_bridge node",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "Run the sim_bridge node (ros2 run mrr_ftc sim_bridge): it waits for the "
            "scenario's modules (start_timeout), steps the simulation, logs a progress line "
            "every progress_period and, at the end of the run, its summary ('done: ...'). "
            "Then it exits (status 0) unless --stay-up.", HELP_WIDTH),
        epilog=bridge_parameters_text())
    p.add_argument("--scenario", default="paper_sec5",
                   help="scenario: a path, or a name under config/scenarios (default "
                        "paper_sec5)")
    p.add_argument("--mode", choices=MODES, help=MODE_HELP)
    p.add_argument("--policy", choices=POLICIES,
                   help="what the joint of a module whose node dies becomes (default brake)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds to run (default: the scenario's duration)")
    p.add_argument("--stay-up", action="store_true",
                   help="stay up after the run's summary (exit_on_done:=false), e.g. for "
                        "mrr topic/node after the run")
    p.set_defaults(func=cmd_bridge, ros=True)

    settle_help = (f"longest wait for the ROS graph to settle (no node appearing for "
                   f"{ros_graph.SETTLE_S:g} s) in s (default {ros_graph.DISCOVERY_S:g})")
    p = sub.add_parser("topic", help="the topics of the ROS graph: list, echo, hz, info")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    a = actions.add_parser("list", help="every topic in the graph")
    a.add_argument("-t", "--show-types", action="store_true", help="with their types")
    a.add_argument("--wait", type=float, default=ros_graph.DISCOVERY_S, help=settle_help)
    a = actions.add_parser("echo", help="print a topic's messages as YAML as ros2 topic echo "
                                        "does, each preceded by a '# received' comment with "
                                        "the wall-clock time (a latched topic such as "
                                        "/mrr/m1/fault shows its current value)")
    a.add_argument("topic", help="topic name, e.g. /mrr/m1/fault")
    a.add_argument("--count", type=int, default=0,
                   help="stop after N messages (default 0: until Ctrl-C)")
    a.add_argument("--wait", type=float, default=None,
                   help="give up (exit status 1) when no message arrived within this many "
                        "s (default: wait up to 10 s for a publisher, then for messages "
                        "without limit)")
    a = actions.add_parser("hz", help="the rate a topic's messages arrive at (wall clock)")
    a.add_argument("topic", help="topic name, e.g. /mrr/m1/encoder")
    a.add_argument("--duration", type=float, default=0.0,
                   help="stop after this many s of measuring (default 0: until Ctrl-C)")
    a.add_argument("--window", type=int, default=topic_hz.WINDOW,
                   help=f"statistics over the last N messages (default {topic_hz.WINDOW})")
    a.add_argument("--wait", type=float, default=10.0,
                   help="longest wait for a publisher in s (default 10)")
    a = actions.add_parser("info", help="a topic's type, publishers and subscriptions with "
                                        "their nodes and QoS")
    a.add_argument("topic", help="topic name, e.g. /mrr/m1/command")
    a.add_argument("--wait", type=float, default=ros_graph.DISCOVERY_S,
                   help="longest wait for the topic to appear in s (default "
                        f"{ros_graph.DISCOVERY_S:g})")
    p.set_defaults(func=cmd_topic, ros=True)

    node_help = ("node name: /mrr/m1/joint_module, or m1 for a module and sim_bridge for "
                 "the bridge")
    p = sub.add_parser("node", help="the nodes of the ROS graph: list, info")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    a = actions.add_parser("list", help="every node in the graph")
    a.add_argument("--wait", type=float, default=ros_graph.DISCOVERY_S, help=settle_help)
    a = actions.add_parser("info", help="a node's subscriptions, publishers, services and "
                                        "clients")
    a.add_argument("node", help=node_help)
    a.add_argument("--wait", type=float, default=ros_graph.DISCOVERY_S,
                   help="longest wait for the node to appear in s (default "
                        f"{ros_graph.DISCOVERY_S:g})")
    p.set_defaults(func=cmd_node, ros=True)

    p = sub.add_parser("param", help="a running node's parameters: list, get, set")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    for action, text in (("list", "every parameter name of a node"),
                         ("get", "one parameter's value"),
                         ("set", "set one parameter (refused with the node's reason)")):
        a = actions.add_parser(action, help=text)
        a.add_argument("node", help=node_help)
        if action != "list":
            a.add_argument("name", help="parameter name, e.g. detector.threshold")
        if action == "set":
            a.add_argument("value", help="the value as YAML: 0.02, true, [1, 2], brake")
        a.add_argument("--timeout", type=float, default=param_client.SERVICE_TIMEOUT_S,
                       help="longest wait for the node's parameter service in s (default "
                            f"{param_client.SERVICE_TIMEOUT_S:g})")
        a.set_defaults(name=None, value=None)
    p.set_defaults(func=cmd_param, ros=True)

    p = sub.add_parser("up", help="what a launch file does: the sim_bridge and the modules of "
                                  "a scenario, their state, fault-event logs and logs in one "
                                  "run folder, a status line every second; Ctrl-C stops all")
    up.add_arguments(p)
    p.set_defaults(func=up.cmd_up)

    p = sub.add_parser("fault", help="set a module's actuator effectiveness in the bridge",
                       description="Inject an actuator fault into the running simulation: "
                       "the bridge parameter fault.MODULE (K_tau) is set, applied at the next "
                       "step. 1 = healthy, 0.5 = half the torque, 0 = failed.")
    p.add_argument("module", help="module name, e.g. m1")
    p.add_argument("effectiveness", type=float, help="K_tau in [0, 1]")
    p.set_defaults(func=cmd_fault, ros=True)

    p = sub.add_parser("payload", help="set the tip payload in the bridge")
    p.add_argument("mass", type=float, help="kg")
    p.set_defaults(func=cmd_payload, ros=True)

    p = sub.add_parser("reset", help="acknowledge a module's latched fault (its ~/reset_fault "
                                     "service)",
                       description="Clear the latched fault flag of a running module: logged "
                       "in its fault-event log and state file. Refused (exit status 2, with "
                       "the reason) while its residual is above the threshold.")
    p.add_argument("module", help="module name, e.g. m1")
    p.add_argument("--wait", type=float, default=10.0,
                   help="how long to wait for the service in s (default 10)")
    p.set_defaults(func=cmd_reset, ros=True)

    p = sub.add_parser("params", help="write the joint_module params file of a scenario")
    scenario_args(p)
    p.add_argument("--out", required=True, help="params YAML to write")
    p.set_defaults(func=cmd_params)

    p = sub.add_parser("demo", help="the main job: Section V with one ROS process per module,"
                                    " m3 killed and restarted; results in results/demo")
    p.add_argument("--out", default="results/demo", help="output folder")
    p.add_argument("--kill-at", type=float, default=25.0, help="SIGKILL m3 at (sim s)")
    p.add_argument("--restart-at", type=float, default=30.0, help="restart m3 at (sim s)")
    p.add_argument("--policy", choices=POLICIES, default="brake")
    p.add_argument("--rate", type=float, choices=(500.0, 1000.0), default=1000.0,
                   help="control rate in Hz (the paper's 1000, or 500)")
    p.add_argument("--mode", choices=MODES, default="lockstep", help=MODE_HELP)
    p.add_argument("--offline", action="store_true", help="the same scenario without ROS")
    p.add_argument("--no-mcap", action="store_true", help="do not record OUT/run.mcap")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("deploy", help="run a deployment: the bridge and each module on the "
                                      "host the file says, hosts as network namespaces (root)")
    p.add_argument("deployment", help="deployment YAML (path, or a name under "
                                      "config/deployments)")
    p.add_argument("--scenario", help="scenario (default: the deployment's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field, e.g. duration=5 (repeatable)")
    p.add_argument("--mode", choices=MODES, default="lockstep")
    p.add_argument("--policy", choices=POLICIES, default="brake")
    p.add_argument("--partition", action="append", default=[], metavar="HOST@AT+FOR",
                   help="set HOST's link down AT wall s after the start for FOR s "
                        "(repeatable), e.g. j3@2+0.5")
    p.add_argument("--out", default="results/deploy", help="output folder")
    p.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit in s")
    p.set_defaults(func=cmd_deploy)

    p = sub.add_parser("campaign", help="ours vs baseline controllers and detectors on a "
                                        "seeded fault-scenario matrix; results/campaign")
    p.add_argument("--quick", action="store_true",
                   help="small matrix (about 6 minutes on 2 cores)")
    p.add_argument("--out", default="results/campaign", help="output folder")
    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.add_argument("--mcap", action="store_true", help="every run as OUT/runs/<run>.mcap")
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser("dataset", help="the campaign's runs as a labelled dataset: one MCAP "
                                       "per run, index.csv, README.md")
    p.add_argument("--out", required=True, help="dataset folder")
    p.add_argument("--quick", action="store_true", help="the campaign's small matrix")
    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser("record", help="record /mrr/**, /diagnostics and /clock into MCAP")
    p.add_argument("--out", help="MCAP file (default recording_<date>_<time>.mcap)")
    p.add_argument("--duration", type=float, help="stop after S seconds (wall clock)")
    p.set_defaults(func=cmd_record, ros=True)
    return parser


def main(argv: list[str] | None = None) -> int:
    configure_dds()          # before any node of this process and the processes it starts
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:                      # passed through to the node untouched
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "payload", ()) is None:
        args.payload = [1.0, 2.0]
    try:
        if getattr(args, "ros", False):
            return args.func(args, ros_args)
        return args.func(args)
    except ConfigError as exc:
        print(f"mrr: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
