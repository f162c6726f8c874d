"""MCAP files as rosbag2 writes them: ``ros2msg`` schemas, CDR payloads, zstd chunks.

:class:`McapWriter` writes the records of the MCAP specification (https://mcap.dev/spec)
with the ``mcap`` package's own record classes (header, schemas, channels, chunks, chunk and
message indexes, statistics, summary offsets, footer), except the Message records inside a
chunk: those are framed here with one ``struct`` call each (:meth:`McapWriter.add`) or handed
over already framed in bulk (:meth:`McapWriter.add_framed`), because ``mcap.writer.Writer``
costs several microseconds per message in pure Python (``bench/bench_record.py`` prints it),
more than the whole offline run per step. The file reads with ``mcap.reader.make_reader``,
``ros2 bag`` (the MCAP storage plugin), Foxglove and PlotJuggler.

- Profile ``ros2``; each schema named ``pkg/msg/Type``, encoding ``ros2msg``, its text the
  type's ``.msg`` file from the install's ``share/<pkg>/msg/`` followed by every type it
  uses, each after a line of 80 ``=`` and ``MSG: pkg/Type`` (rosbag2's
  ``LocalMessageDefinitionSource``); channels with message encoding ``cdr``.
- Schema and Channel records are written outside chunks, at once when a topic is
  registered, so every message of the file comes after its channel in file order: a file cut
  off anywhere reads (summary-less, record by record) up to its last complete chunk.
- A chunk is closed, compressed (zstd) and written when it holds :data:`CHUNK_SIZE` bytes or
  when :meth:`McapWriter.flush` is called (the live recorder does so every second); the file
  object is flushed after each chunk, so a process killed with SIGKILL loses at most the open
  chunk.
"""
from __future__ import annotations

import importlib.util
import re
import struct
import zlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import LIBRARY_IDENTIFIER

MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 1 << 20              # bytes of message records per chunk before it is closed
ZSTD_LEVEL = 3
SEPARATOR = "=" * 80
MESSAGE_HEAD = struct.Struct("<BQHIQQ")   # opcode, length, channel, sequence, log, publish
MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")
_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
               "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"}
_ARRAY = re.compile(r"\[[^\]]*\]$")


def msg_file(type_name: str) -> Path:
    """``share/<pkg>/msg/<Type>.msg`` of an installed interface package (``pkg/msg/Type``):
    found next to the package's Python module, where the Jazzy wheels and a ROS install put
    it (``<prefix>/lib/pythonX.Y/site-packages/<pkg>`` and ``<prefix>/share/<pkg>``); the
    package is located, not imported."""
    pkg, _, name = type_name.split("/")
    spec = importlib.util.find_spec(pkg)
    if spec is None or spec.origin is None:
        raise FileNotFoundError(f"{type_name}: package {pkg} is not installed")
    prefix = Path(spec.origin).resolve().parents[4]
    path = prefix / "share" / pkg / "msg" / f"{name}.msg"
    if not path.is_file():
        raise FileNotFoundError(f"{type_name}: no message definition at {path}")
    return path


def _used_types(text: str, pkg: str) -> list[str]:
    """``pkg/msg/Type`` of every non-primitive field type of a ``.msg`` text, in order
    (constants are primitive and skipped; ``Header`` is ``std_msgs``' as in ROS 1 files)."""
    out = []
    for line in text.splitlines():
        tokens = line.split("#", 1)[0].split()
        if len(tokens) < 2 or "=" in tokens[1]:
            continue
        base = _ARRAY.sub("", tokens[0]).split("<=")[0]
        if base in _PRIMITIVES:
            continue
        if "/" in base:
            dep_pkg, dep_name = base.split("/")[0], base.split("/")[-1]
        elif base == "Header":
            dep_pkg, dep_name = "std_msgs", "Header"
        else:
            dep_pkg, dep_name = pkg, base
        out.append(f"{dep_pkg}/msg/{dep_name}")
    return out


def schema_text(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``pkg/msg/Type``, as rosbag2 writes it."""
    seen = [type_name]
    texts = {}
    pending = [type_name]
    while pending:
        name = pending.pop(0)
        texts[name] = msg_file(name).read_text()
        for dep in _used_types(texts[name], name.split("/")[0]):
            if dep not in seen:
                seen.append(dep)
                pending.append(dep)
    parts = [texts[type_name].rstrip("\n") + "\n"]
    for dep in seen[1:]:
        pkg, _, name = dep.split("/")
        parts.append(f"{SEPARATOR}\nMSG: {pkg}/{name}\n{texts[dep].rstrip(chr(10))}\n")
    return "".join(parts)


def frame_messages(channel_id: int, stamps_ns: np.ndarray, payloads: np.ndarray) -> np.ndarray:
    """Message records of one channel, one row of bytes each: ``payloads`` is an
    ``(n, size)`` uint8 array, ``stamps_ns`` the log (= publish) times; sequence = 0."""
    n, size = payloads.shape
    dtype = np.dtype([("op", "u1"), ("len", "<u8"), ("ch", "<u2"), ("seq", "<u4"),
                      ("log", "<u8"), ("pub", "<u8"), ("data", "u1", (size,))])
    rec = np.zeros(n, dtype)
    rec["op"], rec["len"], rec["ch"] = Opcode.MESSAGE, 22 + size, channel_id
    rec["log"] = rec["pub"] = stamps_ns
    rec["data"] = payloads
    return rec.view(np.uint8).reshape(n, dtype.itemsize)


class McapWriter:
    """One MCAP file being written (see the module docstring); ``with`` closes it."""

    def __init__(self, path: Path | str, *, chunk_size: int = CHUNK_SIZE,
                 library: str = "mrr_ftc"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        self.chunk_size = chunk_size
        self._zstd = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[str, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self.counts: dict[int, int] = {}
        self.message_count = 0
        self._start = self._end = None
        self._buf = bytearray()
        self._index: dict[int, list] = {}        # channel -> [times, offsets] (lists/arrays)
        self._chunk_start = self._chunk_end = None
        self._closed = False
        self._file.write(MAGIC)
        self._write(Header("ros2", f"{library}; {LIBRARY_IDENTIFIER}"))

    def __enter__(self) -> McapWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- topics
    def channel(self, topic: str, type_name: str, metadata: dict | None = None) -> int:
        """The channel id of ``topic`` (type ``pkg/msg/Type``), registered on first use."""
        ch = self._channels.get(topic)
        if ch is not None:
            return ch.id
        schema = self._schemas.get(type_name)
        if schema is None:
            schema = Schema(id=len(self._schemas) + 1, name=type_name, encoding="ros2msg",
                            data=schema_text(type_name).encode())
            self._schemas[type_name] = schema
            self._write(schema)
        ch = Channel(id=len(self._channels) + 1, topic=topic, message_encoding="cdr",
                     schema_id=schema.id, metadata=dict(metadata or {}))
        self._channels[topic] = ch
        self.counts[ch.id] = 0
        self._write(ch)
        return ch.id

    # ---------------------------------------------------------------- messages
    def add(self, channel_id: int, log_time_ns: int, data: bytes,
            publish_time_ns: int | None = None) -> None:
        """One message (CDR bytes) into the open chunk."""
        buf = self._buf
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = [[], []]
        index[0].append(log_time_ns)
        index[1].append(len(buf))
        buf += MESSAGE_HEAD.pack(Opcode.MESSAGE, 22 + len(data), channel_id,
                                 self.counts[channel_id],
                                 log_time_ns, publish_time_ns if publish_time_ns is not None
                                 else log_time_ns)
        buf += data
        self.counts[channel_id] += 1
        self.message_count += 1
        if self._chunk_start is None or log_time_ns < self._chunk_start:
            self._chunk_start = log_time_ns
        if self._chunk_end is None or log_time_ns > self._chunk_end:
            self._chunk_end = log_time_ns
        if len(buf) >= self.chunk_size:
            self.flush()

    def add_framed(self, records: bytes | memoryview,
                   index: dict[int, tuple[np.ndarray, np.ndarray]]) -> None:
        """Message records framed already (:func:`frame_messages`), in file order;
        ``index[channel] = (log times, offsets within records)``. Closes the chunk after."""
        base = len(self._buf)
        self._buf += records
        for ch, (times, offsets) in index.items():
            if not len(times):
                continue
            entry = self._index.setdefault(ch, [[], []])
            entry[0] = np.concatenate([np.asarray(entry[0], np.uint64), times])
            entry[1] = np.concatenate([np.asarray(entry[1], np.uint64),
                                       np.asarray(offsets, np.uint64) + base])
            self.counts[ch] += len(times)
            self.message_count += len(times)
            lo, hi = int(np.min(times)), int(np.max(times))
            self._chunk_start = lo if self._chunk_start is None else min(lo, self._chunk_start)
            self._chunk_end = hi if self._chunk_end is None else max(hi, self._chunk_end)
        self.flush()

    def flush(self) -> None:
        """Close the open chunk (if it has messages) and write it and its indexes out."""
        if not self._index:
            return
        data = bytes(self._buf)
        compressed = self._zstd.compress(data)
        chunk = Chunk(compression="zstd", data=compressed,
                      message_start_time=self._chunk_start, message_end_time=self._chunk_end,
                      uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data))
        start = self._file.tell()
        self._write(chunk)
        length = self._file.tell() - start
        offsets, index_start = {}, self._file.tell()
        for ch in sorted(self._index):
            times, where = self._index[ch]
            pairs = np.empty((len(times), 2), "<u8")
            pairs[:, 0], pairs[:, 1] = times, where
            raw = pairs.tobytes()
            offsets[ch] = self._file.tell()
            self._file.write(MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(raw),
                                                     ch, len(raw)))
            self._file.write(raw)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
            chunk_start_offset=start, chunk_length=length, message_index_offsets=offsets,
            message_index_length=self._file.tell() - index_start, compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(data)))
        self._start = (chunk.message_start_time if self._start is None
                       else min(self._start, chunk.message_start_time))
        self._end = (chunk.message_end_time if self._end is None
                     else max(self._end, chunk.message_end_time))
        self._buf = bytearray()
        self._index = {}
        self._chunk_start = self._chunk_end = None
        self._file.flush()

    # ---------------------------------------------------------------- end
    def close(self) -> None:
        """Write the last chunk, the summary section and the footer; close the file."""
        if self._closed:
            return
        self._closed = True
        self.flush()
        self._write(DataEnd(0))
        summary_start = self._file.tell()
        builder = RecordBuilder()
        groups = []

        def group(opcode: int, records: Sequence) -> None:
            begin = builder.count
            for r in records:
                r.write(builder)
            groups.append(SummaryOffset(opcode, summary_start + begin, builder.count - begin))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            message_count=self.message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0, metadata_count=0,
            chunk_count=len(self._chunk_indexes), message_start_time=self._start or 0,
            message_end_time=self._end or 0, channel_message_counts=dict(self.counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        offsets_start = summary_start + builder.count
        for g in groups:
            g.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start),
                         crc)
        self._file.write(summary)
        self._write(Footer(summary_start=summary_start, summary_offset_start=offsets_start,
                           summary_crc=crc))
        self._file.write(MAGIC)
        self._file.close()

    def _write(self, record) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._file.write(builder.end())
