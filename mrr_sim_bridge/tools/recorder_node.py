"""``mrr record``: every ``/mrr/**``, ``/diagnostics`` and ``/clock`` message of a live graph
into an MCAP file (:mod:`mrr_sim_bridge.mcap_recording`), as ``ros2 bag record`` would.

The node looks at the graph every ``DISCOVERY_PERIOD_S`` and subscribes to each new topic
that matches, raw (the CDR bytes as they came off the wire, never deserialized), with the
QoS its publishers offer (reliable if all of them are, transient local if all of them are,
so a latched ``fault`` flag written before the recorder started is recorded too) and a deep
history (``RECORD_DEPTH``). The subscriptions are served by a
:class:`~mrr_ftc_nodes.lean_loop.LeanLoop`, rebuilt when a topic is added. Log time is the
wall-clock receive time (as rosbag2), publish time the same; the messages' own header stamps
carry the simulated time. Its DDS threads are scheduled as the nodes are (SCHED_FIFO where
permitted, :mod:`mrr_ftc_nodes.core.latency`), so that messages are taken into its history
on time; its loop, which is CPU-bound at 1 kHz, is not (as the lockstep bridge's is not): a
loop that falls behind by more than the history loses the oldest messages.

Ending: SIGINT (Ctrl-C) or SIGTERM, or ``--duration`` seconds: the messages already
received are taken, the open chunk, the summary and the footer are written and the file is
complete. SIGKILL: the file ends after the last
chunk written; chunks are closed every ``FLUSH_PERIOD_S`` (1 s) or at ``CHUNK_SIZE`` bytes
(1 MiB), whichever comes first, so at most that much is lost. Such a file has no summary;
``mcap``'s record-by-record reader (``mcap.stream_reader.StreamReader``) reads it up to the
cut.
"""
from __future__ import annotations

import importlib
import resource
import signal
import sys
import time
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.latency import LatencyConfig
from mrr_ftc_nodes.lean_loop import LeanGroup, LeanLoop
from mrr_ftc_nodes.share import configure_dds
from mrr_sim_bridge.mcap_recording import McapWriter

DISCOVERY_PERIOD_S = 0.2
FLUSH_PERIOD_S = 1.0
RECORD_DEPTH = 2000
TOPICS = (protocol.NAMESPACE_ROOT + "/", protocol.DIAGNOSTICS, "/clock")


def recorded(topic: str) -> bool:
    """``/mrr/**``, ``/diagnostics`` and ``/clock``."""
    return topic.startswith(TOPICS[0]) or topic in TOPICS[1:]


def message_class(type_name: str):
    """The Python class of ``pkg/msg/Type``."""
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def matching_qos(publishers) -> QoSProfile:
    """A subscription QoS every publisher of a topic can serve, as deep as a recorder
    needs."""
    qos = [p.qos_profile for p in publishers]
    reliable = bool(qos) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in qos)
    latched = bool(qos) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in qos)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=RECORD_DEPTH,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


class RecorderNode(Node):
    """Subscribes to the recorded topics as they appear and writes them to ``writer``."""

    def __init__(self, writer: McapWriter, **kwargs):
        super().__init__("mrr_recorder", namespace="/", **kwargs)
        self.writer = writer
        self.lean_group = LeanGroup()
        self.topics: dict[str, int] = {}          # topic -> channel id
        self.changed = False                      # a subscription was added since the loop
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady)
        self.create_timer(FLUSH_PERIOD_S, writer.flush, clock=steady)

    def discover(self) -> None:
        """Subscribe to every recorded topic not yet subscribed that has a publisher."""
        for topic, types in self.get_topic_names_and_types():
            if topic in self.topics or not recorded(topic) or len(types) != 1:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            channel = self.writer.channel(topic, types[0])
            self.topics[topic] = channel
            self.create_subscription(
                message_class(types[0]), topic,
                lambda data, ch=channel, add=self.writer.add: add(ch, time.time_ns(), data),
                matching_qos(publishers), raw=True, callback_group=self.lean_group)
            self.changed = True


def record(out: Path, duration: float | None = None, out_stream=sys.stdout) -> dict[str, int]:
    """Record until SIGINT/SIGTERM (or ``duration`` s wall); returns messages per topic."""
    configure_dds()
    # SIGINT and SIGTERM end the loop through a flag, not by shutting the context down, so
    # that what the reader histories still hold is taken into the file before it is closed
    # (a run stopped right after its last step is then recorded to the end)
    stopping = []
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stopping.append(True))
    writer = McapWriter(out)
    node = RecorderNode(writer)
    # its DDS threads (once they exist) at the nodes' priority, so that what the nodes send
    # is received into the deep history; its loop is CPU-bound and stays at the normal
    # policy like a lockstep bridge's by default (with lockstep_fifo: in the share it leaves)
    for line in latency.apply(LatencyConfig(), main_thread=False):
        print(line, file=out_stream)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    end = None if duration is None else time.monotonic() + duration
    print(f"recording /mrr/**, /diagnostics, /clock into {out} (Ctrl-C to stop)",
          file=out_stream, flush=True)
    try:
        node.discover()
        loop = None
        while rclpy.ok() and not stopping and (end is None or time.monotonic() < end):
            node.changed = False
            loop = LeanLoop(node, node.lean_group, executor)
            loop.run(stop=lambda: node.changed or bool(stopping)
                     or (end is not None and time.monotonic() >= end))
        if loop is not None and rclpy.ok():
            loop.drain()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except _rclpy.RCLError:
        if rclpy.ok():
            raise           # else: a signal shut the context down while the loop served it
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)     # let the file be finished
        executor.shutdown()
        counts = {topic: writer.counts[ch] for topic, ch in node.topics.items()}
        node.destroy_node()
        rclpy.try_shutdown()
        writer.close()
    cpu = resource.getrusage(resource.RUSAGE_SELF)
    print(f"wrote {out}: {sum(counts.values())} messages on {len(counts)} topics "
          f"({cpu.ru_utime + cpu.ru_stime:.1f} s CPU)", file=out_stream, flush=True)
    return counts
