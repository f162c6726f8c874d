"""Another node's parameters through its parameter services (``mrr param``, ``mrr fault``),
as ``ros2 param list|get|set`` does: ``rcl_interfaces`` ListParameters, GetParameters,
DescribeParameters and SetParameters clients on the caller's node.

Values given as text are read as YAML (``0.02``, ``true``, ``[1, 2]``, ``brake``) by rclpy's
own :func:`rclpy.parameter.get_parameter_value`; an integer given for a floating-point
parameter is sent as a float, the one conversion ``ros2 param set`` would refuse.
"""
from __future__ import annotations

import rclpy
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter, get_parameter_value, parameter_value_to_python

SERVICE_TIMEOUT_S = 10.0


def _call(node: Node, target: str, srv_type, service: str, request,
          timeout: float = SERVICE_TIMEOUT_S):
    client = node.create_client(srv_type, f"{target}/{service}")
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            raise LookupError(f"{target}: node not found (no {service} service within "
                              f"{timeout:g} s)")
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        if not future.done():
            raise TimeoutError(f"{target}: {service} did not answer within {timeout:g} s")
        return future.result()
    finally:
        node.destroy_client(client)


def list_parameters(node: Node, target: str, timeout: float = SERVICE_TIMEOUT_S) -> list[str]:
    """Every parameter name of node ``target`` (fully qualified), sorted."""
    response = _call(node, target, ListParameters, "list_parameters",
                     ListParameters.Request(), timeout)
    return sorted(response.result.names)


def get_parameters(node: Node, target: str, names: list[str],
                   timeout: float = SERVICE_TIMEOUT_S) -> dict[str, object]:
    """``{name: value}`` of node ``target``; LookupError naming a parameter it does not
    have."""
    response = _call(node, target, GetParameters, "get_parameters",
                     GetParameters.Request(names=list(names)), timeout)
    out = {}
    for name, value in zip(names, response.values, strict=True):
        if value.type == ParameterType.PARAMETER_NOT_SET:
            raise LookupError(f"{target}: no parameter {name!r} (see mrr param list "
                              f"{target})")
        out[name] = parameter_value_to_python(value)
    return out


def describe(node: Node, target: str, name: str,
             timeout: float = SERVICE_TIMEOUT_S):
    """The ParameterDescriptor of one parameter of ``target``."""
    response = _call(node, target, DescribeParameters, "describe_parameters",
                     DescribeParameters.Request(names=[name]), timeout)
    return response.descriptors[0]


def set_parameters(node: Node, target: str, values: dict,
                   timeout: float = SERVICE_TIMEOUT_S) -> list:
    """Set parameters of node ``target`` (fully qualified) from Python values; returns the
    service's results (``successful``, ``reason``) in the order of ``values``."""
    request = SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    return _call(node, target, SetParameters, "set_parameters", request, timeout).results


def value_from_text(text: str, declared_type: int) -> ParameterValue:
    """A value typed at the command line as the ParameterValue for a parameter of
    ``declared_type`` (an integer for a double is sent as a double)."""
    value = get_parameter_value(text)
    if declared_type == ParameterType.PARAMETER_DOUBLE \
            and value.type == ParameterType.PARAMETER_INTEGER:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                               double_value=float(value.integer_value))
    if declared_type == ParameterType.PARAMETER_DOUBLE_ARRAY \
            and value.type == ParameterType.PARAMETER_INTEGER_ARRAY:
        value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                               double_array_value=[float(v) for v in value.integer_array_value])
    return value


def set_from_text(node: Node, target: str, name: str, text: str,
                  timeout: float = SERVICE_TIMEOUT_S) -> tuple[bool, str, object]:
    """Set one parameter from its command-line text: (successful, reason, value sent)."""
    declared = describe(node, target, name, timeout).type
    if declared == ParameterType.PARAMETER_NOT_SET:
        raise LookupError(f"{target}: no parameter {name!r} (see mrr param list {target})")
    value = value_from_text(text, declared)
    request = SetParameters.Request(parameters=[Parameter(name).to_parameter_msg()])
    request.parameters[0].value = value
    result = _call(node, target, SetParameters, "set_parameters", request, timeout).results[0]
    return result.successful, result.reason, parameter_value_to_python(value)
