"""Soak run: a long lockstep run of separate ROS processes, watched for memory growth, missed
steps, false faults and unclean exits.

One sim_bridge process (lockstep, ``exit_on_done``, ``summary_file``) and one joint_module
process per module of the Section V chain, started the way the demo starts them (state file
and fault-event log on). The run is fault-free; the tip payload alternates between 0 and
``payload_mass`` every ``payload_period_s`` of simulated time, so the modules see load
changes all along. While the bridge runs, this harness samples each process's resident set
size (``VmRSS`` of ``/proc/<pid>/status``, Linux) every ``sample_period_s`` of wall time.

Memory growth of a process is its largest RSS over the last ``tail_fraction`` of the run
minus its RSS at the end of the warm-up (the first ``warmup_fraction``: imports, DDS
discovery and the first allocations of every pool are over by then). The control rate is
100 Hz by default so that 10 simulated minutes (60,000 lockstep steps) fit a CI budget of
about 3 min on 2 cores; ``bench/bench_soak.py`` runs longer. At 100 Hz the paper's sliding
slope lambda = 100 1/s gives lambda dt = 1: the loop then holds for minutes and breaks into a
saturated oscillation at a stick-slip reversal (measured: after 484 s, offline and in ROS
alike; at 1 kHz, 10 min stay within 0.2 mrad). The soak therefore runs with lambda = 50
(``LOW_RATE_OVERRIDES``), which the 100 Hz thresholds were calibrated for; its lambda dt
= 0.5 is above the schema's marginal limit (warned: a 6-module chain breaks there), and the
3-module chain of the soak holds at it.
"""
from __future__ import annotations

import json
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.state_store import read_events
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.scenario_files import apply_overrides, resolve_config
from mrr_sim_bridge.tools.demo import (
    _stop,
    fresh_run_folders,
    module_command,
    ros_env,
    write_inputs,
)

LOW_RATE_OVERRIDES = ("modules.*.controller.lam=50",)   # lambda dt = 0.5 at 100 Hz


@dataclass
class SoakPlan:
    scenario: Path
    thresholds_file: Path              # calibrated for control_rate
    control_rate: float = 100.0
    overrides: tuple[str, ...] = LOW_RATE_OVERRIDES   # `mrr --set` assignments
    minutes: float = 10.0              # simulated
    payload_mass: float = 1.0          # [kg], toggled every payload_period_s
    payload_period_s: float = 60.0
    sample_period_s: float = 1.0       # RSS sampling, wall clock
    clock_period_s: float = 0.1        # bridge's /clock period (simulated)
    warmup_fraction: float = 0.2
    tail_fraction: float = 0.2
    start_timeout_s: float = 60.0      # bridge waits this long for the modules
    timeout_s: float = 1800.0          # whole run, wall clock


@dataclass
class SoakResult:
    summary: dict                                  # the bridge's end-of-run summary
    rss: dict[str, list[tuple[float, int]]]        # process -> [(wall since start, bytes)]
    events: list[dict]                             # the modules' fault-event log
    exit_codes: dict[str, int | None]
    wall_s: float
    plan: SoakPlan
    memory: dict[str, dict] = field(default_factory=dict)

    def figures(self) -> dict:
        """Plain-data figures of the run (also written as soak.json)."""
        return {"steps": self.summary.get("steps"),
                "steps_planned": self.summary.get("steps_planned"),
                "sim_time_s": self.summary.get("sim_time_s"),
                "wall_s": self.wall_s, "steps_per_s": self.summary.get("steps_per_s"),
                "control_rate_hz": self.plan.control_rate,
                "counters": self.summary.get("counters"),
                "tracking": self.summary.get("tracking"),
                "fault_events": self.events, "exit_codes": self.exit_codes,
                "memory": self.memory}


def rss_bytes(pid: int) -> int | None:
    """Resident set size of process ``pid`` (None once it is gone)."""
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def memory_figures(samples: list[tuple[float, int]], warmup_fraction: float,
                   tail_fraction: float) -> dict:
    """RSS after the warm-up, peak, growth (largest of the tail minus after-warm-up) [bytes]."""
    if len(samples) < 3:
        return {"samples": len(samples)}
    end = samples[-1][0]
    after_warmup = next(rss for t, rss in samples if t >= warmup_fraction * end)
    tail = [rss for t, rss in samples if t >= (1.0 - tail_fraction) * end]
    return {"samples": len(samples), "first": samples[0][1], "after_warmup": after_warmup,
            "tail_max": max(tail), "peak": max(rss for _, rss in samples),
            "growth": max(tail) - after_warmup}


def prepare(plan: SoakPlan, folder: Path) -> tuple[Path, Path]:
    """The soak scenario (Section V at control_rate, payload toggling) and its params file."""
    raw = apply_overrides(scenario_mod.load_raw(plan.scenario), list(plan.overrides))
    duration = 60.0 * plan.minutes
    raw.update(name="soak", duration=duration, control_rate=plan.control_rate,
               thresholds_file=str(plan.thresholds_file))
    n_changes = int(duration // plan.payload_period_s)
    raw["events"] = [{"t": plan.payload_period_s * (i + 1),
                      "payload_mass": plan.payload_mass if i % 2 == 0 else 0.0}
                     for i in range(n_changes) if plan.payload_period_s * (i + 1) < duration]
    return write_inputs(raw, folder)


def run_soak(plan: SoakPlan, folder: Path) -> SoakResult:
    """Run the soak in ``folder`` (inputs, logs, state, summary, soak.json)."""
    scen_file, params_file = prepare(plan, folder)
    scen = scenario_mod.load(scen_file)
    env = ros_env()
    logs, state = fresh_run_folders(folder)
    summary_file = folder / "bridge_summary.json"
    summary_file.unlink(missing_ok=True)
    procs: dict[str, subprocess.Popen] = {}

    def start(name: str, cmd: list[str]) -> None:
        with (logs / f"{name}.log").open("w") as log:
            procs[name] = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
        latency.start_at_fifo(procs[name].pid)

    rss: dict[str, list[tuple[float, int]]] = {}
    exit_codes: dict[str, int | None] = {}
    wall0 = time.monotonic()
    try:
        for name in scen.names:
            start(name, module_command(name, params_file, state))
        start("sim_bridge", [
            sys.executable, "-m", "mrr_sim_bridge.bridge_node", "--ros-args",
            "-p", f"scenario:={scen_file}", "-p", "mode:=lockstep",
            "-p", "exit_on_done:=true", "-p", f"summary_file:={summary_file}",
            "-p", f"start_timeout:={plan.start_timeout_s}",
            "-p", f"clock_period:={plan.clock_period_s}"])
        rss = {name: [] for name in procs}
        bridge = procs["sim_bridge"]
        while True:
            for name, proc in procs.items():
                value = rss_bytes(proc.pid)
                if value is not None and proc.poll() is None:
                    rss[name].append((time.monotonic() - wall0, value))
            try:
                bridge.wait(timeout=plan.sample_period_s)
                break
            except subprocess.TimeoutExpired:
                pass
            crashed = [n for n, p in procs.items() if p.poll() is not None]
            if crashed:
                raise RuntimeError(f"{', '.join(crashed)} exited during the soak; see {logs}")
            if time.monotonic() - wall0 > plan.timeout_s:
                raise TimeoutError(f"soak did not finish within {plan.timeout_s:g} s wall")
        wall = time.monotonic() - wall0
        exit_codes["sim_bridge"] = bridge.returncode
        for name in scen.names:
            exit_codes[name] = procs[name].poll()     # None: still running, as it should
    finally:
        for name, proc in procs.items():
            running = proc.poll() is None
            _stop(proc)
            if running:
                exit_codes[name] = proc.returncode
    summary = json.loads(summary_file.read_text()) if summary_file.exists() else {}
    event_log = state / "fault_events.jsonl"
    events = read_events(event_log)
    result = SoakResult(summary, rss, events, exit_codes, wall, plan)
    result.memory = {name: memory_figures(s, plan.warmup_fraction, plan.tail_fraction)
                     for name, s in rss.items()}
    (folder / "soak.json").write_text(json.dumps(result.figures(), indent=1))
    return result


def format_figures(result: SoakResult) -> str:
    f = result.figures()
    mib = 1.0 / (1024 * 1024)
    lines = [f"soak: {f['steps']} of {f['steps_planned']} steps ({f['sim_time_s'] / 60:.1f} "
             f"simulated min at {f['control_rate_hz']:g} Hz) in {f['wall_s']:.0f} s wall "
             f"= {f['steps_per_s'] or 0:.0f} steps/s; fault events: {len(f['fault_events'])}",
             f"  {'process':12} {'RSS warm':>9} {'tail max':>9} {'peak':>7} {'growth':>7}"
             f" {'missed':>7} {'exit':>5}"]
    counters = f["counters"] or {}
    for name, m in f["memory"].items():
        if "growth" not in m:
            lines.append(f"  {name:12} (too few samples)")
            continue
        missed = counters.get(name, {}).get("missed", "-")
        lines.append(f"  {name:12} {m['after_warmup'] * mib:7.1f} M {m['tail_max'] * mib:7.1f}"
                     f" M {m['peak'] * mib:5.1f} M {m['growth'] * mib:5.2f} M {missed!s:>7}"
                     f" {f['exit_codes'].get(name)!s:>5}")
    for name, t in (f["tracking"] or {}).items():
        lines.append(f"  {name}: tracking max {1e3 * t['max_abs_rad']:.2f} mrad, rms "
                     f"{1e3 * t['rms_rad']:.2f} mrad over the run")
    return "\n".join(lines)


def default_plan(**changes) -> SoakPlan:
    """Section V with the thresholds calibrated for 100 Hz; ``changes`` override fields."""
    fields = {"scenario": resolve_config("paper_sec5"),
              "thresholds_file": resolve_config("paper_sec5_100hz.thresholds.yaml"),
              **changes}
    return SoakPlan(**fields)
