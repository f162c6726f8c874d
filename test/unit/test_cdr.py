"""The CDR codec (mrr_ftc_nodes/cdr.py) against rclpy.serialization as the oracle.

Bytes are compared with the padding masked: Fast CDR leaves padding bytes uninitialised, and
serialize_message returns a buffer as long as Fast DDS's size estimate, whose tail is
uninitialised too (seen: pointer-like bytes after the message). The padding positions come
from `_padding`, a restatement of the alignment rules independent of the codec. Floats are
compared bit for bit (NaN payloads, including a signalling one, survive rclpy; -0.0).
"""
from __future__ import annotations

import math
import struct
import subprocess
import sys
from pathlib import Path

import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from hypothesis import example, given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from mrr_ftc_nodes import cdr, protocol
from mrr_ftc_nodes.cdr import CdrError, JointStateData, WrenchStampedData
from test.rosutil import domain_for, ros_context, spin_until

ROOT = Path(__file__).resolve().parents[2]
INT32 = (-2**31, 2**31 - 1)

# ------------------------------------------------------------------------------ helpers

_CHARS = st.characters(exclude_characters="\x00", exclude_categories=("Cs",))
names_text = st.text(alphabet=_CHARS, max_size=40)
frame_text = st.one_of(st.text(alphabet=_CHARS, max_size=12),
                       st.text(alphabet=_CHARS, min_size=100, max_size=400))
floats = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
arrays = st.lists(floats, max_size=10).map(tuple)
secs = st.one_of(st.sampled_from(INT32 + (0, -1)), st.integers(*INT32))
nanosecs = st.one_of(st.sampled_from((0, 1, 999_999_999, 2**32 - 1)),
                     st.integers(0, 2**32 - 1))
joint_states = st.builds(JointStateData, secs, nanosecs, frame_text,
                         st.lists(names_text, max_size=8).map(tuple), arrays, arrays, arrays)
wrenches = st.builds(WrenchStampedData, secs, nanosecs, frame_text,
                     floats, floats, floats, floats, floats, floats)


def bits(values) -> tuple[bytes, ...]:
    return tuple(struct.pack("<d", v) for v in values)


def same_js(a: JointStateData, b: JointStateData) -> bool:
    return (a.sec, a.nanosec, a.frame_id, tuple(a.names)) == \
        (b.sec, b.nanosec, b.frame_id, tuple(b.names)) and \
        all(bits(x) == bits(y) for x, y in zip(a[4:], b[4:], strict=True))


def same_ws(a: WrenchStampedData, b: WrenchStampedData) -> bool:
    return a[:3] == b[:3] and bits(a[3:]) == bits(b[3:])


def js_msg(d: JointStateData) -> JointState:
    m = JointState()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = d.sec, d.nanosec, d.frame_id
    m.name, m.position, m.velocity, m.effort = list(d.names), d.position, d.velocity, d.effort
    return m


def js_data(m: JointState) -> JointStateData:
    return JointStateData(m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id,
                          tuple(m.name), tuple(m.position), tuple(m.velocity), tuple(m.effort))


def ws_msg(d: WrenchStampedData) -> WrenchStamped:
    m = WrenchStamped()
    m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = d.sec, d.nanosec, d.frame_id
    f, t = m.wrench.force, m.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = d[3:]
    return m


def ws_data(m: WrenchStamped) -> WrenchStampedData:
    f, t = m.wrench.force, m.wrench.torque
    return WrenchStampedData(m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id,
                             f.x, f.y, f.z, t.x, t.y, t.z)


def _padding(buf: bytes, wrench: bool) -> set[int]:
    """Padding positions of a JointState / WrenchStamped encoding, walked from its lengths:
    alignment counted from byte 4, u32 to 4, float64 to 8, strings and counts u32."""
    pad: set[int] = set()
    off = 12

    def align(size):
        nonlocal off
        while (off - 4) % size:
            pad.add(off)
            off += 1

    def u32():
        nonlocal off
        align(4)
        off += 4
        return struct.unpack_from("<I", buf, off - 4)[0]

    def string():
        nonlocal off
        length = u32()                               # (not `off += u32()`: old off)
        off += length

    string()
    if wrench:
        align(8)
        off += 48
    else:
        for _ in range(u32()):
            string()
        for _ in range(3):
            k = u32()
            if k:
                align(8)
                off += 8 * k
    assert off == len(buf), "the walk must end at the end of the codec's output"
    return pad


def assert_same_bytes(ours: bytes, oracle: bytes, wrench: bool = False) -> None:
    """`ours` is `oracle` at every byte but padding (zero in ours) and oracle's tail."""
    assert ours[:4] == cdr.ENCAPSULATION
    assert len(oracle) >= len(ours)
    pad = _padding(ours, wrench)
    for i, byte in enumerate(ours):
        if i in pad:
            assert byte == 0, f"padding byte {i} not zero"
        else:
            assert byte == oracle[i], f"byte {i}: {byte:#04x} != {oracle[i]:#04x}"


def layout_of(d: JointStateData) -> tuple:
    return d.frame_id, d.names, len(d.position), len(d.velocity), len(d.effort)


def decodes_only_with_cdr_error(data: bytes, *decoders) -> list:
    """Each decoder returns a value or raises CdrError; the values returned."""
    out = []
    for decode in decoders:
        try:
            out.append(decode(data))
        except CdrError as exc:
            assert str(exc)
    return out


EDGE_JS = [
    JointStateData(0, 0),
    JointStateData(INT32[0], 0, "", ("",), (), (), ()),
    JointStateData(INT32[1], 999_999_999, "x" * 300, tuple("abcdefg"), (math.nan,),
                   (math.inf, -math.inf), (-0.0, 5e-324, -1.7976931348623157e308)),
    JointStateData(-1, 2**32 - 1, "ü€😀", ("名前", "", "a" * 40), (1.0,) * 9, (), (2.0,)),
    JointStateData(5, 6, "nan", (), tuple(struct.unpack("<3d", struct.pack(
        "<3Q", 0x7FF0000000000001, 0xFFF8000000000ABC, 0x8000000000000000)))),
]

# ------------------------------------------------------------------------------ JointState


@settings(max_examples=300, deadline=None)
@given(joint_states)
@example(EDGE_JS[0])
@example(EDGE_JS[1])
@example(EDGE_JS[2])
@example(EDGE_JS[3])
@example(EDGE_JS[4])
def test_joint_state_encode_equals_serialize_message_and_reads_back(d):
    ours = cdr.encode_joint_state(*d)
    assert_same_bytes(ours, serialize_message(js_msg(d)))
    assert same_js(js_data(deserialize_message(ours, JointState)), d)


@settings(max_examples=300, deadline=None)
@given(joint_states)
@example(EDGE_JS[2])
@example(EDGE_JS[3])
@example(EDGE_JS[4])
def test_joint_state_decode_reads_serialize_message(d):
    oracle = serialize_message(js_msg(d))            # with its uninitialised tail
    decoded = cdr.decode_joint_state(oracle)
    assert type(decoded) is JointStateData
    assert same_js(decoded, d)
    assert same_js(cdr.JointStateDecoder(*layout_of(d)).decode(oracle), d)
    assert same_js(cdr.decode_joint_state(bytearray(oracle)), d)
    assert same_js(cdr.decode_joint_state(memoryview(oracle)), d)


@settings(max_examples=200, deadline=None)
@given(joint_states, st.one_of(joint_states.map(layout_of),
                               st.tuples(st.just("m1"), st.just(("m1",)), st.integers(0, 2),
                                         st.integers(0, 2), st.integers(0, 2))))
def test_joint_state_fast_decoder_gives_the_general_result(d, layout):
    data = cdr.encode_joint_state(*d)
    assert same_js(cdr.JointStateDecoder(*layout).decode(data), cdr.decode_joint_state(data))
    assert same_js(cdr.JointStateDecoder(*layout_of(d)).decode(data), d)


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_joint_state_template_patched_repeatedly_equals_serialize_message(data):
    frame_id, names = data.draw(frame_text), data.draw(st.lists(names_text, max_size=8))
    counts = data.draw(st.tuples(*[st.integers(0, 9)] * 3))
    template = cdr.JointStateTemplate(frame_id, names, *counts)
    for _ in range(data.draw(st.integers(1, 6))):
        sec, nanosec = data.draw(secs), data.draw(nanosecs)
        values = [data.draw(st.lists(floats, min_size=n, max_size=n)) for n in counts]
        packed = template.pack(sec, nanosec, *values)
        assert type(packed) is bytes and len(packed) == template.size
        d = JointStateData(sec, nanosec, frame_id, tuple(names), *map(tuple, values))
        assert packed == cdr.encode_joint_state(*d)
        assert_same_bytes(packed, serialize_message(js_msg(d)))
        assert same_js(js_data(deserialize_message(packed, JointState)), d)


def test_layout_decoders_take_the_fast_path_for_their_layout(monkeypatch):
    def no_fallback(_data):
        raise AssertionError("fell back to the general decoder")

    layouts = [((1, 1, 0), ((0.5,), (0.25,))), ((0, 0, 1), ((), (), (3.0,))),
               ((8, 0, 0), ((1.0,) * 8,)), ((0, 0, 0), ())]
    payloads = [(cdr.JointStateTemplate("m1", ["m1"], *counts).pack(1, 2, *values),
                 cdr.JointStateDecoder("m1", ["m1"], *counts)) for counts, values in layouts]
    wrench = cdr.WrenchStampedTemplate("m1").pack(1, 2, tz=4.0)
    expected = [cdr.decode_joint_state(p) for p, _ in payloads] + \
        [cdr.decode_wrench_stamped(wrench)]
    monkeypatch.setattr(cdr, "decode_joint_state", no_fallback)
    monkeypatch.setattr(cdr, "decode_wrench_stamped", no_fallback)
    got = [decoder.decode(p) for p, decoder in payloads] + \
        [cdr.WrenchStampedDecoder("m1").decode(wrench)]
    assert got == expected


def test_project_messages_match_the_protocol_builders():
    """The per-step layouts of mrr_ftc_nodes.protocol, as the lead will wire them."""
    enc = cdr.JointStateTemplate("m1", ["m1"], n_position=1, n_velocity=1)
    msg = protocol.encoder_msg("m1", 12.345, 0.5, -0.25)
    stamp = msg.header.stamp
    assert_same_bytes(enc.pack(stamp.sec, stamp.nanosec, (0.5,), (-0.25,)),
                      serialize_message(msg))
    cmd = cdr.JointStateTemplate("m1", ["m1"], n_effort=1)
    assert_same_bytes(cmd.pack(stamp.sec, stamp.nanosec, effort=(1.5,)),
                      serialize_message(protocol.command_msg("m1", stamp, 1.5)))
    values = {k: float(i) - 3.5 for i, k in enumerate(protocol.RESIDUAL_FIELDS)}
    res = cdr.JointStateTemplate("m1", protocol.RESIDUAL_FIELDS,
                                 n_position=len(protocol.RESIDUAL_FIELDS))
    res_bytes = res.pack(stamp.sec, stamp.nanosec, list(values.values()))
    assert_same_bytes(res_bytes, serialize_message(protocol.residual_msg("m1", stamp, **values)))
    decoded = cdr.JointStateDecoder("m1", protocol.RESIDUAL_FIELDS,
                                    len(protocol.RESIDUAL_FIELDS)).decode(res_bytes)
    assert dict(zip(decoded.names, decoded.position, strict=True)) == values
    torque = cdr.WrenchStampedTemplate("m1")
    assert_same_bytes(torque.pack(stamp.sec, stamp.nanosec, tz=2.5),
                      serialize_message(protocol.torque_msg("m1", 12.345, 2.5)), wrench=True)
    assert len(enc.pack(0, 0, (0.0,), (0.0,))) == 64


# ------------------------------------------------------------------------------ WrenchStamped


@settings(max_examples=200, deadline=None)
@given(wrenches)
@example(WrenchStampedData(INT32[0], 0, "", math.nan, -math.nan, math.inf, -math.inf,
                           -0.0, 5e-324))
@example(WrenchStampedData(INT32[1], 999_999_999, "é" * 200, *(1.7976931348623157e308,) * 6))
def test_wrench_encode_template_decode_against_rclpy(d):
    oracle = serialize_message(ws_msg(d))
    ours = cdr.encode_wrench_stamped(*d)
    assert_same_bytes(ours, oracle, wrench=True)
    template = cdr.WrenchStampedTemplate(d.frame_id)
    template.pack(1, 2, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)           # patched before
    assert template.pack(*d[:2], *d[3:]) == ours
    assert same_ws(ws_data(deserialize_message(ours, WrenchStamped)), d)
    assert same_ws(cdr.decode_wrench_stamped(oracle), d)
    assert same_ws(cdr.WrenchStampedDecoder(d.frame_id).decode(oracle), d)
    assert same_ws(cdr.WrenchStampedDecoder("other").decode(oracle), d)


# ------------------------------------------------------------------------------ malformed


def _all_decoders(d: JointStateData):
    return (cdr.decode_joint_state, cdr.JointStateDecoder(*layout_of(d)).decode,
            cdr.JointStateDecoder("m1", ["m1"], 1, 1).decode)


@settings(max_examples=40, deadline=None)
@given(joint_states)
@example(EDGE_JS[3])
def test_joint_state_every_truncation_raises_cdr_error(d):
    data = cdr.encode_joint_state(*d)
    decoders = _all_decoders(d)
    for cut in range(len(data)):
        for decode in decoders:
            with pytest.raises(CdrError):
                decode(data[:cut])


@settings(max_examples=40, deadline=None)
@given(wrenches)
def test_wrench_every_truncation_raises_cdr_error(d):
    data = cdr.encode_wrench_stamped(*d)
    for cut in range(len(data)):
        for decode in (cdr.decode_wrench_stamped, cdr.WrenchStampedDecoder(d.frame_id).decode):
            with pytest.raises(CdrError):
                decode(data[:cut])


@settings(max_examples=300, deadline=None)
@given(joint_states, st.data())
def test_joint_state_corruption_raises_cdr_error_or_agrees_with_rclpy(d, data):
    buf = bytearray(cdr.encode_joint_state(*d))
    for _ in range(data.draw(st.integers(1, 4))):
        i = data.draw(st.integers(0, len(buf) - 1))
        buf[i] = data.draw(st.integers(0, 255))
    if data.draw(st.booleans()):                     # a length or count: absurd values
        fields = [i for i in range(8, len(buf) - 3, 4)]
        i = data.draw(st.sampled_from(fields))
        buf[i:i + 4] = struct.pack("<I", data.draw(st.sampled_from(
            (0, 1, 2**31, 2**32 - 1, len(buf), len(buf) // 4, len(buf) // 8))))
    corrupt = bytes(buf)
    results = decodes_only_with_cdr_error(corrupt, *_all_decoders(d))
    assert len(results) in (0, 3), "fast decoders must agree with the general one"
    if results:
        assert all(same_js(r, results[0]) for r in results)
        # accepted by the codec: well formed, so rclpy (safe on such input) reads the same
        assert same_js(js_data(deserialize_message(corrupt, JointState)), results[0])


@settings(max_examples=200, deadline=None)
@given(wrenches, st.lists(st.tuples(st.integers(0, 200), st.integers(0, 255)), max_size=4))
def test_wrench_corruption_raises_cdr_error_or_agrees_with_rclpy(d, edits):
    buf = bytearray(cdr.encode_wrench_stamped(*d))
    for i, byte in edits:
        buf[i % len(buf)] = byte
    corrupt = bytes(buf)
    results = decodes_only_with_cdr_error(corrupt, cdr.decode_wrench_stamped,
                                          cdr.WrenchStampedDecoder(d.frame_id).decode)
    assert len(results) in (0, 2)
    if results:
        assert same_ws(results[0], results[1])
        assert same_ws(ws_data(deserialize_message(corrupt, WrenchStamped)), results[0])


def _js_body(frame: bytes, tail: bytes = struct.pack("<4I", 0, 0, 0, 0)) -> bytes:
    return cdr.ENCAPSULATION + struct.pack("<iI", 1, 2) + frame + tail


@pytest.mark.parametrize("data, reason", [
    (b"", "shorter than the 4-byte encapsulation header"),
    (b"\x00\x01\x00", "shorter than the 4-byte encapsulation header"),
    (b"\x00\x00\x00\x00" + bytes(40), "CDR_BE"),
    (b"\x00\x07\x00\x00" + bytes(40), "CDR2_LE"),
    (b"\x12\x34\x00\x00" + bytes(40), "unknown"),
    (cdr.ENCAPSULATION + bytes(7), "header.stamp"),
    (cdr.ENCAPSULATION + struct.pack("<iI", 1, 2), "header.frame_id"),
    (_js_body(struct.pack("<I", 2) + b"ab\x00\x00"), "without NUL terminator"),
    (_js_body(struct.pack("<I", 3) + b"a\x00\x00\x00"), "NUL inside"),
    (_js_body(struct.pack("<I", 3) + b"\xff\xfe\x00\x00"), "not valid UTF-8"),
    (_js_body(struct.pack("<I", 2**32 - 1) + b"ab\x00\x00"), "runs past the end"),
    (_js_body(struct.pack("<I", 1) + b"\x00\x00\x00\x00",
              struct.pack("<I", 2**32 - 1) + bytes(12)), "strings cannot fit"),
    (_js_body(struct.pack("<I", 1) + b"\x00\x00\x00\x00",
              struct.pack("<II", 0, 2**32 - 1) + bytes(8)), "position: 4294967295 float64"),
    (_js_body(struct.pack("<I", 1) + b"\x00\x00\x00\x00",
              struct.pack("<III", 0, 0, 1) + bytes(4)), "velocity: 1 float64"),
    (_js_body(struct.pack("<I", 1) + b"\x00\x00\x00\x00", struct.pack("<III", 0, 0, 0)),
     "effort count"),
])
def test_malformed_joint_state_reasons(data, reason):
    for decode in (cdr.decode_joint_state, cdr.JointStateDecoder("", (), 0, 0, 0).decode):
        with pytest.raises(CdrError, match=reason):
            decode(data)


@pytest.mark.parametrize("data", [None, "abc", 5, [0, 1, 0, 0]])
def test_non_buffers_raise_cdr_error(data):
    for decode in (cdr.decode_joint_state, cdr.JointStateDecoder().decode,
                   cdr.decode_wrench_stamped, cdr.WrenchStampedDecoder().decode):
        with pytest.raises(CdrError, match="bytes-like"):
            decode(data)


def test_leniencies_shared_with_rclpy():
    """Trailing bytes, option bytes, padding content and a zero string length are read as
    rclpy reads them."""
    d = EDGE_JS[3]
    data = bytearray(cdr.encode_joint_state(*d))
    data[2:4] = b"\x00\x03"                           # options: "3 bytes of padding"
    for i in _padding(bytes(data), wrench=False):
        data[i] = 0xA5
    data += b"\xde\xad\xbe\xef\x55\x7f"
    for raw in (bytes(data), bytes(cdr.encode_joint_state(*d)) + bytes(64)):
        assert same_js(cdr.decode_joint_state(raw), d)
        assert same_js(js_data(deserialize_message(raw, JointState)), d)
    zero = _js_body(struct.pack("<I", 0))
    assert cdr.decode_joint_state(zero) == JointStateData(1, 2)
    assert js_data(deserialize_message(zero, JointState)) == JointStateData(1, 2)


def test_encoding_refuses_what_cdr_cannot_carry():
    bad = [
        lambda: cdr.encode_joint_state(2**31, 0),
        lambda: cdr.encode_joint_state(0, -1),
        lambda: cdr.encode_joint_state(0, 2**32),
        lambda: cdr.encode_joint_state(0.5, 0),
        lambda: cdr.encode_joint_state(0, 0, "a\x00b"),
        lambda: cdr.encode_joint_state(0, 0, "", ["ok", "\ud800"]),
        lambda: cdr.encode_joint_state(0, 0, "", "m1"),
        lambda: cdr.encode_joint_state(0, 0, "", 5),
        lambda: cdr.encode_joint_state(0, 0, "", [b"m1"]),
        lambda: cdr.encode_joint_state(0, 0, "", [], ["x"]),
        lambda: cdr.encode_joint_state(0, 0, "", [], 1.0),
        lambda: cdr.encode_wrench_stamped(0, 0, "", "x"),
        lambda: cdr.encode_wrench_stamped(-2**31 - 1, 0),
        lambda: cdr.JointStateTemplate("m1", ["m1"], -1),
        lambda: cdr.JointStateTemplate("m1", "m1", 1),
        lambda: cdr.JointStateTemplate("m1", ["m1"], 1).pack(0, 0, (1.0, 2.0)),
        lambda: cdr.JointStateTemplate("m1", ["m1"], 1).pack(0, 0, ()),
        lambda: cdr.JointStateTemplate("m1", ["m1"], 1).pack(0, 0, (1.0,), (2.0,)),
        lambda: cdr.JointStateTemplate("m1", ["m1"], 1).pack(0, 0, 1.0),
        lambda: cdr.JointStateTemplate("m1", ["m1"], 1).pack(0, 0, ("x",)),
        lambda: cdr.JointStateTemplate("m1", ["m1"], 1).pack(2**31, 0, (1.0,)),
        lambda: cdr.WrenchStampedTemplate("m1").pack(0, -1),
        lambda: cdr.WrenchStampedTemplate("m1").pack(0, 0, tz="x"),
    ]
    for i, fn in enumerate(bad):
        with pytest.raises(CdrError):
            fn()
            pytest.fail(f"case {i} encoded")
    tpl = cdr.JointStateTemplate("m1", ["m1"], 1)
    with pytest.raises(CdrError, match="the template has 1 values, got 2"):
        tpl.pack(0, 0, (1.0, 2.0))
    assert tpl.pack(3, 4, (1.0,)) == cdr.encode_joint_state(3, 4, "m1", ["m1"], [1.0])


def test_module_is_ros_free():
    code = ("import sys, mrr_ftc_nodes.cdr; "
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'sensor_msgs', 'geometry_msgs', 'builtin_interfaces', 'numpy')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=60)


# ------------------------------------------------------------------------------ over DDS


def _take_raw(sub):
    with sub.handle:
        return sub.handle.take_message(sub.msg_type, True)


@pytest.mark.parametrize("kind, offset", [("joint_state", 60), ("wrench", 61)])
def test_template_bytes_over_dds_and_raw_take(monkeypatch, kind, offset):
    """publish(template bytes) reaches an ordinary subscriber as a normal message; a raw take
    returns the payload, which the codec decodes, for the template and for a message object."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(offset)))
    if kind == "joint_state":
        msg_type, topic = JointState, "cdr_joint_state"
        payload = cdr.JointStateTemplate("m1", ["m1"], 1, 1).pack(7, 999_999_999, (0.5,),
                                                                  (math.nan,))
        obj = protocol.encoder_msg("m2", 1.25, -3.0, 4.0)
        expected = [JointStateData(7, 999_999_999, "m1", ("m1",), (0.5,), (math.nan,)),
                    js_data(obj)]
        decode, as_data, same = cdr.JointStateDecoder("m1", ["m1"], 1, 1).decode, js_data, \
            same_js
    else:
        msg_type, topic = WrenchStamped, "cdr_wrench"
        payload = cdr.WrenchStampedTemplate("m1").pack(-7, 5, 1.0, 2.0, 3.0, 4.0, 5.0, -6.5)
        obj = protocol.torque_msg("m2", 2.5, 0.125)
        expected = [WrenchStampedData(-7, 5, "m1", 1.0, 2.0, 3.0, 4.0, 5.0, -6.5),
                    ws_data(obj)]
        decode, as_data, same = cdr.WrenchStampedDecoder("m1").decode, ws_data, same_ws
    with ros_context() as (ctx, ex):
        node = rclpy.create_node("cdr_probe", context=ctx)
        raw_node = rclpy.create_node("cdr_raw_probe", context=ctx)   # not spun: taken by hand
        ex.add_node(node)
        try:
            pub = node.create_publisher(msg_type, topic, protocol.STREAM_QOS)
            typed = []
            sub = node.create_subscription(msg_type, topic, typed.append, protocol.STREAM_QOS)
            raw_sub = raw_node.create_subscription(msg_type, topic, lambda _msg: None,
                                                   protocol.STREAM_QOS, raw=True)
            assert spin_until(ex, lambda: pub.get_subscription_count() == 2
                              and sub.get_publisher_count() == 1
                              and raw_sub.get_publisher_count() == 1)
            with pytest.raises(TypeError):
                pub.publish(bytearray(payload))
            with pytest.raises(TypeError):
                pub.publish(memoryview(payload))
            pub.publish(payload)
            pub.publish(obj)
            raws = []

            def received():
                while (taken := _take_raw(raw_sub)) is not None:
                    raws.append(taken)
                return len(typed) >= 2 and len(raws) >= 2

            assert spin_until(ex, received)
            assert len(typed) == 2 and len(raws) == 2
            assert all(type(m) is msg_type for m in typed)
            for got, want in zip(typed, expected, strict=True):
                assert same(as_data(got), want)
            assert all(type(r[0]) is bytes and "source_timestamp" in r[1] for r in raws)
            assert raws[0][0] == payload                 # the bytes travel unchanged
            for (raw, _info), want in zip(raws, expected, strict=True):
                assert same(decode(raw), want)
        finally:
            raw_node.destroy_node()
            node.destroy_node()


@given(st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
def test_clock_encode_reads_back_as_rosgraph_clock(sec, nanosec):
    msg = deserialize_message(cdr.encode_clock(sec, nanosec), Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (sec, nanosec)
    assert cdr.encode_clock(sec, nanosec)[4:] == serialize_message(msg)[4:12]
