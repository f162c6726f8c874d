"""CDR for the per-step messages without rclpy: ``sensor_msgs/JointState`` and
``geometry_msgs/WrenchStamped``, written byte for byte as ``rclpy.serialization`` writes them
(padding as zeros where Fast CDR leaves it uninitialised) and read back into plain Python
values. Only ``struct`` is used; no ROS import.

Specification
-------------
OMG DDS-XTypes 1.3, 7.4.3 (XCDR version 1, "plain CDR"), little endian: the data
representation the ROS 2 rmw layers (rmw_fastrtps via Fast CDR, rmw_cyclonedds) put into topic
payloads and that ``serialize_message`` returns.

- Encapsulation header (4 bytes): representation identifier ``00 01`` (CDR_LE), then two
  option bytes whose low two bits count padding bytes after the data (XTypes 1.3
  7.6.3.1.2). Both types end on a 4-byte boundary (a uint32 or float64 comes last), so
  there is none: written ``00 00``. The reader finds the end from the fields and ignores the
  options and whatever follows.
- Every primitive is aligned to its own size (int32/uint32 to 4, float64 to 8), counted from
  the first byte after the header (so a float64 sits at an absolute offset = 4 mod 8).
  Padding is written as zero and ignored when read: Fast CDR leaves it uninitialised, and so
  does the tail ``serialize_message`` returns (see "Reading").
- ``string``: uint32 length that counts the terminating NUL, the UTF-8 bytes, the NUL.
- ``sequence<T>``: uint32 element count, then the elements (the first one aligned for T).
- Structures: members in declaration order, nested structures inline, no padding of their
  own beyond the alignment of each primitive.

Layouts (offsets from the start of the body, i.e. after the 4-byte header)::

    JointState     0 int32 stamp.sec, 4 uint32 stamp.nanosec, 8 string frame_id,
                   sequence<string> name, sequence<float64> position, velocity, effort
    WrenchStamped  0 int32 stamp.sec, 4 uint32 stamp.nanosec, 8 string frame_id,
                   (aligned to 8) float64 force.x, .y, .z, torque.x, .y, .z

Example: the project's encoder message of module ``m1`` (q, qdot) is 64 bytes: header, stamp,
``03 00 00 00 'm1' 00`` + 1 pad, name count 1, ``03 00 00 00 'm1' 00`` + 1 pad, position count
1, q at body 32, velocity count 1 + 4 pad, qdot at body 48, effort count 0.

API
---
- :func:`encode_joint_state`, :func:`encode_wrench_stamped`: any layout -> ``bytes``;
  :func:`encode_clock`, :func:`encode_bool`, :func:`encode_string`,
  :func:`encode_diagnostic_array` for the recordings of offline runs.
- :class:`JointStateTemplate`, :class:`WrenchStampedTemplate`: one fixed layout, built once;
  ``pack`` patches stamp and float fields in place with ``struct.pack_into`` at offsets
  computed once and returns ``bytes``.
- :func:`decode_joint_state`, :func:`decode_wrench_stamped`: any valid buffer ->
  :class:`JointStateData` / :class:`WrenchStampedData` (plain NamedTuples; float arrays as
  tuples).
- :class:`JointStateDecoder`, :class:`WrenchStampedDecoder`: one ``unpack_from`` for an
  expected layout (frame_id, names and array lengths); anything else goes to the general
  decoder, so the result is always the one :func:`decode_joint_state` gives.
- :class:`CdrError` (a ``ValueError``): the only exception decoding raises, for any buffer;
  encoding raises it too for values CDR cannot carry.

Publishing and taking
---------------------
``rclpy.publisher.Publisher.publish(msg)`` sends ``bytes`` as they are (``publish_raw``);
a ``bytearray`` or ``memoryview`` is refused with ``TypeError`` (rclpy 7.1.6 tests
``isinstance(msg, bytes)``), which is why the templates return a ``bytes`` copy of their
buffer. ``subscription.handle.take_message(msg_type, True)`` returns ``(bytes, info)`` or
``None``: the payload as it came off the wire (the published bytes unchanged; for a message
object, exactly the message length), which the decoders read. A subscriber of the ordinary
kind gets a template's bytes as a normal message; bytes it cannot deserialize it drops
without an error (seen with a 5-byte payload), so only a raw reader can count them.

Reading
-------
Rejected with :class:`CdrError`: a header other than CDR_LE (big-endian CDR and XCDR2 are not
supported), any field running past the end, a sequence count larger than the remaining bytes
could hold, a string without NUL terminator, with a NUL inside or not valid UTF-8.
Accepted: trailing bytes after the message (``serialize_message`` returns a buffer as long as
Fast DDS's size estimate, whose tail is uninitialised memory; RTPS may pad payloads to 4
bytes), any option bytes, any padding content, and a string length of 0 read as ``""`` (as
Fast CDR reads it). Differences from rclpy's reader, where this codec is stricter: rclpy
truncates a string at an inner NUL, replaces invalid UTF-8, keeps a string without NUL and
reads big-endian and XCDR2 headers.

Limits
------
Little endian only, on any host (``struct`` with ``<``). Stamps: ``sec`` int32, ``nanosec``
uint32 (the message types' ranges; this module does not insist on nanosec < 1e9). Strings
and sequences up to what a uint32 length and the buffer allow. A template is not thread
safe: ``pack`` patches one shared buffer (the returned ``bytes`` are the caller's own).
"""
from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from typing import NamedTuple

ENCAPSULATION = b"\x00\x01\x00\x00"      # CDR_LE, options 0
_REPRESENTATION = ENCAPSULATION[:2]
_HEADER = len(ENCAPSULATION)             # alignment is counted from here

_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_WRENCH = struct.Struct("<6d")
_EMPTY = struct.Struct("<")              # a zero-length array in a template: no values
_F64: dict[int, struct.Struct] = {}      # float64[n] formats, cached for small n
_F64_CACHE_MAX = 256

_REPRESENTATIONS = {
    b"\x00\x00": "CDR_BE (big-endian XCDR1)",
    b"\x00\x02": "PL_CDR_BE", b"\x00\x03": "PL_CDR_LE",
    b"\x00\x06": "CDR2_BE", b"\x00\x07": "CDR2_LE", b"\x00\x08": "D_CDR2_BE",
    b"\x00\x09": "D_CDR2_LE", b"\x00\x0a": "PL_CDR2_BE", b"\x00\x0b": "PL_CDR2_LE",
}


class CdrError(ValueError):
    """A buffer that is not a valid CDR_LE encoding of the expected type, or a value that
    cannot be encoded; the message says which field and why."""


class JointStateData(NamedTuple):
    """A decoded ``sensor_msgs/JointState``; field order is that of
    :func:`encode_joint_state`, so ``encode_joint_state(*data)`` writes it back."""
    sec: int
    nanosec: int
    frame_id: str = ""
    names: tuple[str, ...] = ()
    position: tuple[float, ...] = ()
    velocity: tuple[float, ...] = ()
    effort: tuple[float, ...] = ()


class WrenchStampedData(NamedTuple):
    """A decoded ``geometry_msgs/WrenchStamped``, flat (force x y z, torque x y z);
    ``encode_wrench_stamped(*data)`` writes it back."""
    sec: int
    nanosec: int
    frame_id: str = ""
    fx: float = 0.0
    fy: float = 0.0
    fz: float = 0.0
    tx: float = 0.0
    ty: float = 0.0
    tz: float = 0.0


def _f64(n: int) -> struct.Struct:
    st = _F64.get(n)
    if st is None:
        st = struct.Struct(f"<{n}d")
        if n <= _F64_CACHE_MAX:
            _F64[n] = st
    return st


# ------------------------------------------------------------------------------- encoding

def _pad(out: bytearray, size: int) -> None:
    gap = -(len(out) - _HEADER) % size
    if gap:
        out += bytes(gap)


def _text(value: object, what: str) -> bytes:
    if not isinstance(value, str):
        raise CdrError(f"{what}: expected str, got {type(value).__name__}")
    try:
        raw = value.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise CdrError(f"{what}: not encodable as UTF-8 ({exc.reason})") from None
    if b"\x00" in raw:
        raise CdrError(f"{what}: contains NUL, which a CDR string cannot carry")
    return raw


def _put_string(out: bytearray, raw: bytes) -> None:
    _pad(out, 4)
    out += _U32.pack(len(raw) + 1)
    out += raw
    out.append(0)


def _put_stamp(out: bytearray, sec: int, nanosec: int) -> None:
    try:
        out += _STAMP.pack(sec, nanosec)
    except struct.error:
        raise CdrError(f"header.stamp: sec must be an int32 and nanosec a uint32, "
                       f"got {sec!r}, {nanosec!r}") from None


def _floats(values: Iterable[float], what: str) -> tuple:
    if isinstance(values, (str, bytes)):
        raise CdrError(f"{what}: expected a sequence of numbers, got {type(values).__name__}")
    try:
        return tuple(values)
    except TypeError:
        raise CdrError(f"{what}: expected a sequence of numbers, "
                       f"got {type(values).__name__}") from None


def _put_f64_seq(out: bytearray, values: tuple, what: str) -> None:
    _pad(out, 4)
    out += _U32.pack(len(values))
    if values:
        _pad(out, 8)
        try:
            out += _f64(len(values)).pack(*values)
        except struct.error as exc:
            raise CdrError(f"{what}: {exc}") from None


def encode_joint_state(sec: int, nanosec: int, frame_id: str = "",
                       names: Sequence[str] = (), position: Iterable[float] = (),
                       velocity: Iterable[float] = (), effort: Iterable[float] = ()) -> bytes:
    """``sensor_msgs/JointState`` of any layout -> CDR_LE bytes (header included)."""
    if isinstance(names, str):
        raise CdrError("name: expected a sequence of str, got a str")
    arrays = [_floats(position, "position"), _floats(velocity, "velocity"),
              _floats(effort, "effort")]
    out = bytearray(ENCAPSULATION)
    _put_stamp(out, sec, nanosec)
    _put_string(out, _text(frame_id, "header.frame_id"))
    try:
        names = list(names)
    except TypeError:
        raise CdrError(f"name: expected a sequence of str, got {type(names).__name__}") from None
    _pad(out, 4)                                     # frame_id ends on any byte
    out += _U32.pack(len(names))
    for i, name in enumerate(names):
        _put_string(out, _text(name, f"name[{i}]"))
    for what, values in zip(("position", "velocity", "effort"), arrays, strict=True):
        _put_f64_seq(out, values, what)
    return bytes(out)


def _encode_wrench_head(sec: int, nanosec: int, frame_id: str) -> bytearray:
    out = bytearray(ENCAPSULATION)
    _put_stamp(out, sec, nanosec)
    _put_string(out, _text(frame_id, "header.frame_id"))
    _pad(out, 8)
    return out


def encode_wrench_stamped(sec: int, nanosec: int, frame_id: str = "",
                          fx: float = 0.0, fy: float = 0.0, fz: float = 0.0,
                          tx: float = 0.0, ty: float = 0.0, tz: float = 0.0) -> bytes:
    """``geometry_msgs/WrenchStamped`` -> CDR_LE bytes (header included)."""
    out = _encode_wrench_head(sec, nanosec, frame_id)
    try:
        out += _WRENCH.pack(fx, fy, fz, tx, ty, tz)
    except struct.error as exc:
        raise CdrError(f"wrench: {exc}") from None
    return bytes(out)


def encode_clock(sec: int, nanosec: int) -> bytes:
    """``rosgraph_msgs/Clock`` (one ``builtin_interfaces/Time``) -> CDR_LE bytes."""
    out = bytearray(ENCAPSULATION)
    _put_stamp(out, sec, nanosec)
    return bytes(out)


def encode_bool(value: bool) -> bytes:
    """``std_msgs/Bool`` -> CDR_LE bytes (one byte after the header)."""
    return ENCAPSULATION + (b"\x01" if value else b"\x00")


def encode_string(data: str) -> bytes:
    """``std_msgs/String`` -> CDR_LE bytes."""
    out = bytearray(ENCAPSULATION)
    _put_string(out, _text(data, "data"))
    return bytes(out)


def encode_diagnostic_array(sec: int, nanosec: int,
                            statuses: Iterable[tuple[int, str, str, str,
                                                     Sequence[tuple[str, str]]]]) -> bytes:
    """``diagnostic_msgs/DiagnosticArray`` (empty frame_id) -> CDR_LE bytes; each status
    ``(level, name, message, hardware_id, [(key, value), ...])``, level a byte."""
    out = bytearray(ENCAPSULATION)
    _put_stamp(out, sec, nanosec)
    _put_string(out, b"")
    statuses = list(statuses)
    _pad(out, 4)
    out += _U32.pack(len(statuses))
    for i, (level, name, message, hardware_id, values) in enumerate(statuses):
        if not isinstance(level, int) or not 0 <= level < 256:
            raise CdrError(f"status[{i}].level: expected a byte (0..255), got {level!r}")
        out.append(level)
        for what, text in (("name", name), ("message", message), ("hardware_id", hardware_id)):
            _put_string(out, _text(text, f"status[{i}].{what}"))
        values = list(values)
        _pad(out, 4)
        out += _U32.pack(len(values))
        for j, (key, value) in enumerate(values):
            _put_string(out, _text(key, f"status[{i}].values[{j}].key"))
            _put_string(out, _text(value, f"status[{i}].values[{j}].value"))
    return bytes(out)


# ------------------------------------------------------------------------------- templates

def _check_length(value: int, what: str) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or not 0 <= value < 2**32:
        raise CdrError(f"{what}: expected an array length (int >= 0), got {value!r}")
    return value


class _JointStateLayout:
    """Where everything of one fixed JointState layout sits, and the ``struct`` format that
    reads the whole message in one call (padding as ``x``, strings with their NUL as ``s``)."""

    def __init__(self, frame_id: str, names: Sequence[str], n_position: int,
                 n_velocity: int, n_effort: int):
        if isinstance(names, str):
            raise CdrError("name: expected a sequence of str, got a str")
        self.frame_id = frame_id
        try:
            self.names = tuple(names)
        except TypeError:
            raise CdrError(f"name: expected a sequence of str, "
                           f"got {type(names).__name__}") from None
        self.counts = (_check_length(n_position, "n_position"),
                       _check_length(n_velocity, "n_velocity"),
                       _check_length(n_effort, "n_effort"))
        fmt = ["<2s2xiI"]
        fields = 3                                   # representation, sec, nanosec
        off = _HEADER + 8
        consts: list = []

        def pad(size):
            nonlocal off
            gap = -(off - _HEADER) % size
            if gap:
                fmt.append(f"{gap}x")
                off += gap

        def string(raw):
            nonlocal off, fields
            pad(4)
            fmt.append(f"I{len(raw) + 1}s")
            consts.extend((len(raw) + 1, raw + b"\x00"))
            off += 4 + len(raw) + 1
            fields += 2

        string(_text(frame_id, "header.frame_id"))
        pad(4)
        fmt.append("I")
        consts.append(len(self.names))
        off += 4
        fields += 1
        for i, name in enumerate(self.names):
            string(_text(name, f"name[{i}]"))
        self.float_offsets = []                      # absolute offset of each array's data
        self.count_fields = []                       # index of each count in the unpacked
        self.float_fields = []                       # index of each array's first value
        for n in self.counts:
            pad(4)
            fmt.append("I")
            self.count_fields.append(fields)
            off += 4
            fields += 1
            if n:
                pad(8)
                fmt.append(f"{n}d")
            self.float_offsets.append(off)
            self.float_fields.append(fields)
            off += 8 * n
            fields += n
        self.prefix = tuple(consts) + (self.counts[0],)   # fields 3 .. position count
        self.size = off
        self.format = "".join(fmt)


class JointStateTemplate:
    """A ``sensor_msgs/JointState`` of one fixed layout (frame_id, names, array lengths),
    serialized once; :meth:`pack` patches stamp and values in place and returns ``bytes``
    ready for ``Publisher.publish``. Equal to :func:`encode_joint_state` of the same values.
    Not thread safe (one shared buffer)."""

    __slots__ = ("frame_id", "names", "counts", "size", "_buf", "_segments")

    def __init__(self, frame_id: str = "", names: Sequence[str] = (), n_position: int = 0,
                 n_velocity: int = 0, n_effort: int = 0):
        layout = _JointStateLayout(frame_id, names, n_position, n_velocity, n_effort)
        self.frame_id, self.names, self.counts = layout.frame_id, layout.names, layout.counts
        self.size = layout.size
        self._buf = bytearray(encode_joint_state(
            0, 0, frame_id, layout.names, *([0.0] * n for n in layout.counts)))
        assert len(self._buf) == layout.size
        segments = []
        for n, off in zip(layout.counts, layout.float_offsets, strict=True):
            segments.extend((_f64(n) if n else _EMPTY, off))
        self._segments = tuple(segments)

    @property
    def array_offsets(self) -> tuple[int, int, int]:
        """Byte offsets of the position, velocity and effort values in the message (the
        stamp's sec and nanosec sit at 4 and 8), for writers that fill many at once."""
        return self._segments[1], self._segments[3], self._segments[5]

    def pack(self, sec: int, nanosec: int, position: Sequence[float] = (),
             velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
        """The message with this stamp and these values (each array of the template's
        length) as ``bytes``."""
        buf = self._buf
        p_st, p_off, v_st, v_off, e_st, e_off = self._segments
        try:
            _STAMP.pack_into(buf, 4, sec, nanosec)
            p_st.pack_into(buf, p_off, *position)
            v_st.pack_into(buf, v_off, *velocity)
            e_st.pack_into(buf, e_off, *effort)
        except (struct.error, TypeError) as exc:
            raise CdrError(self._reason(sec, nanosec, position, velocity, effort, exc)) from None
        return bytes(buf)

    def _reason(self, sec, nanosec, position, velocity, effort, exc) -> str:
        try:
            _STAMP.pack(sec, nanosec)
        except struct.error:
            return (f"header.stamp: sec must be an int32 and nanosec a uint32, "
                    f"got {sec!r}, {nanosec!r}")
        for what, values, n in zip(("position", "velocity", "effort"),
                                   (position, velocity, effort), self.counts, strict=True):
            try:
                got = len(values)
            except TypeError:
                return f"{what}: expected a sequence of numbers, got {type(values).__name__}"
            if got != n:
                return f"{what}: the template has {n} values, got {got}"
        return f"values: {exc}"


class WrenchStampedTemplate:
    """A ``geometry_msgs/WrenchStamped`` with a fixed frame_id, serialized once; :meth:`pack`
    patches stamp, force and torque in place and returns ``bytes`` ready for
    ``Publisher.publish``. Not thread safe (one shared buffer)."""

    __slots__ = ("frame_id", "size", "_buf", "_off")

    def __init__(self, frame_id: str = ""):
        self.frame_id = frame_id
        head = _encode_wrench_head(0, 0, frame_id)
        self._off = len(head)
        self._buf = head + bytes(_WRENCH.size)
        self.size = len(self._buf)

    @property
    def wrench_offset(self) -> int:
        """Byte offset of force.x; force y, z and torque x, y, z follow, 8 bytes each."""
        return self._off

    def pack(self, sec: int, nanosec: int, fx: float = 0.0, fy: float = 0.0, fz: float = 0.0,
             tx: float = 0.0, ty: float = 0.0, tz: float = 0.0) -> bytes:
        """The message with this stamp, force and torque as ``bytes``."""
        buf = self._buf
        try:
            _STAMP.pack_into(buf, 4, sec, nanosec)
            _WRENCH.pack_into(buf, self._off, fx, fy, fz, tx, ty, tz)
        except struct.error as exc:
            try:
                _STAMP.pack(sec, nanosec)
            except struct.error:
                raise CdrError(f"header.stamp: sec must be an int32 and nanosec a uint32, "
                               f"got {sec!r}, {nanosec!r}") from None
            raise CdrError(f"wrench: {exc}") from None
        return bytes(buf)


# ------------------------------------------------------------------------------- decoding

def _as_bytes(data) -> bytes:
    if isinstance(data, bytes):
        return data
    try:
        return bytes(memoryview(data).cast("B"))
    except TypeError:
        raise CdrError(f"expected a bytes-like buffer, got {type(data).__name__}") from None


def _check_header(data: bytes) -> None:
    if len(data) < _HEADER:
        raise CdrError(f"truncated: {len(data)} bytes, shorter than the 4-byte "
                       f"encapsulation header")
    rep = data[:2]
    if rep != _REPRESENTATION:
        name = _REPRESENTATIONS.get(rep, "unknown")
        raise CdrError(f"encapsulation {rep.hex()} ({name}) is not supported, "
                       f"only 0001 (CDR_LE)")


def _truncated(what: str, need: int, off: int, n: int) -> CdrError:
    return CdrError(f"truncated in {what}: needs {need} bytes at offset {off}, "
                    f"buffer has {n}")


def _read_u32(data: bytes, off: int, n: int, what: str) -> tuple[int, int]:
    off += -off & 3                                  # _HEADER is a multiple of 4
    if off + 4 > n:
        raise _truncated(what, 4, off, n)
    return _U32.unpack_from(data, off)[0], off + 4


def _read_string(data: bytes, off: int, n: int, what: str) -> tuple[str, int]:
    length, off = _read_u32(data, off, n, what)
    if length == 0:
        return "", off
    if length > n - off:
        raise CdrError(f"{what}: string length {length} runs past the end of the buffer "
                       f"({n - off} bytes left)")
    end = off + length - 1
    if data[end] != 0:
        raise CdrError(f"{what}: string without NUL terminator")
    raw = data[off:end]
    if b"\x00" in raw:
        raise CdrError(f"{what}: NUL inside a string")
    try:
        return raw.decode("utf-8"), end + 1
    except UnicodeDecodeError as exc:
        raise CdrError(f"{what}: not valid UTF-8 ({exc.reason} at byte {exc.start})") from None


def _read_f64_seq(data: bytes, off: int, n: int, what: str) -> tuple[tuple, int]:
    count, off = _read_u32(data, off, n, f"{what} count")
    if count == 0:
        return (), off
    off += (_HEADER - off) & 7                       # float64: 8 from the body start
    if count > (n - off) // 8:
        raise CdrError(f"{what}: {count} float64 values need {8 * count} bytes, "
                       f"{max(n - off, 0)} left")
    return _f64(count).unpack_from(data, off), off + 8 * count


def _read_stamp_frame(data: bytes) -> tuple[int, int, str, int]:
    _check_header(data)
    n = len(data)
    if n < _HEADER + 8:
        raise _truncated("header.stamp", 8, _HEADER, n)
    sec, nanosec = _STAMP.unpack_from(data, _HEADER)
    frame_id, off = _read_string(data, _HEADER + 8, n, "header.frame_id")
    return sec, nanosec, frame_id, off


def decode_joint_state(data) -> JointStateData:
    """CDR_LE bytes of a ``sensor_msgs/JointState`` (any layout) -> :class:`JointStateData`;
    :class:`CdrError` for anything that is not one."""
    data = _as_bytes(data)
    n = len(data)
    sec, nanosec, frame_id, off = _read_stamp_frame(data)
    count, off = _read_u32(data, off, n, "name count")
    if count > (n - off) // 4:                       # each string takes 4 bytes at least
        raise CdrError(f"name: {count} strings cannot fit in the {n - off} bytes left")
    names = []
    for i in range(count):
        name, off = _read_string(data, off, n, f"name[{i}]")
        names.append(name)
    position, off = _read_f64_seq(data, off, n, "position")
    velocity, off = _read_f64_seq(data, off, n, "velocity")
    effort, _ = _read_f64_seq(data, off, n, "effort")
    return JointStateData(sec, nanosec, frame_id, tuple(names), position, velocity, effort)


def decode_wrench_stamped(data) -> WrenchStampedData:
    """CDR_LE bytes of a ``geometry_msgs/WrenchStamped`` -> :class:`WrenchStampedData`;
    :class:`CdrError` for anything that is not one."""
    data = _as_bytes(data)
    n = len(data)
    sec, nanosec, frame_id, off = _read_stamp_frame(data)
    off += (_HEADER - off) & 7
    if off + _WRENCH.size > n:
        raise _truncated("wrench", _WRENCH.size, off, n)
    return WrenchStampedData(sec, nanosec, frame_id, *_WRENCH.unpack_from(data, off))


class JointStateDecoder:
    """Decodes ``sensor_msgs/JointState`` with one ``unpack_from`` when the buffer has the
    expected layout (same frame_id, names and array lengths), else with
    :func:`decode_joint_state`: the result is the same either way."""

    __slots__ = ("frame_id", "names", "counts", "_struct", "_prefix", "_fields")

    def __init__(self, frame_id: str = "", names: Sequence[str] = (), n_position: int = 0,
                 n_velocity: int = 0, n_effort: int = 0):
        layout = _JointStateLayout(frame_id, names, n_position, n_velocity, n_effort)
        self.frame_id, self.names, self.counts = layout.frame_id, layout.names, layout.counts
        self._struct = struct.Struct(layout.format)
        assert self._struct.size == layout.size
        self._prefix = layout.prefix
        p, v, e = layout.float_fields
        self._fields = (3 + len(layout.prefix), p, v, e, layout.count_fields[1],
                        layout.count_fields[2], layout.counts[1], layout.counts[2])

    def decode(self, data) -> JointStateData:
        try:
            v = self._struct.unpack_from(data)
        except (struct.error, TypeError):            # shorter than expected, or not bytes
            return decode_joint_state(data)
        end_prefix, p, vel, e, vc, ec, nv, ne = self._fields
        if (v[0] == _REPRESENTATION and v[3:end_prefix] == self._prefix
                and v[vc] == nv and v[ec] == ne):
            return JointStateData(v[1], v[2], self.frame_id, self.names,
                                  v[p:vc], v[vel:ec], v[e:])
        return decode_joint_state(data)


class WrenchStampedDecoder:
    """Decodes ``geometry_msgs/WrenchStamped`` with one ``unpack_from`` when the buffer
    carries the expected frame_id, else with :func:`decode_wrench_stamped`: the result is
    the same either way."""

    __slots__ = ("frame_id", "_struct", "_head")

    def __init__(self, frame_id: str = ""):
        self.frame_id = frame_id
        raw = _text(frame_id, "header.frame_id")
        gap = -(8 + 4 + len(raw) + 1) % 8
        self._struct = struct.Struct(f"<2s2xiII{len(raw) + 1}s{gap}x6d")
        self._head = (_REPRESENTATION, len(raw) + 1, raw + b"\x00")

    def decode(self, data) -> WrenchStampedData:
        try:
            v = self._struct.unpack_from(data)
        except (struct.error, TypeError):
            return decode_wrench_stamped(data)
        if (v[0], v[3], v[4]) == self._head:
            return WrenchStampedData(v[1], v[2], self.frame_id, *v[5:])
        return decode_wrench_stamped(data)
