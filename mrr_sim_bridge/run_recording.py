"""A finished offline run as the MCAP recording a ROS run of it would give (``run.mcap``).

Written from the run's :class:`~mrr_sim_bridge.report.Recorder` (the record that also gives
``timeseries.csv``), with the topics, types and stamps of a ROS run
(:mod:`mrr_ftc_nodes.protocol`), stamps and log times in simulated time:

=====================================  ================================  ====================
topic                                  type                              when
=====================================  ================================  ====================
``/mrr/<m>/encoder``                   ``sensor_msgs/JointState``        every control step
                                       (effort: the command applied
                                       over the period before)
``/mrr/<m>/torque``                    ``geometry_msgs/WrenchStamped``   every control step
``/mrr/<m>/command``                   ``sensor_msgs/JointState``        every control step
``/mrr/<m>/residual``                  ``sensor_msgs/JointState``        every control step
``/mrr/<m>/fault``                     ``std_msgs/Bool``                 on change, and every
                                                                         ``STATUS_PERIOD_S``
``/diagnostics``                       ``diagnostic_msgs/               every module every
                                       DiagnosticArray``                 ``STATUS_PERIOD_S``
                                                                         and at flag changes
``/clock``                             ``rosgraph_msgs/Clock``           every
                                                                         ``CLOCK_PERIOD_S``
``/mrr/truth/<m>/actuator_effectiveness``  ``std_msgs/Float64``          every control step
``/mrr/truth/payload_mass``            ``std_msgs/Float64``              every control step
``/mrr/truth/events``                  ``std_msgs/String``               at each scenario
                                                                         event (JSON)
=====================================  ================================  ====================

The ``/mrr/truth/...`` topics are ground truth from the simulation, which no module sees:
the true K_tau of each actuator [-], the tip payload [kg] and the scenario's events as JSON
``{"t", "kind", "module", "value"}`` (kind ``actuator_effectiveness``, ``payload_mass`` or
``torque_sensor_offset``). ``/diagnostics`` carries the statuses the module cores reported
(the same text a module node publishes); ``fault`` and ``/diagnostics`` are decimated to the
module nodes' 1 s heartbeat plus every change, ``/clock`` to the bridge's default 10 ms.
The per-step payloads are filled in bulk (numpy) into the project's CDR templates, the
others encoded one by one, all with :mod:`mrr_ftc_nodes.cdr`, and the topic names come from
:mod:`mrr_ftc_nodes.core.names`: no ROS package is loaded (the offline stack runs without
rclpy).
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mrr_ftc_nodes import cdr
from mrr_ftc_nodes.core import timebase
from mrr_ftc_nodes.core.names import (
    COMMAND,
    DIAGNOSTICS,
    ENCODER,
    FAULT,
    RESIDUAL,
    RESIDUAL_FIELDS,
    TORQUE,
    topic,
)
from mrr_ftc_nodes.core.timebase import NS_PER_S
from mrr_sim_bridge.mcap_recording import CHUNK_SIZE, MESSAGE_HEAD, McapWriter, frame_messages
from mrr_sim_bridge.report import QDOT, Recorder
from mrr_sim_bridge.runner import STATUS_PERIOD_S  # fault heartbeat, as the module nodes
from mrr_sim_bridge.scenario import MODULE_CHANGES, Scenario

CLOCK_PERIOD_S = 0.01     # /clock, the bridge's default clock_period
TRUTH = "/mrr/truth"

JOINT_STATE, WRENCH = "sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped"
FLOAT64, BOOL, STRING = "std_msgs/msg/Float64", "std_msgs/msg/Bool", "std_msgs/msg/String"
DIAGNOSTIC_ARRAY, CLOCK = "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock"
_FLOAT64_TEMPLATE = cdr.ENCAPSULATION + bytes(8)      # std_msgs/Float64: data at byte 4


def truth_topic(module: str, name: str) -> str:
    return f"{TRUTH}/{module}/{name}"


class _DenseTopic:
    """A per-step topic of one fixed layout: a serialized template, the stamp's place (if
    stamped) and the byte offset of each float64 value column."""

    def __init__(self, channel: int, template: bytes, columns: Sequence[tuple[int, np.ndarray]],
                 stamped: bool = True):
        self.channel = channel
        self.template = np.frombuffer(template, np.uint8)
        self.columns = columns
        self.stamped = stamped

    def payloads(self, a: int, b: int, sec: np.ndarray, nanosec: np.ndarray) -> np.ndarray:
        out = np.repeat(self.template[None, :], b - a, axis=0)
        if self.stamped:
            out[:, 4:8] = sec[a:b].astype("<i4").view(np.uint8).reshape(-1, 4)
            out[:, 8:12] = nanosec[a:b].astype("<u4").view(np.uint8).reshape(-1, 4)
        for offset, values in self.columns:
            out[:, offset:offset + 8] = values[a:b].astype("<f8").view(np.uint8).reshape(-1, 8)
        return out


def payload_series(scenario: Scenario, t: np.ndarray) -> np.ndarray:
    """The tip payload [kg] at each step (events applied at the first step at or after)."""
    mass = np.full(t.size, scenario.payload_mass)
    for ev in sorted(scenario.events, key=lambda e: e.t):
        if ev.payload_mass is not None:
            mass[t >= ev.t - 1e-9] = ev.payload_mass
    return mass


def _event_json(ev) -> str:
    for kind in ("payload_mass", *MODULE_CHANGES):     # every event key of the scenario
        value = getattr(ev, kind)
        if value is not None:
            return json.dumps({"t": ev.t, "kind": kind, "module": ev.module, "value": value})
    raise ValueError(f"event at {ev.t}: no change")


def _decimated(t: np.ndarray, period: float) -> np.ndarray:
    """Indices of the first step of each ``period`` of simulated time."""
    bins = np.floor(t / period + 1e-6).astype(np.int64)
    return np.flatnonzero(np.r_[True, bins[1:] != bins[:-1]])


def _sparse_messages(w: McapWriter, scenario: Scenario, rec: Recorder,
                     statuses: Sequence, t: np.ndarray) -> list[tuple[int, int, bytes]]:
    """(step, channel, CDR) of the topics that are not written every step, in step order."""
    out: list[tuple[int, int, bytes]] = []
    clock = w.channel("/clock", CLOCK)
    key = np.rint(t * NS_PER_S).astype(np.int64)
    for k in _decimated(t, CLOCK_PERIOD_S):
        sec, nanosec = divmod(int(key[k]), NS_PER_S)
        out.append((int(k), clock, cdr.encode_clock(sec, nanosec)))
    flags = {True: cdr.encode_bool(True), False: cdr.encode_bool(False)}
    beat = set(_decimated(t, STATUS_PERIOD_S).tolist())
    for name in rec.names:
        ch = w.channel(topic(name, FAULT), BOOL)
        fault = rec.series(name, "fault") > 0.5
        change = set(np.flatnonzero(fault[1:] != fault[:-1]) + 1)
        for k in sorted(beat | change):
            out.append((k, ch, flags[bool(fault[k])]))
    diag = w.channel(DIAGNOSTICS, DIAGNOSTIC_ARRAY) if statuses else None
    for ts, module_statuses in statuses:
        k = int(np.searchsorted(t, ts - 1e-9))
        sec, nanosec = divmod(timebase.to_ns(ts), NS_PER_S)
        for name, s in zip(rec.names, module_statuses, strict=True):
            # as mrr_ftc_nodes.diagnostics.to_msg builds it in a module node
            status = (s.level, f"mrr/{name}", s.message, name,
                      [(str(key), str(v)) for key, v in s.values.items()])
            out.append((k, diag, cdr.encode_diagnostic_array(sec, nanosec, [status])))
    events = w.channel(f"{TRUTH}/events", STRING)
    for ev in scenario.events:
        k = int(np.searchsorted(t, ev.t - 1e-9))
        if k < t.size:
            out.append((k, events, cdr.encode_string(_event_json(ev))))
    out.sort(key=lambda m: m[0])
    return out


def write_mcap(path: Path, scenario: Scenario, rec: Recorder,
               statuses: Sequence = ()) -> Path:
    """Write ``rec`` (a run of ``scenario``) as MCAP to ``path``; ``statuses``: ``(t,
    [Status per module])`` for ``/diagnostics`` (none: no such topic). Returns ``path``."""
    t = rec.times
    key = np.rint(t * NS_PER_S).astype(np.int64)
    sec, nanosec = key // NS_PER_S, key % NS_PER_S
    # a module on `threshold: auto` has no fixed threshold to record: NaN, as in metrics
    thresholds = {m.hardware.name: (math.nan if isinstance(m.config.detector.threshold, str)
                                    else float(m.config.detector.threshold))
                  for m in scenario.modules}
    with McapWriter(path) as w:
        dense: list[_DenseTopic] = []
        for name in rec.names:
            series = rec.data[name]
            enc = cdr.JointStateTemplate(name, [name], 1, 1, 1)
            p_off, v_off, e_off = enc.array_offsets
            tau_c = rec.series(name, "tau_c")
            applied = np.concatenate(([0.0], tau_c[:-1]))      # over the period before
            dense.append(_DenseTopic(w.channel(topic(name, ENCODER),
                                               JOINT_STATE),
                                     enc.pack(0, 0, (0.0,), (0.0,), (0.0,)),
                                     [(p_off, series["q"][:rec.size]),
                                      (v_off, series[QDOT][:rec.size]), (e_off, applied)]))
            tq = cdr.WrenchStampedTemplate(name)
            dense.append(_DenseTopic(w.channel(topic(name, TORQUE), WRENCH),
                                     tq.pack(0, 0), [(tq.wrench_offset + 40,
                                                      rec.series(name, "tau_s"))]))
            cmd = cdr.JointStateTemplate(name, [name], n_effort=1)
            dense.append(_DenseTopic(w.channel(topic(name, COMMAND),
                                               JOINT_STATE), cmd.pack(0, 0, effort=(0.0,)),
                                     [(cmd.array_offsets[2], rec.series(name, "tau_c"))]))
            fields = RESIDUAL_FIELDS
            res = cdr.JointStateTemplate(name, fields, len(fields))
            threshold = np.full(rec.size, thresholds[name])
            columns = {"threshold": threshold, **{f: rec.series(name, f) for f in fields
                                                   if f != "threshold"}}
            dense.append(_DenseTopic(w.channel(topic(name, RESIDUAL),
                                               JOINT_STATE),
                                     res.pack(0, 0, [0.0] * len(fields)),
                                     [(res.array_offsets[0] + 8 * i, columns[f])
                                      for i, f in enumerate(fields)]))
        for name in rec.names:
            dense.append(_DenseTopic(w.channel(truth_topic(name, "actuator_effectiveness"),
                                               FLOAT64), _FLOAT64_TEMPLATE,
                                     [(4, rec.series(name, "k_true"))], stamped=False))
        dense.append(_DenseTopic(w.channel(f"{TRUTH}/payload_mass", FLOAT64),
                                 _FLOAT64_TEMPLATE, [(4, payload_series(scenario, t))],
                                 stamped=False))
        sparse = _sparse_messages(w, scenario, rec, statuses, t)
        _write_blocks(w, dense, sparse, key, sec, nanosec)
    return path


def _write_blocks(w: McapWriter, dense: list[_DenseTopic], sparse: list,
                  key: np.ndarray, sec: np.ndarray, nanosec: np.ndarray) -> None:
    """Chunks of whole steps in time order: each step's sparse messages, then its dense
    ones."""
    n = key.size
    row = sum(22 + 9 + d.template.size for d in dense)          # framed bytes per step
    block = max(1, CHUNK_SIZE // row)
    sp_steps = np.array([m[0] for m in sparse], np.int64)
    j = 0
    for a in range(0, n, block):
        b = min(n, a + block)
        frames = [frame_messages(d.channel, key[a:b], d.payloads(a, b, sec, nanosec))
                  for d in dense]
        rows = np.hstack(frames)
        col = np.cumsum([0] + [f.shape[1] for f in frames[:-1]])
        j_end = int(np.searchsorted(sp_steps, b))
        mine = sparse[j:j_end]
        records = [MESSAGE_HEAD.pack(5, 22 + len(data), ch, 0, int(key[k]), int(key[k])) + data
                   for k, ch, data in mine]
        sizes = np.array([len(r) for r in records], np.int64)
        cum = np.concatenate([[0], np.cumsum(sizes)])
        steps = np.arange(a, b)
        before = cum[np.searchsorted(sp_steps[j:j_end], steps, side="right")]
        index: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        base = (steps - a) * row + before
        for d, c in zip(dense, col, strict=True):
            index[d.channel] = (key[a:b].astype(np.uint64), (base + c).astype(np.uint64))
        flat = rows.tobytes()
        out = bytearray()
        pos = a
        sparse_index: dict[int, tuple[list, list]] = {}
        for i, ((k, ch, _), rec) in enumerate(zip(mine, records, strict=True)):
            out += flat[(pos - a) * row:(k - a) * row]
            pos = k
            times, offsets = sparse_index.setdefault(ch, ([], []))
            times.append(int(key[k]))
            offsets.append(int((k - a) * row + cum[i]))
            out += rec
        out += flat[(pos - a) * row:]
        for ch, (times, offsets) in sparse_index.items():
            index[ch] = (np.array(times, np.uint64), np.array(offsets, np.uint64))
        w.add_framed(bytes(out), index)
        j = j_end
