"""Modules on hosts of their own (network namespaces, ``mrr deploy``; root only): lockstep
steps/s across the hosts against all processes on one host, in the same run, and the time
from a module's link cut to the bridge braking its joint and from the heal to the bridge
seeing it live again.

    .venv/bin/python bench/bench_netns.py [--seconds S] [--modules 3 6] [--cuts K]

"one host": the bridge and every module in one namespace (their traffic is local, through
the kernel's loopback path, as in every other benchmark); "across": one namespace per module
and one for the bridge on a Linux bridge device, UDP between them. Both are run alternately
``--repeats`` times. The cuts: ``--cuts`` partitions of ``j1``, ``j2``, ``j3`` in turn (0.5 s
each, 1.5 s apart) in one lockstep run of Section V (fault-free, its calibrated thresholds)
with the brake policy; every fault flag raised in that run is printed (goal 0). The
discovery settings (static peers, subnet multicast): wall time from starting the processes
until the bridge steps. Prints
figures; asserts nothing. The machine is shared: figures vary between runs, compare the
ratio of the same run.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from bench_kill import _stats
from bench_lockstep import chain_raw, sec5_raw

from mrr_sim_bridge.tools import deployment, netns
from mrr_sim_bridge.tools.deploy import DeployRun, partition_report

SUBNET = "10.231.0.0/24"


def layout(n: int, across: bool, discovery: str = "static_peers") -> deployment.Deployment:
    """The bridge on host ``sim``; modules m1..mn on hosts j1..jn, or all on ``sim``."""
    hosts = {"sim": {"address": "10.231.0.10", "runs": ["sim_bridge"]}}
    for i in range(1, n + 1):
        if across:
            hosts[f"j{i}"] = {"address": f"10.231.0.{10 + i}", "runs": [f"m{i}"]}
        else:
            hosts["sim"]["runs"].append(f"m{i}")
    raw = {"subnet": SUBNET, "discovery": discovery, "hosts": hosts}
    return deployment.from_dict(raw, f"{'across' if across else 'one_host'}_{n}")


def steps_per_s(dep, raw, folder: Path, domain: int) -> tuple[float, float]:
    """Lockstep steps/s of the run, and the wall time from starting the processes until
    the bridge stepped (start-up and discovery of every module)."""
    t0 = time.time()
    with DeployRun(dep, raw, folder, domain_id=domain) as run:
        started = run.wait_started() - t0
        return run.wait_done(600.0)["steps_per_s"], started


def cuts(raw, folder: Path, k: int, domain: int) -> tuple[dict, dict]:
    """``k`` partitions of j1, j2, j3 in turn; the partition report and the fault events."""
    dep = layout(3, across=True)
    with DeployRun(dep, raw, folder, domain_id=domain) as run:
        t0 = run.wait_started()
        for i in range(k):
            if run.wait_bridge_until(t0 + 1.0 + 1.5 * i):
                break
            host = f"j{i % 3 + 1}"
            run.set_link(host, False)
            if run.wait_bridge_until(time.time() + 0.5):
                break
            run.set_link(host, True)
        summary = run.wait_done(600.0)
        events = run.fault_events()
    return partition_report(dep, summary, run.cuts), events


def spread(values) -> str:
    return _stats(values, 1e3) + " ms"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=4.0, help="simulated s per run")
    parser.add_argument("--modules", type=int, nargs="+", default=[3, 6])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--cuts", type=int, default=6)
    parser.add_argument("--out", default="results/bench_netns", help="logs of the last runs")
    args = parser.parse_args()
    reason = netns.can_create()
    if reason:
        print(f"bench_netns: skipped: {reason}")
        return 0
    domain = 1 + os.getpid() % 90
    print(f"load average at start: {os.getloadavg()[0]:.1f} (shared machine: figures are "
          "noisy, compare the ratio)")
    if True:
        folder = Path(args.out)
        for n in args.modules:
            raw = chain_raw(n, args.seconds, 1000.0)
            rates = {False: [], True: []}
            for _ in range(args.repeats):
                for across in (False, True):
                    rates[across].append(steps_per_s(layout(n, across), raw, folder,
                                                     domain)[0])
            one, many = statistics.median(rates[False]), statistics.median(rates[True])
            print(f"{n} modules, lockstep 1 kHz, {args.seconds:g} simulated s: one host "
                  f"{', '.join(f'{r:.0f}' for r in rates[False])} steps/s; across hosts "
                  f"{', '.join(f'{r:.0f}' for r in rates[True])} steps/s; ratio of the "
                  f"medians {many / one:.2f} (goal >= 0.70)")
        raw = chain_raw(3, 1.0, 1000.0)
        for discovery in deployment.DISCOVERY:
            starts = [steps_per_s(layout(3, True, discovery), raw, folder, domain)[1]
                      for _ in range(args.repeats)]
            print(f"discovery {discovery}: processes started -> bridge stepping with 3 "
                  f"modules on 3 hosts: {', '.join(f'{s:.2f}' for s in starts)} s")
        if args.cuts:
            report, events = cuts(sec5_raw(2.0 + 1.5 * args.cuts * 1.5), folder, args.cuts,
                                  domain)
            rows = report["cuts"]
            flags = {m: [round(e["t"], 3) for e in ev if e["event"] == "fault_raised"]
                     for m, ev in events.items()}
            print(f"{len(rows)} cuts of j1, j2, j3 in turn for 0.5 s, Section V fault-free, "
                  f"lockstep, brake: cut -> braked {spread(r['notice_s'] for r in rows)} "
                  f"(goal <= 250 ms); heal -> live again "
                  f"{spread(r['reattach_s'] for r in rows)} (goal <= 1 s); actions "
                  f"{sorted({r['action'] for r in rows if r['action']})}; healthy modules "
                  f"reported lost: {len(report['false_losses'])}; fault flags (any module, "
                  f"goal 0): {sum(map(len, flags.values()))} {flags}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
