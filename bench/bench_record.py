"""Recording cost: offline run time with and without ``--mcap``, the MCAP writers' cost per
message, and lockstep steps/s with and without ``mrr record`` in the same run.

    .venv/bin/python bench/bench_record.py [--seconds 60] [--live-seconds 10] [--repeat 2]

Each pair is measured alternately in this one invocation and printed as a ratio (the
machine is shared and noisy: compare the ratios, not the absolute figures). Goals: offline
MCAP writing <= 20 % of the offline run, recording <= 10 % of the lockstep steps/s. The
live runs use ``bench_lockstep.run_bridge`` (the bridge in this process, one process per
module); the recorder is an ``mrr record`` process started before the modules. Prints
figures; asserts nothing.
"""
from __future__ import annotations

import argparse
import io
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_lockstep import chain_raw, run_bridge
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.latency import LatencyConfig
from mrr_ftc_nodes.share import configure_dds
from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.mcap_recording import McapWriter
from mrr_sim_bridge.run_recording import write_mcap
from mrr_sim_bridge.scenario_files import load_scenario_raw

ROOT = Path(__file__).resolve().parents[1]


def offline(seconds: float, repeat: int) -> None:
    scen = scenario.from_dict(load_scenario_raw("paper_sec5", [f"duration={seconds:g}"]))
    times: dict[bool, list[float]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            for mcap in (False, True):
                out = Path(tmp) / str(mcap)
                t0 = time.perf_counter()
                result = runner.run(scen, out, plots=False, keep_statuses=mcap)
                if mcap:                     # as mrr scenario --mcap does
                    write_mcap(out / "run.mcap", scen, result.recorder, result.statuses)
                times[mcap].append(time.perf_counter() - t0)
        size = (Path(tmp) / "True" / "run.mcap").stat().st_size
    base, rec = min(times[False]), min(times[True])
    print(f"offline Section V, {seconds:g} s at 1 kHz, metrics + timeseries.csv, no plots "
          f"(best of {repeat}): {base:.2f} s without, {rec:.2f} s with --mcap: "
          f"+{100 * (rec / base - 1):.1f} % (goal <= 20 %); run.mcap {size / 1e6:.1f} MB")


def per_message(n: int = 100_000) -> None:
    data = bytes(64)
    buf = io.BytesIO()
    w = Writer(buf, compression=CompressionType.ZSTD)
    w.start("ros2", "bench")
    ch = w.register_channel("/a", "cdr", w.register_schema("a", "ros2msg", b""))
    t0 = time.perf_counter()
    for k in range(n):
        w.add_message(ch, k, data, k)
    w.finish()
    stock = (time.perf_counter() - t0) / n
    with tempfile.TemporaryDirectory() as tmp:
        ours = McapWriter(Path(tmp) / "a.mcap")
        ch = ours.channel("/a", "std_msgs/msg/Float64")
        t0 = time.perf_counter()
        for k in range(n):
            ours.add(ch, k, data)
        ours.close()
        mine = (time.perf_counter() - t0) / n
    print(f"per 64-byte message, zstd chunks of 1 MiB: mcap.writer.Writer.add_message "
          f"{1e6 * stock:.2f} us, McapWriter.add {1e6 * mine:.2f} us ({stock / mine:.1f}x)")


def recorded_share(path: Path, steps: int) -> str:
    if not path.is_file():
        return "no file (the recorder had not started)"
    with path.open("rb") as fh:
        counts = make_reader(fh).get_summary().statistics.channel_message_counts
        channels = make_reader(fh).get_summary().channels
    enc = [counts.get(cid, 0) for cid, c in channels.items() if c.topic.endswith("/encoder")]
    return f"{min(enc) if enc else 0}-{max(enc) if enc else 0} of {steps} encoder messages"


def live(seconds: float, repeat: int) -> None:
    raw = chain_raw(3, seconds, 1000.0)
    steps = int(round(seconds * 1000.0)) + 1
    rates: dict[bool, list[float]] = {False: [], True: []}
    shares = []
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat):
            for record in (False, True):
                rec = None
                out = Path(tmp) / f"live{i}.mcap"
                if record:
                    rec = subprocess.Popen([sys.executable, "-m", "mrr_sim_bridge.tools.cli",
                                            "record", "--out", str(out)], env=env, cwd=ROOT,
                                           stdout=subprocess.DEVNULL)
                try:
                    summary, _ = run_bridge(raw)
                finally:
                    if rec is not None:
                        rec.send_signal(signal.SIGINT)
                        rec.wait(timeout=60)
                complete = all(c["accepted"] == steps for c in summary["counters"].values())
                rates[record].append(summary["steps_per_s"] if complete else None)
                if record:
                    shares.append(recorded_share(out, steps))
    print(f"lockstep, 3 module processes, 1 kHz, {seconds:g} s simulated, alternately:")
    valid = []
    for a, b in zip(rates[False], rates[True], strict=True):
        if a is None or b is None:
            print("  a run of this pair did not answer every step (a module lost or not "
                  "started: the machine's load): pair left out")
            continue
        valid.append((a, b))
        print(f"  without {a:6.0f} steps/s, with mrr record {b:6.0f} steps/s: "
              f"{100 * (1 - b / a):+.1f} % cost")
    if valid:
        a, b = (sum(x) / len(valid) for x in zip(*valid, strict=True))
        print(f"  mean cost {100 * (1 - b / a):+.1f} % over {len(valid)} pairs (goal <= 10 %)")
    print(f"  recorded: {'; '.join(shares)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="offline simulated s")
    parser.add_argument("--live-seconds", type=float, default=10.0, help="live simulated s")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--no-live", action="store_true")
    args = parser.parse_args()
    per_message()
    offline(args.seconds, args.repeat)
    if args.no_live:
        return
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 90))
    configure_dds()
    for line in latency.apply(LatencyConfig()):     # the bridge's main() does the same
        print(line)
    live(args.live_seconds, args.repeat)


if __name__ == "__main__":
    main()
