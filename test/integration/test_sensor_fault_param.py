"""A sensor fault set on the running bridge (``<key>.<module>``, as ``fault.<m>``) reaches
the plant at the next step and the module names it."""
from __future__ import annotations

import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from test.integration.test_bridge_lockstep import (
    add_bridge_and_responders,
    running,
    short_scenario,
)
from test.rosutil import domain_for


def test_a_stuck_torque_sensor_set_at_run_time_is_injected_and_isolated(monkeypatch):
    with running(monkeypatch, domain_for(91)) as ros:
        scen = short_scenario(20.0)
        bridge = add_bridge_and_responders(ros, scen, record=False)
        responder = next(n for n in ros.nodes if getattr(n, "module", None) == "m2")
        assert ros.spin_until(lambda: bridge.core.k > 600, timeout=20.0)
        client_node = ros.add(rclpy.create_node("cli", context=ros.context))
        client = client_node.create_client(SetParameters, "/mrr/sim_bridge/set_parameters")
        assert ros.spin_until(client.service_is_ready, timeout=5.0)

        def set_remote(name, value):
            kind = (ParameterType.PARAMETER_BOOL if isinstance(value, bool)
                    else ParameterType.PARAMETER_DOUBLE)
            field = "bool_value" if isinstance(value, bool) else "double_value"
            request = SetParameters.Request(parameters=[ParameterMsg(
                name=name, value=ParameterValue(type=kind, **{field: value}))])
            future = client.call_async(request)
            assert ros.spin_until(future.done, timeout=5.0)
            return future.result().results[0]

        refused = set_remote("encoder_offset.m3", 1e6)
        assert not refused.successful and "encoder_offset.m3" in refused.reason
        result = set_remote("torque_sensor_stuck.m2", True)
        assert result.successful, result.reason
        k_set = bridge.core.k
        assert ros.spin_until(lambda: bridge.core.k > k_set + 20, timeout=10.0)
        assert bridge.core.sensor_faults == {"m2": {"torque_sensor_stuck": True}}
        assert ros.spin_until(lambda: responder.core.fault_class == "torque_sensor",
                              timeout=10.0)
        status = responder.core.status()
        assert status.values["k_hat_valid"] == "false"
        assert "torque_sensor fault latched" in status.message
