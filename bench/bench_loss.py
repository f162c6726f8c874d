"""Loss tolerance: Section V (or any scenario) offline under injected message loss.

    .venv/bin/python bench/bench_loss.py [--levels 0 0.05 0.1 ...] [--seeds 3]
                                         [--kinds encoder torque command] [--scenario FILE]

Each loss level p drops every message of the given kinds with probability p
(:mod:`mrr_sim_bridge.loss`; the ROS bridge drops the same messages, see
test/integration/test_lockstep_determinism.py). Per level, over the seeds: faults detected,
detection latency (median / max), false alarms, the smallest residual margin of a healthy
stretch (threshold / largest residual before the module's first fault, below 1 means a false
alarm), and the tracking error. The last line names the first level at which detection
degrades: a missed fault, a false alarm, or a latency above twice the loss-free one.
Figures, not assertions (the 5 % case is asserted in test/scenario/test_message_loss.py).
"""
from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.loss import KINDS

ROOT = Path(__file__).resolve().parents[1]


def one_run(job):
    path, level, seed, kinds = job
    raw = scenario.load_raw(path)
    raw["message_loss"] = {**dict.fromkeys(kinds, level), "seed": seed}
    metrics = runner.run(scenario.from_dict(raw), plots=False).metrics
    names = [m["name"] for m in raw["modules"]]
    return level, seed, {n: metrics[n] for n in names}


def summarise(runs):
    onsets = sum(len(m["fault_onsets_s"]) for _, m in runs)
    latencies = [lat for _, m in runs for lat in m["detection_latency_s"] if lat is not None]
    margins = [m["residual_margin"] for _, m in runs if m["residual_margin"] is not None]
    return {
        "onsets": onsets,
        "detected": len(latencies),
        "latency_median_ms": 1e3 * statistics.median(latencies) if latencies else None,
        "latency_max_ms": 1e3 * max(latencies) if latencies else None,
        "false_alarms": sum(m["false_alarms"] for _, m in runs),
        "margin_min": min(margins) if margins else None,
        "max_error_before_fault_mrad": 1e3 * max(
            m["max_abs_tracking_error_before_first_fault_rad"] for _, m in runs),
        "rms_error_mrad": 1e3 * max(m["rms_tracking_error_rad"] for _, m in runs),
    }


def fmt(value, spec):
    return format("-", f">{spec.split('.')[0]}") if value is None else format(value, spec)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default=str(ROOT / "config/scenarios/paper_sec5.yaml"))
    parser.add_argument("--levels", type=float, nargs="+",
                        default=[0.0, 0.02, 0.05, 0.1, 0.2, 0.3, 0.5])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--kinds", nargs="+", choices=KINDS, default=list(KINDS))
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(args.scenario, level, seed, tuple(args.kinds))
            for level in args.levels for seed in range(1, args.seeds + 1)]
    by_level: dict[float, list] = {level: [] for level in args.levels}
    with ProcessPoolExecutor(args.workers) as pool:
        for level, _seed, per_module in pool.map(one_run, jobs):
            by_level[level] += list(per_module.items())
    print(f"{Path(args.scenario).stem}: loss of {', '.join(args.kinds)} messages, "
          f"{args.seeds} seeds per level")
    print(f"{'loss':>6} {'detected':>9} {'lat med':>8} {'lat max':>8} {'false':>6} "
          f"{'margin':>7} {'err<fault':>10} {'rms err':>8}")
    print(f"{'':>6} {'':>9} {'[ms]':>8} {'[ms]':>8} {'alarms':>6} {'min':>7} "
          f"{'[mrad]':>10} {'[mrad]':>8}")
    rows = {level: summarise(runs) for level, runs in by_level.items()}
    for level, s in rows.items():
        print(f"{100 * level:5.1f}% {s['detected']:>4}/{s['onsets']:<4} "
              f"{fmt(s['latency_median_ms'], '8.0f')} {fmt(s['latency_max_ms'], '8.0f')} "
              f"{s['false_alarms']:>6} {fmt(s['margin_min'], '7.2f')} "
              f"{s['max_error_before_fault_mrad']:10.2f} {s['rms_error_mrad']:8.2f}")
    base = rows.get(0.0)
    degraded = None
    for level, s in rows.items():
        slow = (base is not None and base["latency_max_ms"] is not None
                and s["latency_max_ms"] is not None
                and s["latency_max_ms"] > 2.0 * base["latency_max_ms"])
        if s["detected"] < s["onsets"] or s["false_alarms"] or slow:
            degraded = level
            break
    if degraded is None:
        print("detection did not degrade at any level tried")
    else:
        print(f"detection degrades from {100 * degraded:g}% loss on "
              "(missed fault, false alarm or latency above twice the loss-free one)")


if __name__ == "__main__":
    main()
