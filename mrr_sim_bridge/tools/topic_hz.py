"""``mrr topic hz TOPIC``: the rate a topic's messages arrive at, as ``ros2 topic hz``
prints it (average rate, min/max/std of the intervals over a window of recent messages).

:class:`RateWindow` is the arithmetic (plain Python, steady-clock arrival times);
:func:`measure` subscribes with QoS matched to the publishers, taking the messages as raw
bytes (nothing is deserialized) and best effort (a reader that falls behind is not served
again by the publisher, so measuring a lockstep stream does not slow the run), and prints
one report per ``period`` of wall time.
"""
from __future__ import annotations

import math
import sys
import time
from collections import deque

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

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
    node.create_subscription(message_class(types[0]), topic,
                             lambda _data: rates.add(time.monotonic()),
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT),
                             raw=True)
    start = time.monotonic()
    next_report = start + period
    last = None
    while rclpy.ok(context=node.context):
        now = time.monotonic()
        if duration and now - start >= duration:
            break
        if now >= next_report:
            last = rates.stats()
            print(format_stats(last), file=out, flush=True)
            next_report += period
        rclpy.spin_once(node, timeout_sec=min(0.05, max(0.0, next_report - now)))
    last = rates.stats()
    return last
