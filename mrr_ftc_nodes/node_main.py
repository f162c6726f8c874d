"""The ``main()`` of every node of the stack (Jazzy entry-point shape).

:func:`run` initialises rclpy with the command line, builds the node, spins it until
shutdown (or until ``done(node)``), and always destroys the node and shuts rclpy down. A
node with a ``lean_group`` (its per-step entities) is run by a
:class:`~mrr_ftc_nodes.lean_loop.LeanLoop`, the executor serving the rest between steps; a
node's ``latency`` settings (:mod:`mrr_ftc_nodes.core.latency`) are applied before. A
configuration the node refuses (:class:`~mrr_ftc_nodes.core.params.ConfigError`, a
parameter rclpy refuses, a params file that is missing, no ROS params file, has no section for
the node (:mod:`mrr_ftc_nodes.params_files`) or that rcl cannot parse) is one line on stderr
and exit status 2, not a traceback. Ctrl-C is a clean stop (exit status 0) wherever it lands,
also while the executor builds a wait set on the context the signal just shut down.
"""
from __future__ import annotations

import re
import sys
from collections.abc import Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node

from mrr_ftc_nodes import params_files
from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.lean_loop import LeanLoop
from mrr_ftc_nodes.share import configure_dds

SPIN_TIMEOUT_S = 0.1     # how often ``done`` is looked at while nothing happens


def run(name: str, build: Callable[[], Node], args: list[str] | None = None, *,
        fqn: Callable[[], str], done: Callable[[Node], bool] | None = None) -> int:
    """Run the node ``build()`` makes; exit status 0, or 2 for a refused configuration.
    ``fqn()``: the fully qualified name the node will have (read from the initialised
    command line), whose section every params file must have."""
    configure_dds()
    try:
        argv, files = params_files.prepare(sys.argv if args is None else args)
        rclpy.init(args=argv)
    except ConfigError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return 2
    except _rclpy.RCLError as exc:             # what rcl refused in the arguments
        print(f"{name}: error: {rcl_reason(exc)}", file=sys.stderr)
        return 2
    node = None
    try:
        params_files.check_sections(files, fqn())
        node = build()
        for line in latency.apply(getattr(node, "latency", None) or latency.LatencyConfig(),
                                  main_thread=getattr(node, "latency_main_thread", True)):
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
    except _rclpy.RCLError:
        if rclpy.ok():
            raise                        # not the context a signal shut down: a real error
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def rcl_reason(exc: Exception) -> str:
    """rcl's reason in one line: ``Couldn't parse params file: '--params-file F'. Error:
    Cannot have a value before ros__parameters at line 5, at ./src/parse.c:793, at
    ./src/rcl/arguments.c:406`` -> up to the first source location."""
    text = " ".join(str(exc).split())
    return re.split(r",? at \S+\.c:\d+", text)[0].rstrip(", ")
