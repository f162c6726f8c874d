"""Long soak: the lockstep run of test/integration/test_soak.py, for longer and at any rate.

    .venv/bin/python bench/bench_soak.py [--minutes 60] [--rate 1000] [--out results/soak]

Prints steps, steps/s, missed steps, fault events, each process's resident memory after the
warm-up, at the end and its growth (see mrr_sim_bridge/tools/soak.py for the definitions),
and the tracking error over the run; writes soak.json and the processes' logs into --out.
At the paper's 1 kHz (the default) the run uses the paper's settings and the shipped
Section V thresholds; at 500 Hz and 100 Hz the thresholds calibrated for those rates, and at
100 Hz lambda = 50 (see the soak module). Another rate needs ``--thresholds`` (written by
``mrr calibrate paper_sec5 --set control_rate=R --out FILE``). Figures, not assertions.
"""
from __future__ import annotations

import argparse
import os
import signal
from pathlib import Path

from mrr_sim_bridge.scenario_files import resolve_config
from mrr_sim_bridge.tools.soak import (
    LOW_RATE_OVERRIDES,
    default_plan,
    format_figures,
    run_soak,
)

SHIPPED = {1000.0: ("paper_sec5.thresholds.yaml", ()),          # rate -> thresholds, --set
           500.0: ("paper_sec5_500hz.thresholds.yaml", ()),
           100.0: ("paper_sec5_100hz.thresholds.yaml", LOW_RATE_OVERRIDES)}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="simulated minutes")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    parser.add_argument("--thresholds", help="thresholds file calibrated for --rate "
                        "(default: the shipped one for 1000, 500 or 100 Hz)")
    parser.add_argument("--out", default="results/soak")
    args = parser.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 90))
    # SIGTERM ends the run like Ctrl-C, so the processes started are stopped by PID
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    shipped = SHIPPED.get(args.rate)
    if args.thresholds is None and shipped is None:
        parser.error(f"--rate {args.rate:g}: no shipped thresholds for it (shipped: "
                     f"{', '.join(f'{r:g}' for r in SHIPPED)} Hz); give --thresholds")
    thresholds, overrides = (args.thresholds, ()) if args.thresholds else shipped
    plan = default_plan(minutes=args.minutes, control_rate=args.rate,
                        thresholds_file=resolve_config(thresholds), overrides=overrides,
                        timeout_s=max(1800.0, 120.0 * args.minutes))
    print(format_figures(run_soak(plan, Path(args.out))))


if __name__ == "__main__":
    main()
