"""`mrr topic echo` on a latched fault topic: the current flag at once, as YAML preceded by a
'# received' wall-clock stamp."""
import io
import re

import rclpy
from rclpy.node import Node
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_sim_bridge.tools import ros_graph
from test.rosutil import domain_for


def test_echo_prints_a_received_stamp_before_each_message(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(85)))
    rclpy.init()
    try:
        source, reader = Node("fault_source"), Node("echo_reader")
        source.create_publisher(Bool, "/mrr/m1/fault", protocol.LATCHED_QOS).publish(
            Bool(data=True))
        out = io.StringIO()
        assert ros_graph.echo(reader, "/mrr/m1/fault", count=1, wait=10.0, out=out) == 1
        assert re.fullmatch(r"# received \d\d:\d\d:\d\d\.\d{3}\ndata: true\n---\n",
                            out.getvalue()), out.getvalue()
        source.destroy_node()
        reader.destroy_node()
    finally:
        rclpy.try_shutdown()
