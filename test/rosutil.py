"""Helpers for tests that run ROS nodes: a private context, spinning until a predicate holds.

No sleeps as synchronisation: `spin_until` spins the executor until the predicate is true or
a deadline passes, and says which.
"""
from __future__ import annotations

import contextlib
import os
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from mrr_ftc_nodes.core.latency import LatencyConfig, set_fifo
from mrr_sim_bridge import scenario
from mrr_sim_bridge.bridge_node import BridgeNode
from mrr_sim_bridge.scenario_files import resolve_config


@contextlib.contextmanager
def as_node_main(priority: int = LatencyConfig().rt_priority):
    """This test process scheduled as a node's main() schedules its process (SCHED_FIFO for
    every thread, where permitted), normal scheduling again afterwards: for tests that run
    the bridge here next to module processes, which their main() schedules so."""
    applied = True
    try:
        set_fifo(priority)
    except PermissionError:
        applied = False
    try:
        yield applied
    finally:
        if applied:
            for tid in os.listdir("/proc/self/task"):
                with contextlib.suppress(ProcessLookupError):
                    os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))


@contextlib.contextmanager
def ros_context(args: list[str] | None = None):
    """A fresh rclpy context (signal handlers off) and an executor bound to it."""
    context = Context()
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=context)
    try:
        yield context, executor
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def spin_until(executor, predicate, timeout: float = 10.0, step: float = 0.01) -> bool:
    """Spin until ``predicate()`` is true (True) or ``timeout`` seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return predicate()


_RUN_DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)


def domain_for(offset: int) -> int:
    """A ROS domain for one test, derived from this run's ROS_DOMAIN_ID (set per run by the
    Makefile and conftest): tests of one run differ by their offset, and runs started with
    different domains get shifted sets. Kept in 1..101: higher domains put DDS ports into
    Linux's ephemeral port range (ROS 2 documentation), where they can collide."""
    return 1 + (_RUN_DOMAIN * 7 + offset) % 101


def idle_bridge(context, **changes):
    """A BridgeNode on Section V for an hour of simulated time without events that starts at
    once without module nodes (it steps the braked chain); ``changes``: scenario fields."""
    raw = scenario.load_raw(resolve_config("paper_sec5"))
    raw.update(duration=3600.0, events=[], **changes)
    return BridgeNode(scenario=scenario.from_dict(raw), context=context,
                      parameter_overrides=[Parameter("start_timeout", value=0.01)])
