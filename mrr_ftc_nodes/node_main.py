"""The ``main()`` of every node of the stack (Jazzy entry-point shape).

:func:`run` initialises rclpy with the command line, builds the node, spins it until
shutdown (or until ``done(node)``), and always destroys the node and shuts rclpy down. A
node with a ``lean_group`` (its per-step entities) is run by a
:class:`~mrr_ftc_nodes.lean_loop.LeanLoop`, the executor serving the rest between steps; a
node's ``latency`` settings (:mod:`mrr_ftc_nodes.core.latency`) are applied before. A
configuration the node refuses (:class:`~mrr_ftc_nodes.core.params.ConfigError`, or a
parameter rclpy refuses) is one line on stderr and exit status 2, not a traceback.
"""
from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.lean_loop import LeanLoop
from mrr_ftc_nodes.share import configure_dds

SPIN_TIMEOUT_S = 0.1     # how often ``done`` is looked at while nothing happens


def run(name: str, build: Callable[[], Node], args: list[str] | None = None, *,
        done: Callable[[Node], bool] | None = None) -> int:
    """Run the node ``build()`` makes; exit status 0, or 2 for a refused configuration."""
    configure_dds()
    rclpy.init(args=args)
    node = None
    try:
        node = build()
        for line in latency.apply(getattr(node, "latency", None) or latency.LatencyConfig()):
            (node.get_logger().warn if "refused" in line else node.get_logger().info)(line)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        finished = (lambda: False) if done is None else (lambda: done(node))
        group = getattr(node, "lean_group", None)
        if group is not None:
            LeanLoop(node, group, executor).run(stop=finished)
        while rclpy.ok() and not finished():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
    except (ConfigError, ParameterException) as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
