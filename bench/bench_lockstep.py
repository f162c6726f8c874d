"""ROS figures: lockstep steps per second with N module processes, realtime late-command
rate, and the time from SIGKILL of a module process to the bridge noticing it.

Two references are measured in the same run, one right after the other: the stock-rclpy probe
(``stock_probe.py``: the same traffic with message objects and the executor) and the lean
probe (``lean_probe.py``: the same traffic on the project's own data path with no work on
it, the floor this machine's rclpy and Fast DDS allow). ``ours / floor`` is the share of the
transport's rate the project keeps with its controller, detector, physics and bookkeeping
on the path; ``ours / stock`` is what the data path gained over stock rclpy.

    make bench         (or: .venv/bin/python bench/bench_lockstep.py [--seconds S])

The bridge runs in this process (its summary is read directly); every module is its own
process (`python -m mrr_ftc_nodes.joint_module_node`), as in the demo. Chains of 6 and 12
modules copy the Section V module entries. Prints figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import copy
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
import yaml
from lean_probe import lean_steps_per_s
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from stock_probe import CpuMark, stock_steps_per_s, stop

from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.latency import LatencyConfig
from mrr_ftc_nodes.lean_loop import LeanLoop
from mrr_ftc_nodes.share import configure_dds
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.bridge_node import BridgeNode

ROOT = Path(__file__).resolve().parents[1]


def chain_raw(n: int, duration: float, rate: float) -> dict:
    raw = scenario_mod.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    base = raw["modules"]
    raw["modules"] = []
    for i in range(n):
        m = copy.deepcopy(base[min(i, len(base) - 1)])
        m["name"] = f"m{i + 1}"
        raw["modules"].append(m)
    raw.pop("thresholds_file", None)
    raw.update(duration=duration, control_rate=rate, events=[])
    raw["physics_rate"] = max(rate, 2000.0)
    return raw


def sec5_raw(duration: float) -> dict:
    """Section V, fault-free, with its calibrated thresholds (armed from the start)."""
    raw = scenario_mod.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw["thresholds_file"] = str(ROOT / "config/scenarios" / raw["thresholds_file"])
    raw.update(duration=duration, events=[])
    return raw


def start_modules(raw: dict, folder: Path,
                  extra_args=lambda name: []) -> list[subprocess.Popen]:
    """One joint_module process per module of ``raw``; ``extra_args(name)`` adds ROS
    arguments (after ``--ros-args``)."""
    scen_file = folder / "scenario.yaml"
    scen_file.write_text(yaml.safe_dump(raw))
    scen = scenario_mod.load(scen_file)
    params = folder / "params.yaml"
    params.write_text(scenario_mod.params_file_text(scen, str(scen_file)))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return [subprocess.Popen([sys.executable, "-m", "mrr_ftc_nodes.joint_module_node",
                              "--ros-args", "-p", f"module:={name}", "--params-file",
                              str(params), "-p", "use_sim_time:=true", "--log-level", "error",
                              *extra_args(name)],
                             env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for name in scen.names]


def run_bridge(raw: dict, *, mode: str = "lockstep", kill_at: float | None = None,
               wall_limit: float = 600.0, folder: Path | None = None,
               extra_args=lambda name: [], cpu: dict | None = None,
               lockstep_fifo: bool = False) -> tuple[dict, float | None]:
    """Run one bridge with module processes; return its summary and the SIGKILL time.
    The modules' files go to ``folder`` (default: a temporary one); ``cpu`` gets the CPU per
    step of the bridge and of a module from the first step on (stock_probe.CpuMark)."""
    with tempfile.TemporaryDirectory() as tmp:
        procs = start_modules(raw, folder or Path(tmp), extra_args)
        scen = scenario_mod.from_dict(raw)
        rclpy.init()
        bridge = BridgeNode(scenario=scen, parameter_overrides=[
            Parameter("mode", value=mode), Parameter("start_timeout", value=60.0),
            Parameter("lockstep_fifo", value=lockstep_fifo)])
        latency.apply(bridge.latency, main_thread=bridge.latency_main_thread)  # as main()
        ex = SingleThreadedExecutor()
        ex.add_node(bridge)
        killed = None
        deadline = time.monotonic() + wall_limit
        mark = None

        def finished() -> bool:
            nonlocal killed, mark
            if mark is None and bridge.core.k >= 1:
                mark = CpuMark(procs, bridge.core.k)
            if kill_at is not None and killed is None and bridge.core.k * \
                    scen.control_period >= kill_at:
                os.kill(procs[-1].pid, signal.SIGKILL)
                killed = time.monotonic()
            return bridge.done or time.monotonic() >= deadline

        try:
            LeanLoop(bridge, bridge.lean_group, ex).run(stop=finished)   # as the node's main()
            if cpu is not None and mark is not None:
                cpu.update(mark.per_step(bridge.core.k))
            return bridge.core.summary(), killed
        finally:
            ex.shutdown()
            bridge.destroy_node()
            rclpy.try_shutdown()
            stop(procs)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated s per run")
    parser.add_argument("--sizes", type=int, nargs="*", default=[3, 6, 12])
    parser.add_argument("--lockstep-fifo", action="store_true",
                        help="the bridge's lockstep_fifo (stepping loop at FIFO, paced), the "
                        "probes' bridges scheduled alike")
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 90))
    configure_dds()
    print(f"latency settings of every process: {LatencyConfig()}")
    print(f"lockstep, 1 kHz control, {args.seconds:g} s simulated, one process per module; "
          "references with the same traffic: the lean probe (bench/lean_probe.py, no work: "
          "the floor) and the stock-rclpy probe (bench/stock_probe.py):")
    print(f"  {'modules':>7} {'steps/s':>8} {'missed':>7} {'floor':>6} {'ours/floor':>10} "
          f"{'stock':>6} {'ours/stock':>10}")
    cpu_lines = []
    for n in args.sizes:
        ours_cpu, floor_cpu = {}, {}
        summary, _ = run_bridge(chain_raw(n, args.seconds, 1000.0), cpu=ours_cpu,
                                lockstep_fifo=args.lockstep_fifo)
        missed = sum(c["missed"] for c in summary["counters"].values())
        floor = lean_steps_per_s(n, seconds=5.0, cpu=floor_cpu, fifo=args.lockstep_fifo)
        stock = stock_steps_per_s(n, seconds=5.0, fifo=args.lockstep_fifo)
        ours = summary["steps_per_s"]
        print(f"  {n:7d} {ours:8.0f} {missed:7d} {floor:6.0f} {ours / floor:10.2f} "
              f"{stock:6.0f} {ours / stock:10.2f}", flush=True)
        cpu_lines.append(f"  {n:7d} {ours_cpu.get('bridge_us', 0):11.0f} "
                         f"{ours_cpu.get('module_us', 0):11.0f} "
                         f"{floor_cpu.get('bridge_us', 0):13.0f} "
                         f"{floor_cpu.get('module_us', 0):13.0f}")
    print("CPU per step [us] (user + system, every thread, from the first step on):")
    print(f"  {'modules':>7} {'bridge':>11} {'a module':>11} {'floor bridge':>13} "
          f"{'floor module':>13}")
    print("\n".join(cpu_lines), flush=True)
    print("realtime mode, 3 module processes, late or missing commands:")
    for rate in (1000.0, 500.0):
        summary, _ = run_bridge(chain_raw(3, args.seconds, rate), mode="realtime")
        counters = summary["counters"].values()
        late = sum(c["late"] + c["missed"] for c in counters)
        total = sum(c["accepted"] + c["late"] + c["missed"] for c in counters)
        print(f"  {rate:6.0f} Hz: {late} of {total} commands late or missing "
              f"({100.0 * late / max(1, total):.2f} %), {summary['steps_per_s']:.0f} steps/s",
              flush=True)
    summary, killed = run_bridge(chain_raw(3, args.seconds, 1000.0), kill_at=args.seconds / 2)
    lost = [r for r in summary["reconfigurations"] if r["kind"] == "lost"]
    if killed is not None and lost:
        print(f"SIGKILL -> bridge notice: {1e3 * (lost[0]['wall'] - killed):.0f} ms "
              f"(liveliness lease 200 ms)")
    else:
        print("SIGKILL -> bridge notice: not observed")


if __name__ == "__main__":
    main()
