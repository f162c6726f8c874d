"""A bridge restarted under a running module: the module goes safe (stale, zero command)
while the bridge is away and resumes without a manual step when a new bridge starts its
clock again at t = 0 (new time base, estimates kept), without a false fault."""
from pathlib import Path

from rclpy.parameter import Parameter

from mrr_ftc_nodes.joint_module_node import JointModuleNode
from mrr_sim_bridge import scenario
from mrr_sim_bridge.bridge_node import BridgeNode
from test.integration.test_lockstep_determinism import flat_parameters
from test.rosutil import domain_for, ros_context, spin_until

ROOT = Path(__file__).resolve().parents[2]


def test_module_goes_safe_and_resumes_under_a_restarted_bridge(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(10)))
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec6.yaml")
    raw.update(duration=30.0, events=[])
    scen = scenario.from_dict(raw)
    params = flat_parameters(scenario.module_parameters(scen, "m1"))
    with ros_context() as (ctx, ex):
        module = JointModuleNode("m1", context=ctx, parameter_overrides=[
            *params, Parameter("input.timeout", value=0.3)])
        ex.add_node(module)
        first = BridgeNode(scenario=scen, context=ctx)
        ex.add_node(first)
        second = None
        try:
            assert spin_until(ex, lambda: first.core.k > 1500, timeout=30.0)
            t_before = module.core.last_time
            ex.remove_node(first)
            first.destroy_node()
            assert spin_until(ex, lambda: module.stale, timeout=5.0)      # safe while away
            second = BridgeNode(scenario=scen, context=ctx)
            ex.add_node(second)
            assert spin_until(ex, lambda: second.core.counters["m1"].accepted > 700,
                              timeout=30.0)
            assert not module.stale
            assert module.core.last_time < t_before                       # new time base
            assert module.rejected == 0
            assert not module.core.detector.fault
            assert abs(module._last.q_e) < 5e-3
        finally:
            if second is not None:
                second.destroy_node()
            module.destroy_node()
