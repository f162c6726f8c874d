"""The demo (``mrr demo``, ``make demo``): the Section V set-up as separate ROS processes.

It runs at the paper's 1 kHz control (``--rate 500`` for the 500 Hz thresholds), in lockstep
by default (every step waits for every live module) or live (``--mode realtime``: the bridge
steps on the wall clock and applies the latest commands).

One sim_bridge process (lockstep) and one joint_module process per module. Faults at 7 s and
15 s come from the scenario's events. At 25 s of simulated time the ``m3`` process is killed
with SIGKILL (the bridge notices through the liveliness lease and brakes the joint); at 30 s
it is started again, resumes its saved state (estimates, latched fault flag) and is
re-attached. Each module keeps its state snapshot and the shared fault-event log in
``<out>/state/``. Fault flags are printed live as they change, in the
form ``mrr topic echo`` prints them. At the end the modules' recorded view of the run is
written as ``metrics.json``, ``timeseries.csv`` and plots into the output folder, and
(unless ``mcap`` is off) every message of the run as ``run.mcap``, recorded by an ``mrr
record`` process (:mod:`mrr_sim_bridge.tools.recorder_node`) started before the modules.

With the recording, the modules' per-step records (their ``residual`` streams) are read back
from ``run.mcap`` after the run instead of being received a second time live: a second live
reader of every stream cost about as much CPU as a module, on a lockstep run that is
CPU-bound. The bridge then exits when the last step is answered (that exit ends the run), the
modules are stopped, then the recorder, which takes what its readers hold before it closes
the file; a raised flag is printed with the time from the fault-event log (the module appends
the event before it publishes the flag). Without the recording (``--no-mcap``) the monitor
subscribes to the streams itself.

Every process runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and the caller's
``ROS_DOMAIN_ID`` (a fresh one is chosen if none is set); the demo ends only the processes it
started, by PID.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.latency import LatencyConfig
from mrr_ftc_nodes.lean_loop import LeanGroup, LeanLoop
from mrr_ftc_nodes.state_store import read_events
from mrr_sim_bridge import report, runner
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.tools.ros_graph import message_to_yaml
from mrr_sim_bridge.tools.step_recorder import StepRecorder, from_mcap


@dataclass
class DemoPlan:
    """What the demo does and when (simulated seconds)."""

    scenario: Path                    # the Section V scenario file
    thresholds_file: Path             # calibrated for control_rate
    control_rate: float = 1000.0
    mode: str = "lockstep"
    kill_module: str = "m3"
    kill_at: float = 25.0
    restart_at: float = 30.0
    policy: str = "brake"
    timeout_s: float = 600.0          # wall clock, for the whole run
    mcap: bool = True                 # record every topic into <out>/run.mcap (mrr record)


@dataclass
class DemoResult:
    metrics: dict
    paths: list[Path]
    kill_wall: float | None = None
    restart_wall: float | None = None
    fault_lines: list[str] = field(default_factory=list)
    logs: Path | None = None            # one log file per process
    event_log: Path | None = None       # the modules' fault-event log (JSON lines)
    state_dir: Path | None = None       # their state snapshots


def ros_env() -> dict:
    """The environment of the processes a run starts: DDS on loopback, the caller's
    ``ROS_DOMAIN_ID`` or a fresh one. Both are also set in this process's own environment,
    before its own nodes exist (the demo's monitor, `mrr up`'s watcher): a monitor left on
    the default domain saw none of the processes it had started and gave up after 60 s."""
    for key, value in (("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
                       ("ROS_DOMAIN_ID", os.environ.get("ROS_DOMAIN_ID")
                        or str(1 + os.getpid() % 90))):
        os.environ[key] = value
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


EVENT_LOG = "fault_events.jsonl"      # in <out>/state/, shared by the modules


def module_command(name: str, params_file: Path, state_dir: Path,
                   event_log: Path | None = None) -> list[str]:
    """A joint_module process with its state file in ``state_dir`` and the fault-event log
    ``event_log`` (default: ``state_dir/fault_events.jsonl``, shared by the modules)."""
    event_log = state_dir / EVENT_LOG if event_log is None else event_log
    return [sys.executable, "-m", "mrr_ftc_nodes.joint_module_node", "--ros-args",
            "-p", f"module:={name}", "--params-file", str(params_file),
            "-p", "use_sim_time:=true",
            "-p", f"state_file:={state_dir / f'{name}.state.json'}",
            "-p", f"event_log:={event_log}"]


CLOCK_PERIOD_S = 0.01    # /clock only times the demo's kill and restart and the log stamps


def recorder_command(out: Path) -> list[str]:
    return [sys.executable, "-m", "mrr_sim_bridge.tools.cli", "record", "--out", str(out)]


def bridge_command(scenario: Path, policy: str, mode: str = "lockstep",
                   **params) -> list[str]:
    """A sim_bridge process; ``params``: more of its parameters (``exit_on_done=True``)."""
    extra = [a for k, v in params.items()
             for a in ("-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}")]
    return [sys.executable, "-m", "mrr_sim_bridge.bridge_node", "--ros-args",
            "-p", f"scenario:={scenario}", "-p", f"mode:={mode}",
            "-p", f"detach_policy:={policy}", "-p", f"clock_period:={CLOCK_PERIOD_S}", *extra]


class DemoMonitor(Node):
    """Watches /clock, prints fault flags as they change; records the residual streams
    unless ``live_steps`` is off (they are then read back from the MCAP recording, and the
    time of a raised flag from the modules' fault-event log ``event_log``)."""

    def __init__(self, modules, out=sys.stdout, *, live_steps: bool = True,
                 event_log: Path | None = None):
        super().__init__("mrr_demo")
        self.sim_time = 0.0
        self.out = out
        self.lines: list[str] = []
        self.event_log = event_log
        self.lean_group = LeanGroup()        # the residual streams, every step of every module
        self.recorder = StepRecorder(self, modules, self.lean_group) if live_steps else None
        self.create_subscription(Clock, "/clock", self._on_clock, 10)
        self._flags: dict[str, bool] = {}
        for name in modules:
            self.create_subscription(Bool, protocol.topic(name, protocol.FAULT),
                                     lambda msg, n=name: self._on_fault(n, msg),
                                     protocol.LATCHED_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self.sim_time = protocol.from_stamp(msg.clock)

    def _on_fault(self, module: str, msg: Bool) -> None:
        if self._flags.get(module) == msg.data:
            return                      # heartbeat of an unchanged flag
        self._flags[module] = msg.data
        # the step the module's record first showed the flag (/clock runs 10 ms apart)
        t = self._raised_at(module) if msg.data else self.sim_time
        line = (f"[sim t = {t:7.3f} s] {protocol.topic(module, protocol.FAULT)}\n"
                f"{message_to_yaml(msg)}---")
        self.lines.append(line)
        print(line, file=self.out, flush=True)

    def _raised_at(self, module: str) -> float:
        if self.recorder is not None:
            return self.recorder.fault_since.get(module, self.sim_time)
        # the module appends the event before it publishes the flag
        raised = [e["t"] for e in read_events(self.event_log)
                  if e.get("module") == module and e.get("event") == "fault_raised"]
        return raised[-1] if raised else self.sim_time

    def say(self, text: str) -> None:
        print(f"[sim t = {self.sim_time:7.3f} s] {text}", file=self.out, flush=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def prepare_inputs(plan: DemoPlan, out_dir: Path) -> tuple[Path, Path]:
    """The scenario at the demo's control rate and its params file, written next to the
    results so the run can be repeated from them."""
    raw = scenario_mod.load_raw(plan.scenario)
    raw["control_rate"] = plan.control_rate
    raw["thresholds_file"] = str(plan.thresholds_file)
    return write_inputs(raw, out_dir)


def write_inputs(raw: dict, folder: Path) -> tuple[Path, Path]:
    """``folder/scenario.yaml`` (validated) and the module nodes' ``folder/params.yaml``."""
    scen = scenario_mod.from_dict(raw)
    scen_file, params_file = folder / "scenario.yaml", folder / "params.yaml"
    folder.mkdir(parents=True, exist_ok=True)
    scen_file.write_text(yaml.safe_dump(raw, sort_keys=False))
    params_file.write_text(scenario_mod.params_file_text(scen, str(scen_file)))
    return scen_file, params_file


def fresh_run_folders(folder: Path) -> tuple[Path, Path]:
    """``folder/logs`` and ``folder/state``, created or emptied: a new run starts from
    nothing."""
    logs, state = folder / "logs", folder / "state"
    for sub in (logs, state):
        sub.mkdir(parents=True, exist_ok=True)
        for old in sub.iterdir():
            old.unlink()
    return logs, state


def run_demo(plan: DemoPlan, out_dir: Path) -> DemoResult:
    scen_file, params_file = prepare_inputs(plan, out_dir)
    scen = scenario_mod.load(scen_file)
    env = ros_env()
    logs, state_dir = fresh_run_folders(out_dir)
    procs: dict[str, subprocess.Popen] = {}

    def start(name: str, cmd: list[str]) -> subprocess.Popen:
        log = (logs / f"{name}.log").open("a")
        procs[name] = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
        if name != "recorder":            # a node; the recorder's loop stays at normal
            latency.start_at_fifo(procs[name].pid)
        return procs[name]

    rclpy.init()
    # With the MCAP recording the per-step records are read back from it after the run: a
    # second live reader of every residual stream costs as much CPU as a module
    monitor = DemoMonitor(scen.names, live_steps=not plan.mcap,
                          event_log=state_dir / EVENT_LOG)
    # its DDS threads scheduled like the nodes it records, once they exist (they do not
    # inherit); its loop, CPU-bound at 1 kHz, at the normal policy, in the share of the
    # machine the demo's lockstep bridge leaves (lockstep_fifo, lockstep_yield)
    for line in latency.apply(LatencyConfig(), main_thread=False):
        print(line)
    executor = SingleThreadedExecutor()
    executor.add_node(monitor)
    lean = LeanLoop(monitor, monitor.lean_group, executor)
    result = DemoResult(metrics={}, paths=[], logs=logs, state_dir=state_dir,
                        event_log=state_dir / EVENT_LOG)
    wall0 = time.monotonic()
    try:
        monitor.say(f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}: starting sim_bridge and modules "
                    f"{', '.join(scen.names)} (logs in {logs}, fault-event log "
                    f"{result.event_log})")
        if plan.mcap:
            start("recorder", recorder_command(out_dir / "run.mcap"))
        for name in scen.names:
            start(name, module_command(name, params_file, state_dir))
        while (monitor.recorder is not None and not monitor.recorder.matched()) or any(
                monitor.count_subscribers(protocol.topic(n, protocol.RESIDUAL)) < 1
                for n in scen.names):       # the monitor or the recorder: from the first step
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - wall0 > 60.0:
                raise TimeoutError("the module processes did not come up within 60 s; see "
                                   f"{logs}")
        # recorded: the bridge exits once the last step is answered, and the end of the run
        # is that exit (the modules' last records are out by then)
        # lockstep_fifo: the demo's kill is a restarted process, not a healed link (README)
        start("sim_bridge", bridge_command(scen_file, plan.policy, plan.mode, lockstep_fifo=True,
                                           **({"exit_on_done": True} if plan.mcap else {})))
        end = scen.duration - scen.control_period

        def finished() -> bool:
            """The kill, the restart and the checks, between the lean loop's waits."""
            t = monitor.sim_time
            if result.kill_wall is None and t >= plan.kill_at:
                os.kill(procs[plan.kill_module].pid, signal.SIGKILL)
                procs[plan.kill_module].wait()
                result.kill_wall = time.monotonic()
                monitor.say(f"SIGKILL sent to {plan.kill_module} (pid "
                            f"{procs[plan.kill_module].pid})")
            if result.restart_wall is None and result.kill_wall and t >= plan.restart_at:
                start(plan.kill_module,
                      module_command(plan.kill_module, params_file, state_dir))
                result.restart_wall = time.monotonic()
                monitor.say(f"{plan.kill_module} started again (pid "
                            f"{procs[plan.kill_module].pid})")
            if procs["sim_bridge"].poll() is not None:
                if plan.mcap and procs["sim_bridge"].returncode == 0:
                    return True
                raise RuntimeError(f"sim_bridge exited with {procs['sim_bridge'].returncode}; "
                                   f"see {logs / 'sim_bridge.log'}")
            if time.monotonic() - wall0 > plan.timeout_s:
                raise TimeoutError(f"demo did not finish within {plan.timeout_s:g} s wall")
            return monitor.recorder is not None and monitor.recorder.last_time() >= end - 1e-9

        lean.run(stop=finished)
        wall = time.monotonic() - wall0
        steps = monitor.recorder
        if plan.mcap:      # the modules first, then the recorder (it takes what it holds)
            for name in (*scen.names, "recorder"):
                _stop(procs[name])
            steps = from_mcap(out_dir / "run.mcap", scen.names)
        rec = steps.to_recorder(scen)
        thresholds, onsets = runner.thresholds_of(scen), runner.onsets_of(scen)
        result.metrics = report.compute_metrics(
            rec, onsets=onsets, thresholds=thresholds, duration=scen.duration,
            control_rate=scen.control_rate, wall_time=wall,
            armed_after=runner.armed_after_of(scen), threshold_series=steps.threshold_series(),
            extra={"scenario": scen.name, "mode": f"ros_{plan.mode}_processes",
                   "killed": {"module": plan.kill_module, "at_s": plan.kill_at,
                              "restarted_at_s": plan.restart_at, "policy": plan.policy},
                   "samples_per_module": steps.counts})
        result.paths = report.write_outputs(rec, result.metrics, out_dir, thresholds=thresholds,
                                            onsets=onsets, title=f"{scen.name} (ROS demo)",
                                            csv_every=5)
        result.fault_lines = monitor.lines
    finally:
        for proc in procs.values():
            _stop(proc)
        if plan.mcap and (out_dir / "run.mcap").is_file():
            result.paths.append(out_dir / "run.mcap")
        executor.shutdown()
        monitor.destroy_node()
        rclpy.try_shutdown()
    return result
