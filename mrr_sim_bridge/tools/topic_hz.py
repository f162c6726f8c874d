"""``mrr topic hz TOPIC``: the rate a topic's messages arrive at, as ``ros2 topic hz``
prints it (average rate, min/max/std of the intervals over a window of recent messages).

:class:`RateWindow` is the arithmetic (plain Python, steady-clock arrival times);
:func:`measure` subscribes best effort (a reader that falls behind is not served again by
the publisher, so measuring a lockstep stream does not slow the run) and takes the messages
as raw bytes (nothing is deserialized) on a :class:`~mrr_ftc_nodes.lean_loop.LeanLoop`, the
nodes' own per-step wait set: served by the executor one callback per ``spin_once``, a
1 kHz stream read as 262 Hz on a loaded machine. It prints one report per ``period`` of
wall time.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from mrr_ftc_nodes.lean_loop import LeanGroup, LeanLoop
from mrr_sim_bridge.tools.ros_graph import message_class

WINDOW = 10000          # arrivals kept, as ros2 topic hz's default window


class RateWindow:
    """Arrival times [s] of the last ``window`` messages and the rate statistics over them."""

    def __init__(self, window: int = WINDOW):
        self.times: deque[float] = deque(maxlen=window + 1)
        self.count = 0

    def add(self, t: float) -> None:
        self.times.append(t)
        self.count += 1

    def stats(self) -> dict | None:
        """rate [Hz], min/max/std of the intervals [s], window (intervals); None with fewer
        than two arrivals."""
        if len(self.times) < 2:
            return None
        ts = list(self.times)
        gaps = [b - a for a, b in zip(ts, ts[1:], strict=False)]
        mean = (ts[-1] - ts[0]) / len(gaps)
        var = sum((g - mean) ** 2 for g in gaps) / len(gaps)
        return {"rate_hz": 1.0 / mean if mean > 0.0 else math.inf, "min_s": min(gaps),
                "max_s": max(gaps), "std_s": math.sqrt(var), "window": len(gaps)}


def format_stats(s: dict | None) -> str:
    if s is None:
        return "no new messages"
    return (f"average rate: {s['rate_hz']:.3f}\n"
            f"\tmin: {s['min_s']:.6f}s max: {s['max_s']:.6f}s std dev: {s['std_s']:.6f}s "
            f"window: {s['window']}")


def measure(node: Node, topic: str, *, duration: float = 0.0, wait: float = 10.0,
            window: int = WINDOW, period: float = 1.0, out=sys.stdout) -> dict | None:
    """Count ``topic``'s arrivals, print the statistics every ``period`` s, stop after
    ``duration`` s of measuring (0 = until interrupted); returns the last statistics.
    LookupError when no publisher appears within ``wait`` s."""
    deadline = time.monotonic() + wait
    types: list[str] = []
    while time.monotonic() < deadline and not types:
        if node.get_publishers_info_by_topic(topic):
            types = dict(node.get_topic_names_and_types()).get(topic, [])
        rclpy.spin_once(node, timeout_sec=0.05)
    if not types:
        raise LookupError(f"{topic}: no publisher found within {wait:g} s")
    rates = RateWindow(window)
    group = LeanGroup()
    node.create_subscription(message_class(types[0]), topic,
                             lambda _data: rates.add(time.monotonic()),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT),
                             callback_group=group, raw=True)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    start = time.monotonic()
    next_report = [start + period]

    def stop() -> bool:
        now = time.monotonic()
        if now >= next_report[0]:
            print(format_stats(rates.stats()), file=out, flush=True)
            next_report[0] += period
        return bool(duration) and now - start >= duration

    try:
        LeanLoop(node, group, executor).run(stop=stop)
    finally:
        executor.remove_node(node)
    last = rates.stats()
    if duration:
        print(f"over {time.monotonic() - start:.1f} s: {rates.count} messages", file=out)
        print(format_stats(last), file=out, flush=True)
    return last
