"""ROS graph tools for the ``mrr`` command, standing in for ``ros2 topic``/``ros2 node``/
``ros2 param`` where the ros2 CLI is not installed (PyPI wheels).

* :func:`message_to_yaml` prints any message as ``ros2 topic echo`` does (block YAML, ``---``
  between messages);
* :func:`echo` subscribes with QoS matched to the publishers (a latched ``fault`` topic is
  read transient-local, as ``ros2 topic echo`` does), so a late echo shows the current flag;
  each message is preceded by a ``# received HH:MM:SS.mmm`` comment (a ``Bool`` has no
  stamp of its own; the YAML stays valid);
* :func:`topic_list`, :func:`node_list` wait until the graph settles (:func:`settle`), then
  list it; :func:`topic_info` and :func:`node_info` describe one topic (type, every endpoint
  with its node and QoS) or one node (its publishers, subscriptions, services, clients);
* :func:`resolve_node` turns the short names ``m1`` and ``sim_bridge`` into node names;
* :func:`trigger` calls a ``std_srvs/Trigger`` service (``mrr reset``).

Parameters are in :mod:`.param_client`, the rate meter in :mod:`.topic_hz`.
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
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_endpoint_info import TopicEndpointInfo
from std_srvs.srv import Trigger

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core.names import MODULE_NAME

DISCOVERY_S = 5.0      # longest wait for the graph to settle
SETTLE_S = 0.5         # settled: no node appeared or left for this long
UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"    # rmw's name of an endpoint whose node is not known yet
BRIDGE_NODE = "/mrr/sim_bridge"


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


def value_text(value) -> str:
    """A parameter value as YAML text: ``0.02``, ``true``, ``[m1, m2]``."""
    if isinstance(value, list | tuple) or hasattr(value, "tolist"):
        items = value.tolist() if hasattr(value, "tolist") else list(value)
        return "[" + ", ".join(_scalar(v) for v in items) + "]"
    return _scalar(value)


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


def _node_names(node: Node) -> set[str]:
    return {f"{ns.rstrip('/')}/{n}" for n, ns in node.get_node_names_and_namespaces()}


def _names_known(node: Node) -> bool:
    """Every endpoint in the graph belongs to a node whose name has arrived."""
    for topic, _ in node.get_topic_names_and_types():
        for info in (*node.get_publishers_info_by_topic(topic),
                     *node.get_subscriptions_info_by_topic(topic)):
            if info.node_name == UNKNOWN_NODE:
                return False
    return True


def settle(node: Node, wait: float = DISCOVERY_S, quiet: float = SETTLE_S) -> float:
    """Spin until the graph has settled -- no node appeared or left for ``quiet`` s and every
    endpoint's node is known -- or ``wait`` s passed; returns the time it took [s]."""
    start = time.monotonic()
    deadline, names, changed = start + wait, _node_names(node), start
    while True:
        now = time.monotonic()
        if now >= deadline or (now - changed >= quiet and _names_known(node)):
            return now - start
        rclpy.spin_once(node, timeout_sec=0.05)
        current = _node_names(node)
        if current != names:
            names, changed = current, time.monotonic()


def topic_list(node: Node, wait: float = DISCOVERY_S, with_types: bool = False) -> list[str]:
    settle(node, wait)
    return [f"{name} [{', '.join(types)}]" if with_types else name
            for name, types in sorted(node.get_topic_names_and_types())]


def node_list(node: Node, wait: float = DISCOVERY_S) -> list[str]:
    settle(node, wait)
    return sorted(_node_names(node) - {node.get_fully_qualified_name()})


def resolve_node(name: str) -> str:
    """``m1`` -> ``/mrr/m1/joint_module``, ``sim_bridge`` -> ``/mrr/sim_bridge``; a name
    starting with ``/`` as it is."""
    if name.startswith("/"):
        return name.rstrip("/") or "/"
    if name in ("sim_bridge", "bridge"):
        return BRIDGE_NODE
    if MODULE_NAME.match(name):
        return f"{protocol.namespace(name)}/{protocol.MODULE_NODE}"
    return "/" + name


def split_node_name(full: str) -> tuple[str, str]:
    """``/mrr/m1/joint_module`` -> (``joint_module``, ``/mrr/m1``)."""
    ns, _, name = full.rpartition("/")
    return name, ns or "/"


def wait_for_node(node: Node, full: str, wait: float) -> None:
    """Spin until node ``full`` is in the graph; LookupError naming the nodes seen if not."""
    _wait_discovery(node, wait, lambda: full in _node_names(node))
    if full not in _node_names(node):
        seen = ", ".join(sorted(_node_names(node) - {node.get_fully_qualified_name()}))
        raise LookupError(f"{full}: no such node within {wait:g} s (seen: {seen or 'none'})")


def _qos_text(info: TopicEndpointInfo) -> str:
    q = info.qos_profile
    depth = f" {q.depth}" if q.history.name == "KEEP_LAST" else ""
    text = (f"{q.reliability.name.lower()}, {q.durability.name.lower()}, "
            f"{q.history.name.lower()}{depth}")
    lease = q.liveliness_lease_duration.nanoseconds
    if q.liveliness.name not in ("AUTOMATIC", "SYSTEM_DEFAULT") or 0 < lease < 2**62:
        text += f", liveliness {q.liveliness.name.lower()} lease {lease / 1e9:g} s"
    return text


def topic_info(node: Node, topic: str, wait: float = DISCOVERY_S) -> list[str]:
    """``ros2 topic info -v`` in short: the type, then every publisher and subscription with
    its node and QoS. LookupError when the topic is not in the graph."""
    _wait_discovery(node, wait, lambda: topic in dict(node.get_topic_names_and_types()))
    settle(node, min(wait, SETTLE_S + 0.5))
    types = dict(node.get_topic_names_and_types()).get(topic)
    if not types:
        raise LookupError(f"{topic}: no such topic within {wait:g} s")
    me = node.get_fully_qualified_name()
    lines = [f"Type: {', '.join(types)}"]
    for kind, infos in (("Publisher", node.get_publishers_info_by_topic(topic)),
                        ("Subscription", node.get_subscriptions_info_by_topic(topic))):
        infos = [i for i in infos
                 if f"{i.node_namespace.rstrip('/')}/{i.node_name}" != me]
        lines.append(f"{kind} count: {len(infos)}")
        for i in sorted(infos, key=lambda i: (i.node_namespace, i.node_name)):
            lines.append(f"  {i.node_namespace.rstrip('/')}/{i.node_name}: {_qos_text(i)}")
    return lines


def node_info(node: Node, full: str, wait: float = DISCOVERY_S) -> list[str]:
    """``ros2 node info``: a node's publishers, subscriptions, services and clients."""
    wait_for_node(node, full, wait)
    settle(node, min(wait, SETTLE_S + 0.5))
    name, ns = split_node_name(full)
    lines = [full]
    for title, fn in (("Subscribers", node.get_subscriber_names_and_types_by_node),
                      ("Publishers", node.get_publisher_names_and_types_by_node),
                      ("Service Servers", node.get_service_names_and_types_by_node),
                      ("Service Clients", node.get_client_names_and_types_by_node)):
        lines.append(f"  {title}:")
        lines.extend(f"    {topic}: {', '.join(types)}" for topic, types in sorted(fn(name, ns)))
    return lines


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
         out=sys.stdout, first_within: float | None = None) -> int:
    """Print messages of ``topic`` until ``count`` were printed (0 = forever). LookupError
    when no publisher is found within ``wait`` s, TimeoutError when ``first_within`` is
    given and no message arrived within that many seconds of the call."""
    start = time.monotonic()
    deadline = start + wait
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
        if printed == 0 and first_within is not None \
                and time.monotonic() - start >= first_within:
            raise TimeoutError(f"{topic}: no message within {first_within:g} s")
        rclpy.spin_once(node, timeout_sec=0.05)
    return printed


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
