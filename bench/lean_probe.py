"""The transport floor of bench_lockstep: the project's data path with no work on it.

The same processes and per-step traffic as ``stock_probe.py`` (per step and module a
``sensor_msgs/JointState`` encoder and a ``geometry_msgs/WrenchStamped`` torque out, a
``JointState`` command back), scheduled as the project's nodes are, but sent and served as
they do it: the QoS of
``protocol`` (``STREAM_QOS`` out, ``COMMAND_QOS`` back), raw CDR taken and published as
bytes (``cdr`` templates), every per-step entity served by a ``LeanLoop``. The trivial
modules answer each (encoder, torque) pair with a zero command of its stamp; the "bridge"
begins the next step once every module answered, with no physics and no bookkeeping. Its
steps/s are what this machine's rclpy and Fast DDS allow the project's data path, measured in
the same run as the project's lockstep: the ratio of the two is what the controller, the
detector, the physics and the nodes' bookkeeping cost.

    python bench/lean_probe.py MODULE      (a probe module; started by lean_steps_per_s)
"""
from __future__ import annotations

import os
import struct
import subprocess
import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from stock_probe import CpuMark, schedule_bridge, schedule_module, stop, wait_until_matched

from mrr_ftc_nodes import cdr
from mrr_ftc_nodes.lean_loop import LeanGroup, LeanLoop
from mrr_ftc_nodes.protocol import COMMAND_QOS, STREAM_QOS

STAMP = struct.Struct("<iI")      # header.stamp after the 4-byte CDR encapsulation header
NS_PER_S = 1_000_000_000


def stamp_of(data: bytes) -> tuple[int, int]:
    return STAMP.unpack_from(data, 4)


def run_module(name: str) -> None:
    """A probe module: answers each (encoder, torque) pair with a command of the same stamp."""
    rclpy.init()
    node = Node(f"lean_probe_{name}")
    group = LeanGroup()
    pub = node.create_publisher(JointState, f"/lean_probe/{name}/command", COMMAND_QOS)
    command = cdr.JointStateTemplate("", [name], 0, 0, 1)
    pending: dict[tuple[int, int], int] = {}

    def on_sample(data: bytes) -> None:
        key = stamp_of(data)
        pending[key] = pending.get(key, 0) + 1
        if pending[key] == 2:
            del pending[key]
            pub.publish(command.pack(*key, effort=(0.0,)))

    for msg_type, stream in ((JointState, "encoder"), (WrenchStamped, "torque")):
        node.create_subscription(msg_type, f"/lean_probe/{name}/{stream}", on_sample,
                                 STREAM_QOS, callback_group=group, raw=True)
    schedule_module()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        LeanLoop(node, group, executor).run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def lean_steps_per_s(n: int, seconds: float = 5.0, cpu: dict | None = None,
                     fifo: bool = False) -> float:
    """Lockstep steps/s of the lean probe with ``n`` module processes (wall ``seconds``),
    its bridge scheduled as ``schedule_bridge(fifo)``; ``cpu`` gets the CPU per step of the
    bridge and of a module (:class:`CpuMark`)."""
    procs = [subprocess.Popen([sys.executable, __file__, f"m{i + 1}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for i in range(n)]
    rclpy.init()
    node = Node("lean_probe_bridge")
    group = LeanGroup()
    names = [f"m{i + 1}" for i in range(n)]
    enc = {m: node.create_publisher(JointState, f"/lean_probe/{m}/encoder", STREAM_QOS)
           for m in names}
    tq = {m: node.create_publisher(WrenchStamped, f"/lean_probe/{m}/torque", STREAM_QOS)
          for m in names}
    enc_bytes = {m: cdr.JointStateTemplate("", [m], 1, 1, 0) for m in names}
    tq_bytes = cdr.WrenchStampedTemplate("")
    state = {"step": 0, "answered": 0, "t0": 0.0, "end": None}
    pacer = None

    def publish_step() -> None:
        pacer.pace()
        state["step"] += 1
        state["answered"] = 0
        sec, nanosec = divmod(state["step"] * 1_000_000, NS_PER_S)
        for m in names:
            enc[m].publish(enc_bytes[m].pack(sec, nanosec, (0.0,), (0.0,)))
            tq[m].publish(tq_bytes.pack(sec, nanosec))

    def on_command(data: bytes) -> None:
        sec, nanosec = stamp_of(data)
        if sec * NS_PER_S + nanosec == state["step"] * 1_000_000:
            state["answered"] += 1
            if state["answered"] == n and state["end"] is None:
                if time.monotonic() - state["t0"] >= seconds:
                    state["end"] = time.monotonic()
                else:
                    publish_step()

    for m in names:
        node.create_subscription(JointState, f"/lean_probe/{m}/command", on_command,
                                 COMMAND_QOS, callback_group=group, raw=True)
    pacer = schedule_bridge(fifo)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        wait_until_matched(node, executor, [*enc.values(), *tq.values()], "lean probe modules")
        limit = time.monotonic() + seconds + 60.0      # a lost sample stalls the lockstep
        mark = CpuMark(procs, 0)
        state["t0"] = time.monotonic()
        publish_step()
        LeanLoop(node, group, executor).run(
            stop=lambda: state["end"] is not None or time.monotonic() > limit)
        end = state["end"] or time.monotonic()
        if cpu is not None:
            cpu.update(mark.per_step(state["step"]))
        return (state["step"] - 1) / (end - state["t0"])
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        stop(procs)


if __name__ == "__main__":
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    run_module(sys.argv[1])
