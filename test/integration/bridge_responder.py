"""Stand-in module node for the bridge tests: a JointModuleCore behind the module topics.

For each encoder + torque pair with the same stamp it runs ``core.step`` (t from the stamp,
as a module node does) and publishes the command with that stamp. In-process:
``Responder(name, core, context=ctx)``; as a process:

    python bridge_responder.py SCENARIO.yaml MODULE
"""
from __future__ import annotations

import sys
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core.module import JointModuleCore
from mrr_sim_bridge import runner, scenario


class Responder(Node):
    """Answers every (encoder, torque) pair of module ``name`` with ``core``'s command."""

    def __init__(self, name: str, core: JointModuleCore, **kwargs):
        super().__init__("responder", namespace=protocol.namespace(name), **kwargs)
        self.module = name
        self.core = core
        self.answered = 0
        self.log_gaps = False            # stderr line when samples stop for > 0.1 s
        self._last_rx: float | None = None
        self._pending: dict[int, list] = {}
        self._pub = self.create_publisher(JointState, protocol.COMMAND, protocol.COMMAND_QOS)
        self.create_timer(protocol.LIVELINESS_ASSERT_S, self._pub.assert_liveliness,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_subscription(JointState, protocol.ENCODER, self._on_encoder,
                                 protocol.STREAM_QOS)
        self.create_subscription(WrenchStamped, protocol.TORQUE, self._on_torque,
                                 protocol.STREAM_QOS)

    def _on_encoder(self, msg: JointState) -> None:
        self._collect(protocol.stamp_key(msg.header.stamp), 0, msg)

    def _on_torque(self, msg: WrenchStamped) -> None:
        self._collect(protocol.stamp_key(msg.header.stamp), 1, msg)

    def _collect(self, key: int, slot: int, msg) -> None:
        entry = self._pending.setdefault(key, [None, None])
        entry[slot] = msg
        if entry[0] is None or entry[1] is None:
            return
        del self._pending[key]
        for old in [k for k in self._pending if k < key]:   # a half pair that never completes
            del self._pending[old]
        enc, torque = entry
        stamp = enc.header.stamp
        out = self.core.step(protocol.from_stamp(stamp), enc.position[0], enc.velocity[0],
                             torque.wrench.torque.z)
        self._pub.publish(protocol.command_msg(self.module, stamp, out.tau_c))
        self.answered += 1
        now = time.monotonic()
        if self.log_gaps and self._last_rx is not None and now - self._last_rx > 0.1:
            print(f"{now:.3f} {self.module}: no sample for {now - self._last_rx:.3f} s before "
                  f"t = {protocol.from_stamp(stamp):.3f} s", file=sys.stderr, flush=True)
        self._last_rx = now


def main(argv: list[str]) -> int:
    path, module = argv[1], argv[2]
    scen = scenario.load(path)
    core = runner.build_cores(scen)[scen.names.index(module)]
    rclpy.init(args=argv)
    node = None
    try:
        node = Responder(module, core)
        node.log_gaps = True
        print(f"{time.monotonic():.3f} {module}: up", file=sys.stderr, flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
