"""A lockstep ROS run equals the offline run of the same scenario.

The sim_bridge node and three real joint_module nodes (parameters generated from the scenario,
as `mrr params` writes them) on one executor, recorded from the modules' residual streams,
against `mrr_sim_bridge.runner.run` of the same file: tracking errors equal within 1e-6 rad,
detection times equal within one control step. With injected message loss (5 % of every
kind) the bridge loses the same messages as the offline runner: the trajectories of the
plant are equal too, and so are the modules' detections.
"""
from pathlib import Path

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from mrr_ftc_nodes.joint_module_node import JointModuleNode
from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.bridge_node import BridgeNode
from mrr_sim_bridge.tools.step_recorder import StepRecorder
from test.rosutil import domain_for, ros_context, spin_until

ROOT = Path(__file__).resolve().parents[2]


def flat_parameters(nested: dict, prefix: str = "") -> list[Parameter]:
    out = []
    for key, value in nested.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out += flat_parameters(value, f"{name}.")
        else:
            out.append(Parameter(name, value=value))
    return out


def test_lockstep_ros_run_equals_the_offline_run(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(8)))
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw["duration"] = 4.0
    raw["events"] = [{"t": 3.0, "module": "m1", "actuator_effectiveness": 0.5}]
    scen = scenario.from_dict(raw)
    offline = runner.run(scen, plots=False)

    with ros_context() as (ctx, ex):
        nodes = [JointModuleNode(name, context=ctx, parameter_overrides=flat_parameters(
            scenario.module_parameters(scen, name))) for name in scen.names]
        probe = Node("recorder", context=ctx)
        recorder = StepRecorder(probe, scen.names)
        bridge = BridgeNode(scenario=scen, context=ctx)
        nodes += [probe, bridge]
        for node in nodes:
            ex.add_node(node)
        try:
            n_steps = offline.recorder.size
            assert spin_until(ex, lambda: len(recorder.rows) >= n_steps
                              and all(len(r) == 3 for r in recorder.rows.values()),
                              timeout=120.0, step=0.05)
        finally:
            for node in nodes:
                node.destroy_node()
    ros = recorder.to_recorder(scen)
    assert ros.size == offline.recorder.size
    for name in scen.names:
        e_ros = ros.series(name, "q") - ros.series(name, "q_d")
        e_off = offline.recorder.series(name, "q") - offline.recorder.series(name, "q_d")
        np.testing.assert_allclose(e_ros, e_off, atol=1e-6, rtol=0)
    det_ros = [t for t, f0, f1 in zip(ros.times[1:], ros.series("m1", "fault")[:-1],
                                     ros.series("m1", "fault")[1:], strict=True)
               if f1 > 0.5 >= f0]
    assert offline.metrics["m1"]["detections_s"], "the offline run must detect the fault"
    assert len(det_ros) == 1
    assert abs(det_ros[0] - offline.metrics["m1"]["detections_s"][0]) <= scen.control_period
    for healthy in ("m2", "m3"):                     # flagged on the faulted module only
        assert not (ros.series(healthy, "fault") > 0.5).any()


def test_lockstep_ros_run_with_message_loss_equals_the_offline_run(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(11)))
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw["duration"] = 3.0
    raw["events"] = [{"t": 2.0, "module": "m1", "actuator_effectiveness": 0.5}]
    raw["message_loss"] = {"encoder": 0.05, "torque": 0.05, "command": 0.05, "seed": 4}
    scen = scenario.from_dict(raw)
    offline = runner.run(scen, plots=False)

    with ros_context() as (ctx, ex):
        modules = [JointModuleNode(name, context=ctx, parameter_overrides=flat_parameters(
            scenario.module_parameters(scen, name))) for name in scen.names]
        bridge = BridgeNode(scenario=scen, context=ctx, record=True)
        nodes = [*modules, bridge]
        for node in nodes:
            ex.add_node(node)
        try:
            assert spin_until(ex, lambda: bridge.summary is not None, timeout=120.0,
                              step=0.05)
            summary = bridge.summary
            detections = {m.module: list(m.core.detector.detections) for m in modules}
        finally:
            for node in nodes:
                node.destroy_node()
    ros = bridge.core.recorder()
    assert ros.size == offline.recorder.size
    for name in scen.names:
        np.testing.assert_allclose(ros.series(name, "q"), offline.recorder.series(name, "q"),
                                   atol=1e-6, rtol=0)
        counters = summary["counters"][name]
        assert counters["measurements_dropped"] > 0 and counters["dropped"] > 0
        assert counters["missed"] == 0
        assert detections[name] == pytest.approx(offline.metrics[name]["detections_s"],
                                                 abs=scen.control_period)
    assert len(detections["m1"]) == 1 and detections["m2"] == detections["m3"] == []
