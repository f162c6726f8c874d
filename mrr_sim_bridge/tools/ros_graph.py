"""ROS graph tools for the ``mrr`` command, standing in for ``ros2 topic``/``ros2 node``/
``ros2 param`` where the ros2 CLI is not installed (PyPI wheels).

* :func:`message_to_yaml` prints any message as ``ros2 topic echo`` does (block YAML, ``---``
  between messages);
* :func:`echo` subscribes with QoS matched to the publishers (a latched ``fault`` topic is
  read transient-local, as ``ros2 topic echo`` does), so a late echo shows the current flag;
  each message is preceded by a ``# received HH:MM:SS.mmm`` comment (a ``Bool`` has no
  stamp of its own; the YAML stays valid);
* :func:`topic_list`, :func:`node_list` wait a discovery period, then list the graph;
* :func:`set_parameters` calls a node's ``set_parameters`` service (``mrr fault``);
* :func:`trigger` calls a ``std_srvs/Trigger`` service (``mrr reset``).
"""
from __future__ import annotations

import datetime
import importlib
import math
import sys
import time
from collections.abc import Callable

import rclpy
import yaml
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

DISCOVERY_S = 1.5


def _scalar(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return repr(value)
    if isinstance(value, bytes):
        return str(value[0]) if len(value) == 1 else str(list(value))
    if isinstance(value, str):
        try:
            plain = isinstance(yaml.safe_load(value), str) and value.strip() == value
        except yaml.YAMLError:
            plain = False
        return value if plain else "'" + value.replace("'", "''") + "'"
    return str(value)


def _is_message(value) -> bool:
    return hasattr(value, "get_fields_and_field_types")


def _lines(msg, indent: int) -> list[str]:
    pad = "  " * indent
    out = []
    for field in msg.get_fields_and_field_types():
        value = getattr(msg, field)
        if _is_message(value):
            out.append(f"{pad}{field}:")
            out.extend(_lines(value, indent + 1))
        elif isinstance(value, list | tuple) or hasattr(value, "tolist"):
            items = value.tolist() if hasattr(value, "tolist") else list(value)
            if not items:
                out.append(f"{pad}{field}: []")
                continue
            out.append(f"{pad}{field}:")
            for item in items:
                if _is_message(item):
                    sub = _lines(item, indent + 1)
                    out.append(f"{pad}- {sub[0].lstrip()}")
                    out.extend(sub[1:])
                else:
                    out.append(f"{pad}- {_scalar(item)}")
        else:
            out.append(f"{pad}{field}: {_scalar(value)}")
    return out


def message_to_yaml(msg) -> str:
    """A message in the block-YAML form of ``ros2 topic echo``."""
    return "\n".join(_lines(msg, 0)) + "\n"


def message_class(type_name: str):
    """``sensor_msgs/msg/JointState`` -> the class."""
    package, _, name = type_name.replace("/msg/", "/").partition("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _wait_discovery(node: Node, seconds: float, done: Callable[[], bool] | None = None):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not (done and done()):
        rclpy.spin_once(node, timeout_sec=0.05)


def _wall_stamp(wall_time: float) -> str:
    """Local wall-clock time to the millisecond, as the bridge's log writes it."""
    return datetime.datetime.fromtimestamp(wall_time).strftime("%H:%M:%S.%f")[:-3]


def topic_list(node: Node, wait: float = DISCOVERY_S, with_types: bool = False) -> list[str]:
    _wait_discovery(node, wait)
    return [f"{name} [{', '.join(types)}]" if with_types else name
            for name, types in sorted(node.get_topic_names_and_types())]


def node_list(node: Node, wait: float = DISCOVERY_S) -> list[str]:
    _wait_discovery(node, wait)
    me = node.get_fully_qualified_name()
    names = {f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces()}
    return sorted(names - {me})


def matched_qos(node: Node, topic: str) -> QoSProfile:
    """Reliable/transient-local when every publisher offers it, as ros2 topic echo does."""
    infos = node.get_publishers_info_by_topic(topic)
    qos = QoSProfile(depth=100)
    if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                     for i in infos):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    if infos and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos):
        qos.reliability = ReliabilityPolicy.RELIABLE
    else:
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    return qos


def echo(node: Node, topic: str, count: int = 0, wait: float = 10.0,
         out=sys.stdout) -> int:
    """Print messages of ``topic`` until ``count`` were printed (0 = forever)."""
    deadline = time.monotonic() + wait
    types: list[str] = []
    while time.monotonic() < deadline:
        types = dict(node.get_topic_names_and_types()).get(topic, [])
        if types and node.get_publishers_info_by_topic(topic):
            break
        rclpy.spin_once(node, timeout_sec=0.05)
    if not types:
        raise LookupError(f"{topic}: no publisher found within {wait:g} s")
    printed = 0

    def show(msg):
        nonlocal printed
        out.write(f"# received {_wall_stamp(time.time())}\n" + message_to_yaml(msg) + "---\n")
        out.flush()
        printed += 1

    node.create_subscription(message_class(types[0]), topic, show, matched_qos(node, topic))
    while rclpy.ok(context=node.context) and (count == 0 or printed < count):
        rclpy.spin_once(node, timeout_sec=0.1)
    return printed


def set_parameters(node: Node, target: str, values: dict, timeout: float = 10.0) -> list:
    """Set parameters of node ``target`` (fully qualified); returns the service's results."""
    client = node.create_client(SetParameters, f"{target}/set_parameters")
    if not client.wait_for_service(timeout_sec=timeout):
        raise LookupError(f"{target}: node not found (no set_parameters service within "
                          f"{timeout:g} s)")
    request = SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise TimeoutError(f"{target}: set_parameters did not answer within {timeout:g} s")
    return future.result().results


def trigger(node: Node, service: str, timeout: float = 10.0) -> Trigger.Response:
    """Call the ``std_srvs/Trigger`` service ``service``; its response."""
    client = node.create_client(Trigger, service)
    if not client.wait_for_service(timeout_sec=timeout):
        raise LookupError(f"{service}: no such service within {timeout:g} s (is the node "
                          "running?)")
    future = client.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise TimeoutError(f"{service} did not answer within {timeout:g} s")
    return future.result()
