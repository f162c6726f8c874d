"""Recording a ROS run from the modules' ``residual`` streams, for metrics and plots.

Each module publishes, per answered measurement, its view of the step (``q``, ``q_d``,
``residual``, ``fault``, ``tau_c``, ``tau_s``, ``k_hat``; see :mod:`mrr_ftc_nodes.protocol`).
:class:`StepRecorder` subscribes to those streams of the named modules, groups the samples by
stamp and fills a :class:`mrr_sim_bridge.report.Recorder`, so a ROS run yields the same
``metrics.json``, ``timeseries.csv`` and plots as the offline runner. Steps a module did not
answer (killed, not yet started) stay NaN.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from rclpy.node import Node
from sensor_msgs.msg import JointState

from mrr_ftc_nodes import cdr, protocol
from mrr_ftc_nodes.core.timebase import NS_PER_S, ns_to_time
from mrr_sim_bridge.report import CHANNELS, Recorder
from mrr_sim_bridge.scenario import Scenario


class StepRecorder:
    """Collects every module's residual stream on ``node`` (live), or from the CDR bytes
    given to :meth:`add` (``node`` None: e.g. read back from a recording, :func:`from_mcap`)."""

    def __init__(self, node: Node | None, modules: Sequence[str], callback_group=None):
        self.modules = tuple(modules)
        self.rows: dict[int, dict[str, tuple]] = {}
        self.thresholds: dict[int, dict[str, float]] = {}   # the residual's, at each step
        self.counts = dict.fromkeys(self.modules, 0)
        self._layout = {name: cdr.JointStateDecoder(name, protocol.RESIDUAL_FIELDS,
                                                    len(protocol.RESIDUAL_FIELDS))
                        for name in self.modules}
        self.malformed = 0
        self._subs = [] if node is None else [node.create_subscription(
            JointState, protocol.topic(name, protocol.RESIDUAL),
            lambda data, n=name: self.add(n, data), protocol.RECORD_QOS,
            raw=True, callback_group=callback_group)   # decoded here: cheaper than a message
            for name in self.modules]
        self.fault_since: dict[str, float] = {}     # first recorded step with the flag up

    def matched(self) -> bool:
        """Every module's residual stream has a matched publisher (start stepping after)."""
        return all(sub.get_publisher_count() > 0 for sub in self._subs)

    def add(self, module: str, data: bytes) -> None:
        """One ``residual`` message of ``module`` (its CDR bytes)."""
        try:
            msg = self._layout[module].decode(data)
        except cdr.CdrError:
            self.malformed += 1
            return
        v = dict(zip(msg.names, msg.position, strict=False))
        key = msg.sec * NS_PER_S + msg.nanosec
        if v["fault"] > 0.5 and module not in self.fault_since:
            self.fault_since[module] = ns_to_time(key)
        self.thresholds.setdefault(key, {})[module] = v["threshold"]
        self.rows.setdefault(key, {})[module] = (
            v["q"], v["q_d"], v["residual"], v["fault"], v["tau_c"], v["tau_s"], math.nan,
            v["k_hat"])
        self.counts[module] += 1

    def last_time(self) -> float:
        return max(self.rows) * 1e-9 if self.rows else 0.0

    def to_recorder(self, scenario: Scenario) -> Recorder:
        """The recorded steps in time order, with the true K_tau taken from the scenario's
        events (the modules do not know it)."""
        rec = Recorder(self.modules, len(self.rows))
        k_true = dict.fromkeys(self.modules, 1.0)
        events = [e for e in scenario.events if e.actuator_effectiveness is not None]
        nan_row = (math.nan,) * len(CHANNELS)
        for key in sorted(self.rows):
            t = key * 1e-9
            while events and events[0].t <= t + 1e-9:
                ev = events.pop(0)
                if ev.module in k_true:
                    k_true[ev.module] = ev.actuator_effectiveness
            row = self.rows[key]
            values = {}
            for name in self.modules:
                sample = row.get(name, nan_row)
                values[name] = sample[:6] + (k_true[name],) + sample[7:]
            rec.add(t, values)
        return rec

    def threshold_series(self) -> dict[str, np.ndarray]:
        """Each module's residual threshold at every recorded step (the rows of
        :meth:`to_recorder`; NaN where it did not answer or did not test)."""
        keys = sorted(self.rows)
        return {name: np.array([self.thresholds[k].get(name, math.nan) for k in keys])
                for name in self.modules}


def from_mcap(path: Path | str, modules: Sequence[str]) -> StepRecorder:
    """The modules' residual streams as recorded in the MCAP file ``path`` (``mrr record``)."""
    rec = StepRecorder(None, modules)
    topics = {protocol.topic(name, protocol.RESIDUAL): name for name in modules}
    with open(path, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages(topics=list(topics)):
            rec.add(topics[channel.topic], message.data)
    return rec
