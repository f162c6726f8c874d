"""The bridge node in one process with stand-in module nodes: lockstep equals runner.run step
for step, realtime keeps its rate, declared parameters follow the schema, run-time faults."""
from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core.latency import PACER_SLICE_S, LatencyConfig
from mrr_ftc_nodes.core.timebase import to_ns as stamp_key_of
from mrr_sim_bridge import report, runner, scenario
from mrr_sim_bridge.bridge_node import BridgeNode
from mrr_sim_bridge.bridge_params import PARAMETERS, runtime_parameters
from mrr_sim_bridge.bridge_records import Phase
from test.integration.bridge_responder import Responder
from test.rosutil import domain_for, ros_context, spin_until

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config/scenarios/paper_sec5.yaml"


def short_scenario(duration: float, **changes) -> scenario.Scenario:
    raw = scenario.load_raw(SCENARIO)
    raw["duration"] = duration
    raw.update(changes)
    return scenario.from_dict(raw)


class Ros:
    """Nodes on one executor of a private context; destroyed on exit."""

    def __init__(self, context, executor):
        self.context, self.executor, self.nodes = context, executor, []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate, timeout):
        return spin_until(self.executor, predicate, timeout=timeout, step=0.05)


@contextlib.contextmanager
def running(monkeypatch, domain: int):
    """A private context on ROS domain ``domain`` (one per test, 60-79)."""
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    with ros_context() as (context, executor):
        ros = Ros(context, executor)
        try:
            yield ros
        finally:
            for node in ros.nodes:
                executor.remove_node(node)
                node.destroy_node()


def add_bridge_and_responders(ros, scen, *, record=True, **params):
    overrides = [Parameter(k, value=v) for k, v in {"start_timeout": 10.0, **params}.items()]
    bridge = ros.add(BridgeNode(scenario=scen, record=record, context=ros.context,
                                parameter_overrides=overrides))
    for name, core in zip(scen.names, runner.build_cores(scen), strict=True):
        ros.add(Responder(name, core, context=ros.context))
    return bridge


def test_lockstep_reproduces_runner_step_for_step(monkeypatch):
    with running(monkeypatch, domain_for(1)) as ros:
        lockstep_reproduces_runner(ros)


def lockstep_reproduces_runner(ros):
    scen = short_scenario(2.0, events=[{"t": 1.0, "module": "m3",
                                        "actuator_effectiveness": 0.3}])
    bridge = add_bridge_and_responders(ros, scen)
    assert ros.spin_until(lambda: bridge.done, timeout=20.0), bridge.core.summary()
    print(f"in-process lockstep, 3 responders: {bridge.summary['steps_per_s']:.0f} steps/s")
    reference = runner.run(scen, plots=False).recorder
    q = np.asarray(bridge.core.history["q"])
    tau_c = np.asarray(bridge.core.history["tau_c"])
    assert q.shape == (reference.size, 3)
    for i, name in enumerate(scen.names):
        np.testing.assert_allclose(q[:, i], reference.series(name, "q"), rtol=0, atol=1e-9)
        np.testing.assert_allclose(tau_c[:, i], reference.series(name, "tau_c"), rtol=0,
                                   atol=1e-9)
    summary = bridge.summary
    assert summary["steps"] == reference.size == 2001
    for name in scen.names:
        assert summary["counters"][name] == {"accepted": 2001, "late": 0, "wrong_stamp": 0,
                                             "invalid": 0, "missed": 0, "duplicate": 0,
                                             "unexpected": 0, "dropped": 0,
                                             "measurements_dropped": 0}
    assert [r["kind"] for r in summary["reconfigurations"]] == ["live"] * 3
    assert bridge.core.k_true["m3"] == 0.3
    # the bridge's own record gives the same tracking metrics as the offline run
    metrics = report.compute_metrics(bridge.core.recorder(), onsets={}, thresholds={
        n: 1.0 for n in scen.names}, duration=scen.duration, control_rate=scen.control_rate,
        wall_time=1.0)
    offline = runner.run(scen, plots=False).metrics
    for name in scen.names:
        assert metrics[name]["rms_tracking_error_rad"] == pytest.approx(
            offline[name]["rms_tracking_error_rad"], abs=1e-12)


def test_declared_parameters_follow_the_schema_and_faults_apply_at_the_next_step(monkeypatch):
    with running(monkeypatch, domain_for(4)) as ros:
        parameters_and_faults(ros)


def parameters_and_faults(ros):
    scen = short_scenario(60.0)
    bridge = add_bridge_and_responders(ros, scen, record=False)
    declared = set(bridge._parameters) - {"use_sim_time", "start_type_description_service"}
    assert declared == {s.name for s in PARAMETERS} | {s.name for s in runtime_parameters(scen)}
    for spec in PARAMETERS:
        d = bridge.describe_parameter(spec.name)
        assert d.read_only == spec.read_only and d.description == spec.description
        if spec.low is not None:
            ranged = d.integer_range or d.floating_point_range       # int or float setting
            assert (ranged[0].from_value, ranged[0].to_value) == (spec.low, spec.high)
    assert bridge.get_parameter("wait_for_modules").value == list(scen.names)
    assert ros.spin_until(lambda: bridge.core.k > 100, timeout=10.0)
    # as `mrr fault m1 0.5` does it: the SetParameters service of /mrr/sim_bridge
    client_node = ros.add(rclpy.create_node("cli", context=ros.context))
    client = client_node.create_client(SetParameters, "/mrr/sim_bridge/set_parameters")
    assert ros.spin_until(client.service_is_ready, timeout=5.0)

    def set_remote(name, value):
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        future = client.call_async(request)
        assert ros.spin_until(future.done, timeout=5.0)
        return future.result().results[0]

    result = set_remote("fault.m1", 0.5)
    assert result.successful, result.reason
    k_set = bridge.core.k
    assert ros.spin_until(lambda: bridge.core.k > k_set + 1, timeout=5.0)
    assert bridge.core.k_true["m1"] == 0.5
    assert bridge.core.plant.actuator_effectiveness[0] == 0.5
    assert not set_remote("fault.m1", 1.5).successful            # range from the descriptor
    assert set_remote("payload_mass", 2.0).successful
    assert ros.spin_until(lambda: bridge.core.payload_mass == 2.0, timeout=5.0)
    assert bridge.core.plant.payload_mass == 2.0
    assert not bridge.set_parameters([Parameter("mode", value="realtime")])[0].successful
    # lockstep is CPU-bound: FIFO for its DDS threads only, unless lockstep_fifo (then paced)
    assert bridge.latency.rt_priority > 0 and bridge.latency_main_thread is False
    assert bridge.pacer.pause_s == 0.0
    fifo = BridgeNode(scenario=scen, context=ros.context, parameter_overrides=[
        Parameter("lockstep_fifo", value=True)])
    assert fifo.latency_main_thread is True
    assert fifo.pacer.pause_s == pytest.approx(PACER_SLICE_S * 0.1 / 0.9)
    fifo.destroy_node()
    statuses = []
    listener = ros.add(rclpy.create_node("diag_listener", context=ros.context))
    listener.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: statuses.extend(m.status), 10)
    assert ros.spin_until(lambda: any(s.name == "sim_bridge" for s in statuses), timeout=3.0)
    status = next(s for s in statuses if s.name == "sim_bridge")
    values = {kv.key: kv.value for kv in status.values}
    assert values["live"] == "m1,m2,m3" and values["m1.k_tau"] == "0.5"
    assert int(values["step"]) > 0 and values["m1.missed"] == "0"


def test_realtime_holds_the_wall_clock_rate(monkeypatch):
    with running(monkeypatch, domain_for(5)) as ros:
        realtime_rate(ros)


def realtime_rate(ros):
    # four nodes on one executor manage ~600-800 steps/s (lockstep); 100 Hz leaves room
    scen = short_scenario(0.2)
    bridge = add_bridge_and_responders(ros, scen, record=False, mode="realtime",
                                       realtime_factor=0.1)
    # the realtime bridge asks for the nodes' FIFO priority (applied by its main())
    assert bridge.latency.rt_priority == LatencyConfig().rt_priority > 0
    assert bridge.latency_main_thread is True and bridge.pacer.pause_s == 0.0  # never paced
    assert ros.spin_until(lambda: bridge.done, timeout=15.0), bridge.core.summary()
    s = bridge.summary
    assert s["steps"] == 201
    assert 1.9 < s["wall_time_s"] < 6.0, s["wall_time_s"]      # 0.2 s simulated at 1/10
    for name in scen.names:
        c = s["counters"][name]
        assert c["accepted"] + c["missed"] == 201       # each step: on time, or a miss
        assert s["miss_rate"][name] < 0.5, c            # (load-dependent: loose on purpose)
    assert bridge.core.phase is Phase.DONE


def test_core_stamp_keys_equal_the_protocol_ones():
    dt = 1.0 / 1000.0
    for k in (0, 1, 7, 999, 6592, 59999, 60000, 3_600_000):
        assert stamp_key_of(k * dt) == protocol.stamp_key(protocol.to_stamp(k * dt))
