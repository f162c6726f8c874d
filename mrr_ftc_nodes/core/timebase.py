"""Time as it travels in ROS stamps: whole nanoseconds, read back as sec + nanosec * 1e-9.

The offline runner computes its sample times through :func:`stamp_time` so that a module
core sees bit-identical times offline and behind the lockstep bridge (a friction stick
decision can turn a last-bit difference into a visible one after a few seconds).
"""
from __future__ import annotations

NS_PER_S = 1_000_000_000


def to_ns(t: float) -> int:
    """Seconds -> integer nanoseconds, rounded (what ``protocol.to_stamp`` stores)."""
    return round(t * 1e9)


def ns_to_time(ns: int) -> float:
    """Integer nanoseconds -> seconds, the way ``protocol.from_stamp`` reads a stamp."""
    return ns // NS_PER_S + (ns % NS_PER_S) * 1e-9


def stamp_time(t: float) -> float:
    """``t`` after a round trip through a stamp."""
    return ns_to_time(to_ns(t))
