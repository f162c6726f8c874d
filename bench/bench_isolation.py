"""Fault isolation on the campaign's matrix: the confusion matrix true x reported class.

    .venv/bin/python bench/bench_isolation.py [--out DIR] [--repeats-sec5 N]
        [--repeats-sec6 N] [--sensor-repeats-sec5 N] [--sensor-repeats-sec6 N] [--workers 2]

The campaign (`mrr_sim_bridge/campaign/`) restricted to what issue 12's goals are about:
our controller and detector (calibrated threshold, and `threshold: auto` unless
--no-auto), 1 kHz, the Section V chain and the Section VI module, every
actuator severity (K_tau 0.8 / 0.6 / 0.4 / 0.2, random onsets, every module in turn) and
every sensor-fault kind (stuck, offset, gain, noise burst of the torque sensor; stuck and
offset of the encoder), the fault-free runs (payload, offset drift, noise). Prints, per
set-up, the report's isolation section (`report.md` of the campaign, "Sensor faults and
isolation"): runs per true kind, the class each faulted module named, latency, flags of the
other modules, K_hat, and the share of correct classes over the goal's kinds (actuator,
stuck, offset, encoder; gain and noise on their own rows). Figures, not assertions.
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
import time
from pathlib import Path

from mrr_sim_bridge.campaign import run_campaign
from mrr_sim_bridge.campaign.matrix import Matrix


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="campaign folder (default: temp)")
    ap.add_argument("--repeats-sec5", type=int, default=1)
    ap.add_argument("--repeats-sec6", type=int, default=2)
    ap.add_argument("--sensor-repeats-sec5", type=int, default=2)
    ap.add_argument("--sensor-repeats-sec6", type=int, default=4)
    ap.add_argument("--after-onset", type=float, default=3.0, help="s simulated after onset")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-auto", action="store_true",
                    help="calibrated threshold only (without the threshold: auto runs)")
    args = ap.parse_args()
    matrix = dataclasses.replace(
        Matrix(), setups=("sec5", "sec6"), rates=(1000.0,), controllers=("ours",),
        repeats={"sec5": args.repeats_sec5, "sec6": args.repeats_sec6},
        sensor_repeats={"sec5": args.sensor_repeats_sec5, "sec6": args.sensor_repeats_sec6},
        after_onset=args.after_onset, fault_free_repeats=1, fault_free_duration=20.0,
        calibration_duration=15.0, calibration_seeds=1, calibration_payloads=2,
        auto=not args.no_auto)
    out = args.out or Path(tempfile.mkdtemp(prefix="bench_isolation."))
    t0 = time.perf_counter()
    run_campaign(False, out, matrix=matrix, workers=args.workers, plots=False)
    wall = time.perf_counter() - t0
    text = (out / "report.md").read_text()
    section = text[text.index("## Sensor faults and isolation"):]
    end = section.find("\n## ", 5)
    print(section if end < 0 else section[:end])
    print(f"bench_isolation: wall {wall:.0f} s, report {out / 'report.md'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
