"""What RViz and robot_state_publisher need from the bridge: the chain's URDF on
/robot_description for a subscriber that joins late (transient local), and /joint_states
with every joint of the URDF and the simulated truth."""
import xml.etree.ElementTree as ET

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from mrr_sim_bridge.bridge_node import DESCRIPTION_QOS
from test.rosutil import domain_for, idle_bridge, ros_context, spin_until


def test_late_subscriber_gets_the_urdf_and_joint_states_carry_the_truth(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(89)))
    with ros_context() as (ctx, ex):
        bridge = idle_bridge(ctx)
        ex.add_node(bridge)
        late = Node("late_viewer", context=ctx)
        try:
            assert spin_until(ex, lambda: bridge.core.k > 200, timeout=30.0)
            urdf, states = [], []
            late.create_subscription(String, "/robot_description",
                                     lambda m: urdf.append(m.data), DESCRIPTION_QOS)
            late.create_subscription(JointState, "/joint_states", states.append, 10)
            ex.add_node(late)
            assert spin_until(ex, lambda: urdf and len(states) >= 3, timeout=20.0)
            robot = ET.fromstring(urdf[0])
            joints = [j.get("name") for j in robot.iter("joint") if j.get("type") != "fixed"]
            assert joints == ["joint0", "joint1", "joint2"]
            assert all(link.find("visual") is not None for link in robot.iter("link")
                       if link.get("name", "").startswith("link"))
            msg = states[-1]
            assert list(msg.name) == joints
            assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 3
            # the truth at the stamped step: braked joints hold their initial positions
            q, qdot, _ = bridge.core.plant.true_state()
            assert list(msg.position) == q and all(v == 0.0 for v in qdot)
        finally:
            late.destroy_node()
            bridge.destroy_node()
