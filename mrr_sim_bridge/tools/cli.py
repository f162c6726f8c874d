"""The ``mrr`` command: what ``ros2 run``/``ros2 topic``/``ros2 node`` would give on a full
install, plus the offline tools.

    mrr module NAME [--params-file F]    run one joint_module node (ros2 run mrr_ftc joint_module)
    mrr bridge [--scenario F]            run the sim_bridge node (ros2 run mrr_ftc sim_bridge)
    mrr topic list | echo TOPIC [--count N]
    mrr node list
    mrr fault MODULE K                   set a module's actuator effectiveness in the bridge
    mrr payload KG                       set the tip payload in the bridge
    mrr scenario FILE.yaml --out DIR     run a scenario offline (no ROS), write results
                         [--mcap]        and the run as ROS topics in DIR/run.mcap
    mrr calibrate FILE.yaml --out FILE   detector thresholds from fault-free variants
    mrr params FILE.yaml --out FILE      joint_module params file of a scenario
    mrr demo                             the main job (see README)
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
import time
from pathlib import Path

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from mrr_ftc_nodes import joint_module_node
from mrr_ftc_nodes.core.names import MODES, POLICIES
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.share import configure_dds
from mrr_sim_bridge import baselines, bridge_node, calibration, campaign, runner, scenario
from mrr_sim_bridge.campaign import dataset
from mrr_sim_bridge.run_recording import write_mcap
from mrr_sim_bridge.scenario_files import load_scenario_raw, resolve_config
from mrr_sim_bridge.tools import demo, recorder_node, ros_graph

BRIDGE_NODE = "/mrr/sim_bridge"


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


def cmd_calibrate(args) -> int:
    raw = load_scenario_raw(args.file, args.set)
    margin = calibration.DEFAULT_MARGIN if args.margin is None else args.margin
    record = calibration.calibrate(raw, margin=margin, seeds=args.seeds,
                                   payloads=tuple(args.payload), workers=args.workers)
    record = {"overrides": list(args.set), **record}     # what the thresholds hold for
    calibration.write(record, Path(args.out))
    for name, thr in record["thresholds"].items():
        worst = max(record["max_fault_free_residual_rad_s"][name].items(), key=lambda kv: kv[1])
        print(f"{name}: threshold {thr:.6g} rad/s (max fault-free |e| {worst[1]:.6g} in "
              f"variant {worst[0]})")
    print(f"wrote {args.out}")
    return 0


def cmd_params(args) -> int:
    scen = scenario.from_dict(load_scenario_raw(args.file, args.set))
    text = scenario.params_file_text(scen, f"config/scenarios/{Path(args.file).name}")
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")
    return 0


def cmd_module(args, ros_args) -> int:
    argv = ["--ros-args", "-p", f"module:={args.name}"]
    if args.params_file:
        argv += ["--params-file", str(resolve_config(args.params_file))]
    if args.sim_time:
        argv += ["-p", "use_sim_time:=true"]
    return joint_module_node.main(argv + ros_args)


def cmd_bridge(args, ros_args) -> int:
    argv = ["--ros-args", "-p", f"scenario:={resolve_config(args.scenario).resolve()}"]
    if args.mode:
        argv += ["-p", f"mode:={args.mode}"]
    if args.policy:
        argv += ["-p", f"detach_policy:={args.policy}"]
    return bridge_node.main(argv + ros_args)


def _with_node(fn):
    rclpy.init()
    node = Node(f"mrr_cli_{os.getpid()}")
    try:
        return fn(node)
    except (LookupError, TimeoutError) as exc:
        print(f"mrr: error: {exc}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def cmd_topic(args, _ros_args) -> int:
    def run(node):
        if args.action == "list":
            for line in ros_graph.topic_list(node, args.wait, with_types=args.show_types):
                print(line)
            return 0
        if not args.topic:
            raise ConfigError("topic echo: give a TOPIC, e.g. /mrr/m1/fault")
        ros_graph.echo(node, args.topic, args.count, wait=max(args.wait, 10.0))
        return 0

    return _with_node(run)


def cmd_node(args, _ros_args) -> int:
    def run(node):
        for name in ros_graph.node_list(node, args.wait):
            print(name)
        return 0

    return _with_node(run)


def _set_bridge(values: dict) -> int:
    def run(node):
        results = ros_graph.set_parameters(node, BRIDGE_NODE, values)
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
    return 0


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

    p = sub.add_parser("module", help="run one joint_module node")
    p.add_argument("name", help="module name, e.g. m2 (node /mrr/m2/joint_module)")
    p.add_argument("--params-file", help="ROS params file (path or name under config/)")
    p.add_argument("--sim-time", action="store_true", help="use_sim_time:=true")
    p.set_defaults(func=cmd_module, ros=True)

    p = sub.add_parser("bridge", help="run the sim_bridge node")
    p.add_argument("--scenario", default="paper_sec5", help="scenario (default paper_sec5)")
    p.add_argument("--mode", choices=MODES)
    p.add_argument("--policy", choices=POLICIES,
                   help="what a module whose node dies becomes")
    p.set_defaults(func=cmd_bridge, ros=True)

    p = sub.add_parser("topic", help="list topics or echo one")
    p.add_argument("action", choices=("list", "echo"))
    p.add_argument("topic", nargs="?")
    p.add_argument("--count", type=int, default=0, help="stop after N messages (echo)")
    p.add_argument("--wait", type=float, default=1.5, help="discovery time in s")
    p.add_argument("-t", "--show-types", action="store_true", help="list: with types")
    p.set_defaults(func=cmd_topic, ros=True)

    p = sub.add_parser("node", help="list nodes")
    p.add_argument("action", choices=("list",))
    p.add_argument("--wait", type=float, default=1.5, help="discovery time in s")
    p.set_defaults(func=cmd_node, ros=True)

    p = sub.add_parser("fault", help="set a module's actuator effectiveness in the bridge")
    p.add_argument("module")
    p.add_argument("effectiveness", type=float, help="K_tau in [0, 1]")
    p.set_defaults(func=cmd_fault, ros=True)

    p = sub.add_parser("payload", help="set the tip payload in the bridge")
    p.add_argument("mass", type=float, help="kg")
    p.set_defaults(func=cmd_payload, ros=True)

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
    p.add_argument("--mode", choices=MODES, default="lockstep",
                   help="lockstep: every step waits for every live module; realtime: the "
                        "bridge steps on the wall clock (a live run)")
    p.add_argument("--offline", action="store_true", help="the same scenario without ROS")
    p.add_argument("--no-mcap", action="store_true", help="do not record OUT/run.mcap")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("campaign", help="ours vs baseline controllers and detectors on a "
                                        "seeded fault-scenario matrix; results/campaign")
    p.add_argument("--quick", action="store_true", help="small matrix, under 2 minutes")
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
