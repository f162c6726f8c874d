"""Schema settings as ROS parameters: declared with descriptors, read back, checked on set.

The one bridge between :mod:`mrr_ftc_nodes.core.schema` and rclpy, for every node:

* :func:`descriptor`: a ``ParameterDescriptor`` from a :class:`ParamSpec` -- description
  (followed by ``(allowed: ...)`` unless the node keeps its descriptions bare), ``read_only``,
  a ``FloatingPointRange``/``IntegerRange`` from the inclusive bounds (``ge``/``le``) so that
  rclpy itself refuses values outside them (its ranges are inclusive: strict bounds ``gt``/
  ``lt`` are left to the schema check of the on-set callback), and the choices in
  ``additional_constraints``;
* :func:`declare`: declares each spec, checks the value the node starts with against the
  schema, and returns ``{name: value}``; a refused value is a ConfigError naming the parameter;
* :func:`refuse_undeclared`: after the declarations, a parameter given to the node (params
  file, ``--ros-args -p``, ``parameter_overrides``) that it did not declare is a ConfigError
  with the closest declared name;
* :func:`current`: the node's values of some parameters (arrays as tuples);
* :func:`add_on_set_check`: an on-set callback that checks every changed parameter against
  its spec and then hands the changes to a node's own check, returning the reason of the
  first refusal to the caller of ``set_parameters``.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from mrr_ftc_nodes.core.schema import (
    ConfigError,
    ParamSpec,
    check_value,
    range_text,
    refuse_unknown,
)

_BIG = 1e300            # the open end of a one-sided float range
_BIG_INT = 2**62


def descriptor(spec: ParamSpec, *, describe_allowed: bool = True) -> ParameterDescriptor:
    """The ParameterDescriptor of one setting."""
    text = spec.description
    if describe_allowed:
        text += f" (allowed: {range_text(spec.meta, spec.default)})"
    desc = ParameterDescriptor(name=spec.name, description=text, read_only=spec.read_only)
    if spec.choices:
        desc.additional_constraints = f"one of: {', '.join(spec.choices)}"
    if spec.meta.get("words"):            # a number or a word: the schema check decides
        desc.dynamic_typing = True
        desc.additional_constraints = f"a number or one of: {', '.join(spec.meta['words'])}"
        return desc
    lo, hi = spec.low, spec.high          # inclusive bounds only
    if spec.kind == "int" and (lo is not None or hi is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(lo if lo is not None else -_BIG_INT),
            to_value=int(hi if hi is not None else _BIG_INT), step=0)]
    elif spec.kind == "float" and (lo is not None or hi is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(lo if lo is not None else -_BIG),
            to_value=float(hi if hi is not None else _BIG), step=0.0)]
    return desc


def _ros_default(spec: ParamSpec, default):
    """A declare_parameter default; an empty array needs its type instead."""
    if isinstance(default, tuple | list):
        if not default:
            return (Parameter.Type.STRING_ARRAY if spec.kind == "str_array"
                    else Parameter.Type.DOUBLE_ARRAY)
        return [str(v) for v in default] if spec.kind == "str_array" else [float(v)
                                                                             for v in default]
    return default


def plain(value):
    """A parameter value as the schema takes it (arrays as tuples)."""
    if isinstance(value, list | tuple) or hasattr(value, "tolist"):
        return tuple(value)
    return value


def declare(node: Node, specs: Iterable[ParamSpec], *, describe_allowed: bool = True,
            defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Declare each spec (default from ``defaults`` if given there) and check the value the
    node got (override or default) against the schema; ``{name: value}``. An integer given
    for a float parameter (``-p duration:=10``) is taken as a float."""
    out = {}
    for spec in specs:
        default = (defaults or {}).get(spec.name, spec.default)
        given = node._parameter_overrides.get(spec.name)
        if spec.kind == "float" and given is not None and given.type_ is Parameter.Type.INTEGER:
            node._parameter_overrides[spec.name] = Parameter(spec.name, value=float(given.value))
        try:
            node.declare_parameter(spec.name, _ros_default(spec, default),
                                   descriptor(spec, describe_allowed=describe_allowed))
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            value = given.value if given is not None else default
            raise ConfigError(f"{spec.name}: must be {range_text(spec.meta, spec.default)}, "
                              f"got {value!r}") from exc
        value = current(node, [spec.name])[spec.name]
        out[spec.name] = check_value(spec.name, value, spec.kind, spec.meta)
    return out


def refuse_undeclared(node: Node) -> None:
    """Refuse the overrides this node got for parameters it does not declare. rclpy keeps
    every override meant for the node (its fully qualified name or a wildcard section of a
    params file, ``-p`` arguments, ``parameter_overrides``) in ``_parameter_overrides``, and
    ignores those never declared; call once every parameter is declared."""
    refuse_unknown(node._parameter_overrides, node._parameters,
                   node.get_fully_qualified_name())


def current(node: Node, names: Iterable[str]) -> dict[str, Any]:
    """The node's values of ``names``; an array left at its empty default is ``()``."""
    out = {}
    for name in names:
        try:
            out[name] = plain(node.get_parameter(name).value)
        except ParameterUninitializedException:
            out[name] = ()
    return out


def add_on_set_check(node: Node, specs: Iterable[ParamSpec],
                     check: Callable[[dict[str, Any]], str | None] | None = None) -> None:
    """Refuse a ``set_parameters`` whose values the schema refuses, then one ``check``
    refuses (it gets ``{name: checked value}`` of the changed parameters of ``specs`` and
    returns a reason, or raises ConfigError); the reason goes back to the caller."""
    by_name = {s.name: s for s in specs}

    def on_set(changed: list[Parameter]) -> SetParametersResult:
        try:
            values = {p.name: check_value(p.name, plain(p.value), by_name[p.name].kind,
                                          by_name[p.name].meta)
                      for p in changed if p.name in by_name}
            reason = check(values) if check is not None and values else ""
        except ConfigError as exc:
            reason = str(exc)
        return SetParametersResult(successful=not reason, reason=reason or "")

    node.add_on_set_parameters_callback(on_set)
