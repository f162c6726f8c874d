"""``mrr up SCENARIO``: what a launch file does, in the project venv (``launch`` is not
installable from the wheels; ``launch/mrr_up.launch.py`` is the same set for full installs).

It starts the sim_bridge and one joint_module process per module of the scenario (or only
those named by ``--only m1,m2``, so the others can be run by hand, e.g. under a debugger),
each with its own state file, fault-event log and log file under one run folder::

    RUNDIR/scenario.yaml, params.yaml       the inputs, as run (``--set`` applied)
    RUNDIR/logs/<process>.log               each process's output
    RUNDIR/state/<m>.state.json             each module's snapshot (resumed on restart)
    RUNDIR/state/<m>.fault_events.jsonl     each module's fault-event log
    RUNDIR/bridge_summary.json              the bridge's end-of-run summary

and prints one status line per second, read from the ROS graph as any other node would see
it: the simulated time from ``/clock``, steps/s and live modules from the bridge's
``/diagnostics`` status, the fault flags from ``/mrr/<m>/fault``, plus any process that
ended. The bridge runs with ``exit_on_done``: when it ends, so does the run.

Ctrl-C (SIGINT) or SIGTERM stops every child: SIGINT to each, then SIGKILL to those still
running after ``stop_timeout``. The children run in their own process group (a Ctrl-C in the
terminal reaches only this process, which forwards it once) and get SIGTERM should this
process die without stopping them (``PR_SET_PDEATHSIG``, Linux).

Exit status: 0 when the bridge finished the run and every process stopped cleanly; 1 when
a process failed (ended during the run, a non-zero status, or it had to be killed); 130 / 143
when interrupted by SIGINT / SIGTERM with every process stopped cleanly; 2 for bad input.
"""
from __future__ import annotations

import argparse
import contextlib
import ctypes
import datetime
import json
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.names import MODES, POLICIES
from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.bridge_node import NODE_NAME as BRIDGE_NODE_NAME
from mrr_sim_bridge.scenario_files import load_scenario_raw, resolve_config
from mrr_sim_bridge.tools.demo import (
    bridge_command,
    fresh_run_folders,
    module_command,
    ros_env,
    write_inputs,
)

STATUS_PERIOD_S = 1.0
STOP_TIMEOUT_S = 5.0
BRIDGE = "sim_bridge"          # process name in the logs and the status line
_PR_SET_PDEATHSIG = 1
INTERRUPTED = {signal.SIGINT: 130, signal.SIGTERM: 143}


@dataclass(frozen=True)
class UpPlan:
    """What ``mrr up`` starts; ``out`` None: ``results/up/<scenario>_<date>_<time>``."""

    scenario: Path
    out: Path | None = None
    only: tuple[str, ...] | None = None
    mode: str = "lockstep"
    policy: str = "brake"
    overrides: tuple[str, ...] = ()
    stop_timeout: float = STOP_TIMEOUT_S


def parse_only(text: str | None) -> tuple[str, ...] | None:
    """``--only m1,m2`` -> ('m1', 'm2'); None without the option."""
    if text is None:
        return None
    return tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))


def check_only(only: tuple[str, ...] | None, names: tuple[str, ...]) -> None:
    """The modules of ``--only`` must be modules of the scenario."""
    if only is not None and (not only or any(n not in names for n in only)):
        raise ConfigError(f"--only: must name modules of the scenario ({', '.join(names)}), "
                          f"got {','.join(only) or 'none'}")


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the parent dies (Linux; no-op elsewhere)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


class Children:
    """The processes of one run, by name; each writes ``logs/<name>.log``."""

    def __init__(self, logs: Path, env: dict):
        self.logs, self.env = logs, env
        self.procs: dict[str, subprocess.Popen] = {}
        self.ended: dict[str, int] = {}         # ended before stop_all, with this status

    def start(self, name: str, cmd: list[str]) -> subprocess.Popen:
        with (self.logs / f"{name}.log").open("w") as log:
            proc = subprocess.Popen(cmd, env=self.env, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, process_group=0,
                                    preexec_fn=_die_with_parent)
        latency.start_at_fifo(proc.pid)         # every child a node
        self.procs[name] = proc
        return proc

    def newly_ended(self) -> list[tuple[str, int]]:
        """Processes that ended since the last call, with their exit status."""
        out = []
        for name, proc in self.procs.items():
            code = proc.poll()
            if code is not None and name not in self.ended:
                self.ended[name] = code
                out.append((name, code))
        return out

    def stop_all(self, timeout: float) -> dict[str, int]:
        """:func:`stop_processes` on every child; each one's exit status (negative: the
        signal that ended it)."""
        stop_processes(list(self.procs.values()), timeout)
        return {name: proc.returncode for name, proc in self.procs.items()}


def stop_processes(procs: list[subprocess.Popen], timeout: float = STOP_TIMEOUT_S) -> None:
    """SIGINT to every one still running, SIGKILL to those still running ``timeout`` s
    later; all of them reaped."""
    running = [p for p in procs if p.poll() is None]
    for proc in running:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for proc in running:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class StatusMonitor(Node):
    """The run as the graph shows it: /clock, the bridge's diagnostics, the fault flags."""

    def __init__(self, modules: tuple[str, ...], **kwargs):
        super().__init__("mrr_up", **kwargs)
        self.sim_time: float | None = None
        self.bridge: dict[str, str] = {}
        self.phase = ""
        self.flags: dict[str, bool] = {}
        self.create_subscription(Clock, "/clock", self._on_clock, 10)
        self.create_subscription(DiagnosticArray, protocol.DIAGNOSTICS, self._on_diag, 10)
        for name in modules:
            self.create_subscription(Bool, protocol.topic(name, protocol.FAULT),
                                     lambda msg, n=name: self.flags.__setitem__(n, msg.data),
                                     protocol.LATCHED_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = protocol.from_stamp(msg.clock)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == BRIDGE_NODE_NAME:
                self.bridge = {kv.key: kv.value for kv in status.values}
                self.phase = status.message

    def line(self, wall: float, duration: float, ended: dict[str, int]) -> str:
        t = "-" if self.sim_time is None else f"{self.sim_time:.3f}"
        phase = self.phase.split(";")[0]
        phase = {"idle": "running", "awaiting": "running"}.get(phase, phase or "starting")
        rate = self.bridge.get("steps_per_s")
        live = self.bridge.get("live", "")
        faults = ",".join(n for n, f in sorted(self.flags.items()) if f) or "none"
        text = (f"[{wall:5.0f} s] t_sim {t}/{duration:g} s | "
                f"{float(rate):.0f} steps/s | " if rate else
                f"[{wall:5.0f} s] t_sim {t}/{duration:g} s | - steps/s | ")
        text += f"live {live or '-'} | faults {faults} | {phase}"
        if ended:
            text += " | ended: " + ", ".join(f"{n} ({c})" for n, c in ended.items())
        return text


def _report_ended(children: Children, logs: Path, out) -> list[str]:
    """The modules that ended since the last look (failures: a module ends only when
    stopped); the bridge's end is the end of the run, judged by its exit status."""
    failed = []
    for name, code in children.newly_ended():
        if name != BRIDGE:
            print(f"{name} ended with status {code} during the run; see "
                  f"{logs / f'{name}.log'}", file=out, flush=True)
            failed.append(name)
    return failed


def default_folder(scenario_name: str) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d_%H%M%S")
    return Path("results") / "up" / f"{scenario_name}_{stamp}"


def _hand_commands(names, params_file: Path, state: Path) -> list[str]:
    return [f"mrr module {m} --params-file {params_file} --sim-time --ros-args "
            f"-p state_file:={state / f'{m}.state.json'} "
            f"-p event_log:={state / f'{m}.fault_events.jsonl'}" for m in names]


def _summary_lines(summary: dict) -> list[str]:
    lines = [f"done: {summary['steps']} of {summary['steps_planned']} steps "
             f"({summary['sim_time_s']:.3f} s simulated) in {summary['wall_time_s']:.1f} s "
             f"wall = {summary['steps_per_s'] or 0.0:.0f} steps/s"]
    for m, c in summary["counters"].items():
        lines.append(f"  {m}: accepted {c['accepted']}, missed {c['missed']}")
    return lines


def run_up(plan: UpPlan, out=sys.stdout) -> int:
    """Run the scenario as separate processes until the bridge is done or a signal comes;
    the exit status of the module docstring."""
    raw = load_scenario_raw(str(plan.scenario), list(plan.overrides))
    scen = scenario_mod.from_dict(raw)
    only = plan.only
    check_only(only, scen.names)
    folder = Path(plan.out) if plan.out is not None else default_folder(scen.name)
    scen_file, params_file = write_inputs(raw, folder)
    logs, state = fresh_run_folders(folder)
    summary_file = folder / "bridge_summary.json"
    summary_file.unlink(missing_ok=True)
    started = scen.names if only is None else only
    by_hand = [m for m in scen.names if m not in started]

    signals: list[int] = []
    previous = {s: signal.signal(s, lambda num, _frame: signals.append(num))
                for s in INTERRUPTED}
    children = Children(logs, ros_env())
    print(f"mrr up: {scen.name}, {scen.duration:g} s at {scen.control_rate:g} Hz, "
          f"{plan.mode}; run folder {folder}", file=out, flush=True)
    context = executor = monitor = None
    failed: list[str] = []
    try:
        for m in started:
            children.start(m, module_command(m, params_file, state,
                                              state / f"{m}.fault_events.jsonl"))
        bridge_params = {"exit_on_done": True, "summary_file": summary_file}
        if by_hand:
            bridge_params["start_timeout"] = 0.0     # wait for the modules run by hand
        bridge = children.start(BRIDGE, bridge_command(scen_file, plan.policy, plan.mode,
                                                       **bridge_params))
        print(f"started {', '.join(f'{n} (pid {p.pid})' for n, p in children.procs.items())}"
              f"; logs in {logs}", file=out, flush=True)
        if by_hand:
            print("the bridge waits for the modules not started here; run them with:",
                  file=out)
            for line in _hand_commands(by_hand, params_file, state):
                print(f"  {line}", file=out)
            out.flush()
        context = Context()
        rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
        monitor = StatusMonitor(scen.names, context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(monitor)
        wall0 = time.monotonic()
        next_line = wall0 + STATUS_PERIOD_S
        while not signals and bridge.poll() is None:
            executor.spin_once(timeout_sec=0.1)
            failed += _report_ended(children, logs, out)
            now = time.monotonic()
            if now >= next_line:
                print(monitor.line(now - wall0, scen.duration, children.ended), file=out,
                      flush=True)
                while next_line <= now:
                    next_line += STATUS_PERIOD_S
    finally:
        failed += _report_ended(children, logs, out)
        if signals:
            print(f"mrr up: {signal.Signals(signals[0]).name}: stopping every process",
                  file=out, flush=True)
        codes = children.stop_all(plan.stop_timeout)
        for s, handler in previous.items():
            signal.signal(s, handler)
        if executor is not None:
            executor.shutdown()
        if monitor is not None:
            monitor.destroy_node()
        if context is not None:
            rclpy.try_shutdown(context=context)
    for name, code in codes.items():      # stopped by us: SIGINT handled, or died of it
        if name not in children.ended and code not in (0, -signal.SIGINT) \
                and name not in failed:
            failed.append(name)
    if BRIDGE in children.ended and children.ended[BRIDGE] != 0 and BRIDGE not in failed:
        failed.append(BRIDGE)
    if summary_file.exists():
        for line in _summary_lines(json.loads(summary_file.read_text())):
            print(line, file=out)
    for name in failed:
        print(f"{name}: exit status {codes[name]} (see {logs / f'{name}.log'})", file=out)
    print(f"run folder {folder}: logs/, state/ (state files, fault-event logs)"
          + (", bridge_summary.json" if summary_file.exists() else ""), file=out, flush=True)
    if failed:
        return 1
    return INTERRUPTED[signals[0]] if signals else 0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario YAML (path, or a name under config/scenarios, "
                                    "e.g. paper_sec5)")
    p.add_argument("--only", metavar="M1,M2",
                   help="start only these modules (comma separated); the bridge waits for "
                        "the others, to be started by hand (the commands are printed)")
    p.add_argument("--mode", choices=MODES, default="lockstep",
                   help="lockstep (default): every step waits for every live module; "
                        "realtime: the bridge steps on the wall clock")
    p.add_argument("--policy", choices=POLICIES, default="brake",
                   help="what the bridge does with a module whose node dies (default brake)")
    p.add_argument("--out", type=Path, metavar="RUNDIR",
                   help="run folder (default results/up/<scenario>_<date>_<time>); its "
                        "logs/ and state/ are emptied first")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario field, e.g. duration=5 (repeatable)")
    p.add_argument("--stop-timeout", type=float, default=STOP_TIMEOUT_S,
                   help="after Ctrl-C or the end, SIGKILL a process still running this "
                        f"many s after its SIGINT (default {STOP_TIMEOUT_S:g})")


def cmd_up(args) -> int:
    plan = UpPlan(scenario=resolve_config(args.scenario).resolve(), out=args.out,
                  only=parse_only(args.only), mode=args.mode, policy=args.policy,
                  overrides=tuple(args.set), stop_timeout=args.stop_timeout)
    return run_up(plan)
