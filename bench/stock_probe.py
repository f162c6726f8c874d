"""The reference of bench_lockstep: the same per-step traffic with stock rclpy and no control.

One "bridge" (in the calling process) and N trivial "module" processes (this file run as a
script) exchange, per step and module, a ``sensor_msgs/JointState`` encoder and a
``geometry_msgs/WrenchStamped`` torque out and a ``JointState`` command back, reliable QoS,
message objects, ``SingleThreadedExecutor.spin_once``: what an rclpy node does without the
lean loop and the CDR codec. Its steps/s are what the project's lockstep is compared with,
measured in the same run. Scheduled like the project's nodes (:func:`schedule_module`,
:func:`schedule_bridge`), so the ratio is the data path's alone.

    python bench/stock_probe.py MODULE      (a probe module; started by stock_steps_per_s)
"""
from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.latency import LatencyConfig, Pacer
from mrr_sim_bridge.bridge_params import BridgeConfig

QOS = QoSProfile(depth=64, reliability=ReliabilityPolicy.RELIABLE)


def schedule_module() -> None:
    """As a module node's main() once its node exists: every thread of the process (the DDS
    threads included) at SCHED_FIFO where permitted, the garbage collector frozen."""
    latency.apply(LatencyConfig())


def schedule_bridge(fifo: bool = False) -> Pacer:
    """As the lockstep bridge's main() once its node exists: its DDS threads at SCHED_FIFO
    where permitted, its stepping (main) thread too with ``fifo`` (``lockstep_fifo``), else
    at the normal policy; returns the bridge's Pacer (``pace()`` before each step, as the
    bridge does)."""
    latency.apply(LatencyConfig(), main_thread=fifo)
    return Pacer(BridgeConfig().lockstep_yield if fifo else 0.0)


def run_module(name: str) -> None:
    """A probe module: answers each (encoder, torque) pair with a command of the same stamp."""
    rclpy.init()
    node = Node(f"probe_{name}")
    pub = node.create_publisher(JointState, f"/probe/{name}/command", QOS)
    pending: dict[tuple[int, int], int] = {}

    def on_sample(stamp) -> None:
        key = (stamp.sec, stamp.nanosec)
        pending[key] = pending.get(key, 0) + 1
        if pending[key] == 2:
            del pending[key]
            cmd = JointState(name=[name], effort=[0.0])
            cmd.header.stamp = stamp
            pub.publish(cmd)

    node.create_subscription(JointState, f"/probe/{name}/encoder",
                             lambda m: on_sample(m.header.stamp), QOS)
    node.create_subscription(WrenchStamped, f"/probe/{name}/torque",
                             lambda m: on_sample(m.header.stamp), QOS)
    schedule_module()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def stock_steps_per_s(n: int, seconds: float = 5.0, fifo: bool = False) -> float:
    """Lockstep steps/s of the stock probe with ``n`` module processes (wall ``seconds``),
    its bridge scheduled as :func:`schedule_bridge` (``fifo``)."""
    procs = [subprocess.Popen([sys.executable, __file__, f"m{i + 1}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for i in range(n)]
    rclpy.init()
    node = Node("probe_bridge")
    names = [f"m{i + 1}" for i in range(n)]
    enc = {m: node.create_publisher(JointState, f"/probe/{m}/encoder", QOS) for m in names}
    tq = {m: node.create_publisher(WrenchStamped, f"/probe/{m}/torque", QOS) for m in names}
    answered: set[str] = set()
    key = [0]

    def on_command(msg: JointState) -> None:
        if msg.header.stamp.nanosec == key[0] % 1_000_000_000:
            answered.add(msg.name[0])

    for m in names:
        node.create_subscription(JointState, f"/probe/{m}/command", on_command, QOS)
    pacer = schedule_bridge(fifo)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        wait_until_matched(node, executor, [*enc.values(), *tq.values()], "probe modules")
        steps, t0 = 0, time.monotonic()
        while time.monotonic() - t0 < seconds:
            pacer.pace()
            key[0] = (steps + 1) * 1_000_000
            answered.clear()
            for m in names:
                e = JointState(name=[m], position=[0.0], velocity=[0.0])
                e.header.stamp.sec, e.header.stamp.nanosec = divmod(key[0], 1_000_000_000)
                w = WrenchStamped()
                w.header.stamp = e.header.stamp
                enc[m].publish(e)
                tq[m].publish(w)
            wait_until = time.monotonic() + 1.0
            while len(answered) < n and time.monotonic() < wait_until:
                executor.spin_once(timeout_sec=0.1)
            steps += 1
        return steps / (time.monotonic() - t0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        stop(procs)


def wait_until_matched(node: Node, executor, publishers: list, what: str,
                       timeout: float = 60.0) -> None:
    """Spin ``executor`` until every one of ``publishers`` and of ``node``'s subscriptions
    is matched; TimeoutError naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while any(p.get_subscription_count() == 0 for p in publishers) \
            or any(s.get_publisher_count() == 0 for s in node.subscriptions):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what} did not come up")


def cpu_seconds(pid: int | None = None) -> float:
    """User + system CPU time so far of process ``pid`` (default: this one), all threads."""
    if pid is None:
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return usage.ru_utime + usage.ru_stime
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()      # after the command name
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class CpuMark:
    """CPU times of this process (the bridge) and of ``procs`` (the modules) now;
    :meth:`per_step` gives each one's CPU per step since, in µs."""

    def __init__(self, procs: list[subprocess.Popen], step: int):
        self.procs, self.step = procs, step
        self.bridge = cpu_seconds()
        self.modules = [cpu_seconds(p.pid) for p in procs]

    def per_step(self, step: int) -> dict:
        steps = max(1, step - self.step)
        modules = [1e6 * (cpu_seconds(p.pid) - c) / steps
                   for p, c in zip(self.procs, self.modules, strict=True)]
        return {"bridge_us": 1e6 * (cpu_seconds() - self.bridge) / steps,
                "module_us": sum(modules) / len(modules) if modules else 0.0}


def stop(procs: list[subprocess.Popen]) -> None:
    """End the processes this benchmark started: SIGINT, then SIGKILL after 5 s."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


if __name__ == "__main__":
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    run_module(sys.argv[1])
