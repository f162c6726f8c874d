"""Codec speed: the per-step messages through mrr_ftc_nodes.cdr against rclpy, in one run.

    .venv/bin/python bench/bench_codec.py [--number N] [--repeat R] [--no-publish]

Per message (encoder, command and residual JointState, torque WrenchStamped), microseconds
per operation, best of R repeats of N calls, and the ratio rclpy / codec of the same run:
- encode: template ``pack`` -> publish-ready ``bytes`` (stamp from a time where the node
  would compute it) against building the message with ``mrr_ftc_nodes.protocol`` +
  ``serialize_message``; the general ``encode_*`` for reference;
- decode: the layout decoder and the general decoder against ``deserialize_message``;
- publish (no subscriber matched, private context): ``Publisher.publish(template bytes)``
  against ``publish(message built)``, the whole per-message send cost in this process.
Figures, not assertions.
"""
from __future__ import annotations

import argparse
import os
import timeit

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

from mrr_ftc_nodes import cdr, protocol
from mrr_ftc_nodes.core import timebase
from mrr_ftc_nodes.share import configure_dds

MODULE = "m1"
T, Q, QDOT, TAU = 12.345, 0.5, -0.25, 1.5


def _stamp(t: float) -> tuple[int, int]:
    return divmod(timebase.to_ns(t), timebase.NS_PER_S)


def cases():
    """name -> (template op, general encode op, rclpy build+serialize op, payload, msg type,
    layout decoder, general decoder, message builder)."""
    stamp = protocol.to_stamp(T)
    sec, nanosec = stamp.sec, stamp.nanosec
    res_values = {k: 0.1 * i for i, k in enumerate(protocol.RESIDUAL_FIELDS)}
    res_list = list(res_values.values())
    n_res = len(protocol.RESIDUAL_FIELDS)

    enc = cdr.JointStateTemplate(MODULE, [MODULE], n_position=1, n_velocity=1)
    cmd = cdr.JointStateTemplate(MODULE, [MODULE], n_effort=1)
    res = cdr.JointStateTemplate(MODULE, protocol.RESIDUAL_FIELDS, n_position=n_res)
    tor = cdr.WrenchStampedTemplate(MODULE)

    def enc_pack():
        s, ns = _stamp(T)
        return enc.pack(s, ns, (Q,), (QDOT,))

    def tor_pack():
        s, ns = _stamp(T)
        return tor.pack(s, ns, tz=TAU)

    out = {
        "encoder JointState (q, qdot)": (
            enc_pack,
            lambda: cdr.encode_joint_state(*_stamp(T), MODULE, (MODULE,), (Q,), (QDOT,)),
            lambda: serialize_message(protocol.encoder_msg(MODULE, T, Q, QDOT)),
            JointState, cdr.JointStateDecoder(MODULE, [MODULE], 1, 1).decode,
            cdr.decode_joint_state, lambda: protocol.encoder_msg(MODULE, T, Q, QDOT)),
        "command JointState (tau_c)": (
            lambda: cmd.pack(sec, nanosec, effort=(TAU,)),
            lambda: cdr.encode_joint_state(sec, nanosec, MODULE, (MODULE,), (), (), (TAU,)),
            lambda: serialize_message(protocol.command_msg(MODULE, stamp, TAU)),
            JointState, cdr.JointStateDecoder(MODULE, [MODULE], 0, 0, 1).decode,
            cdr.decode_joint_state, lambda: protocol.command_msg(MODULE, stamp, TAU)),
        f"residual JointState ({n_res} values)": (
            lambda: res.pack(sec, nanosec, res_list),
            lambda: cdr.encode_joint_state(sec, nanosec, MODULE, protocol.RESIDUAL_FIELDS,
                                           res_list),
            lambda: serialize_message(protocol.residual_msg(MODULE, stamp, **res_values)),
            JointState, cdr.JointStateDecoder(MODULE, protocol.RESIDUAL_FIELDS, n_res).decode,
            cdr.decode_joint_state, lambda: protocol.residual_msg(MODULE, stamp, **res_values)),
        "torque WrenchStamped (tau_s)": (
            tor_pack,
            lambda: cdr.encode_wrench_stamped(*_stamp(T), MODULE, tz=TAU),
            lambda: serialize_message(protocol.torque_msg(MODULE, T, TAU)),
            WrenchStamped, cdr.WrenchStampedDecoder(MODULE).decode,
            cdr.decode_wrench_stamped, lambda: protocol.torque_msg(MODULE, T, TAU)),
    }
    return out


def us_per_op(fn, number: int, repeat: int) -> float:
    return 1e6 * min(timeit.Timer(fn).repeat(repeat=repeat, number=number)) / number


def publish_costs(table, number, repeat):
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 90))
    configure_dds()
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    out = {}
    try:
        node = rclpy.create_node("bench_codec", context=context)
        for i, (name, (pack, _, _, msg_type, *_rest, build)) in enumerate(table.items()):
            pub = node.create_publisher(msg_type, f"bench_codec_{i}", protocol.STREAM_QOS)
            out[name] = (us_per_op(lambda pub=pub, pack=pack: pub.publish(pack()),
                                   number, repeat),
                         us_per_op(lambda pub=pub, build=build: pub.publish(build()),
                                   number, repeat))
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--number", type=int, default=20000, help="calls per repeat")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-publish", action="store_true", help="skip the rclpy publish part")
    args = parser.parse_args()
    n, r = args.number, args.repeat
    table = cases()
    print(f"us per operation, best of {r} x {n} calls; ratio = rclpy / codec (same run)")
    print(f"{'message':34} {'template':>9} {'general':>8} {'rclpy':>8} {'ratio':>6}"
          f"   encode: template pack -> bytes, general encode_*, build + serialize_message")
    payloads = {}
    for name, (pack, general, stock, *_rest) in table.items():
        payloads[name] = pack()
        t_pack, t_gen, t_stock = (us_per_op(f, n, r) for f in (pack, general, stock))
        print(f"{name:34} {t_pack:9.2f} {t_gen:8.2f} {t_stock:8.2f} {t_stock / t_pack:6.1f}")
    print(f"{'message':34} {'layout':>9} {'general':>8} {'rclpy':>8} {'ratio':>6}"
          f"   decode: layout decoder, general decode_*, deserialize_message")
    for name, (_, _, _, msg_type, fast, general, _build) in table.items():
        data = payloads[name]
        t_fast = us_per_op(lambda fast=fast, data=data: fast(data), n, r)
        t_gen = us_per_op(lambda general=general, data=data: general(data), n, r)
        t_stock = us_per_op(lambda t=msg_type, data=data: deserialize_message(data, t), n, r)
        print(f"{name:34} {t_fast:9.2f} {t_gen:8.2f} {t_stock:8.2f} {t_stock / t_fast:6.1f}")
    if args.no_publish:
        return
    print(f"{'message':34} {'bytes':>9} {'':>8} {'message':>8} {'ratio':>6}"
          f"   publish, no subscriber: publish(template pack()), publish(build message)")
    for name, (t_raw, t_msg) in publish_costs(table, max(n // 4, 1000), r).items():
        print(f"{name:34} {t_raw:9.2f} {'':>8} {t_msg:8.2f} {t_msg / t_raw:6.1f}")


if __name__ == "__main__":
    main()
