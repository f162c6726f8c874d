"""The params-file section rule of params_files agrees with rcl's own: for each key, the node
gets the file's override from rcl exactly when `applies` says the section is for it."""
import pytest
from rclpy.node import Node

from mrr_ftc_nodes import params_files
from test.rosutil import ros_context

NODE = "/mrr/m1/joint_module"


@pytest.mark.parametrize("key", ["/**", "/mrr/*/joint_module", NODE, "mrr/m1/joint_module",
                                 "/mrr/m2/joint_module", "/**/joint_module", "/mrr/**",
                                 "/*/joint_module", "/mrr/m1/*", "/mrr/m1"])
def test_section_rule_matches_rcl(key, tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(f"{key}:\n  ros__parameters:\n    use_sim_time: true\n")
    assert params_files.sections(path) == [key]
    with ros_context(["--ros-args", "--params-file", str(path)]) as (ctx, _):
        node = Node("joint_module", namespace="/mrr/m1", context=ctx)
        try:
            by_rcl = "use_sim_time" in node._parameter_overrides
        finally:
            node.destroy_node()
    assert params_files.applies(key, NODE) == by_rcl
