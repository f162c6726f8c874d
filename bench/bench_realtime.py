"""Realtime mode at the paper's rate: the share of commands on time per module, the
response-time tail, and the detection times against a lockstep run of the same scenario.

    .venv/bin/python bench/bench_realtime.py [--seconds 60] [--rates 1000 500]

Section V (three joint_module processes, its two actuator faults), the bridge in this
process on its lean loop as its ``main()`` runs it, every process with the latency settings
of ``mrr_ftc_nodes.core.latency`` (SCHED_FIFO where permitted, gc frozen). A command is on
time when it reaches the bridge before the next tick; a late one is applied as the latest
information (held command meanwhile), a missing one holds the last. The response time is
measured in the bridge from the step's samples going out to the module's command coming
in. Detection times come from each module's fault-event log (simulated time of the first
flag), for the realtime run and a lockstep run of the same scenario and rate. Prints
figures; asserts nothing. Goals (issue #10): >= 99.5 % on time at 1 kHz and >= 99.9 % at
500 Hz on every module, detection within 2 control periods of the lockstep run.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

from bench_lockstep import ROOT, run_bridge

from mrr_ftc_nodes.core.latency import LatencyConfig
from mrr_ftc_nodes.share import configure_dds
from mrr_sim_bridge import scenario as scenario_mod


def section_v(seconds: float, rate: float) -> dict:
    raw = scenario_mod.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw.update(duration=seconds, control_rate=rate)
    raw["events"] = [e for e in raw.get("events", []) if e["t"] < seconds]
    return raw


def detections(folder: Path, names) -> dict[str, float | None]:
    """First fault_raised time of each module's event log."""
    out = {}
    for name in names:
        log = folder / f"{name}.events.jsonl"
        first = None
        if log.exists():
            for line in log.read_text().splitlines():
                ev = json.loads(line)
                if ev.get("event") == "fault_raised":
                    first = ev["t"]
                    break
        out[name] = first
    return out


def run(raw: dict, mode: str) -> tuple[dict, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        summary, _ = run_bridge(raw, mode=mode, folder=folder, extra_args=lambda name: [
            "-p", f"event_log:={folder / f'{name}.events.jsonl'}"])
        names = [m["name"] for m in raw["modules"]]
        return summary, detections(folder, names)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated s per run")
    parser.add_argument("--rates", type=float, nargs="*", default=[1000.0, 500.0])
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 90))
    configure_dds()
    print(f"latency settings of every process: {LatencyConfig()}")
    for rate in args.rates:
        raw = section_v(args.seconds, rate)
        rt, rt_det = run(raw, "realtime")
        ls, ls_det = run(raw, "lockstep")
        period_ms = 1e3 / rate
        print(f"Section V, {rate:g} Hz, {args.seconds:g} s, realtime "
              f"({rt['steps_per_s']:.0f} steps/s) against lockstep "
              f"({ls['steps_per_s']:.0f} steps/s):")
        print(f"  {'module':>6} {'on time':>9} {'late':>6} {'missed':>6} "
              f"{'resp p50':>9} {'p99':>7} {'p99.9':>7} {'max':>7}  detection rt / lockstep")
        for name, c in rt["counters"].items():
            total = c["accepted"] + c["late"] + c["missed"]
            r = rt["response"][name]
            det_rt, det_ls = rt_det[name], ls_det[name]
            if det_rt is None and det_ls is None:
                det = "none / none"
            elif det_rt is None or det_ls is None:
                det = f"{det_rt} / {det_ls}  (differs)"
            else:
                det = (f"{det_rt:.3f} / {det_ls:.3f} s "
                       f"({(det_rt - det_ls) * 1e3 / period_ms:+.0f} periods)")
            fmt = (lambda v: "-" if v is None else f"{v:.2f}")
            print(f"  {name:>6} {100.0 * c['accepted'] / max(1, total):8.2f}% {c['late']:6d} "
                  f"{c['missed']:6d} {fmt(r['p50_ms']):>9} {fmt(r['p99_ms']):>7} "
                  f"{fmt(r['p99_9_ms']):>7} {fmt(r['max_ms']):>7}  {det}", flush=True)
        print(f"  (response times in ms; the period is {period_ms:g} ms)")


if __name__ == "__main__":
    main()
