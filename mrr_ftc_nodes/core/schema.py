"""The one way a setting is written down: a frozen dataclass field made by :func:`setting`.

A *group* is a frozen dataclass whose fields are settings (or nested groups). The field's
metadata carries the description (units, the paper's symbol), the allowed range or choices,
the length of an array, a name pattern and whether it is read-only on ROS. From that single
definition

* :func:`json_schema_of` builds the JSON Schema of the group (scenario files),
* :func:`parameter_specs` lists its :class:`ParamSpec` entries, one per ROS parameter (dotted
  names for nested groups),
* :func:`refuse_unknown` refuses a name that is no setting, with the closest one,
* :func:`build_group` turns a nested mapping (scenario block, parameters) into a validated
  instance and :func:`validate_group` checks an instance built in code; both raise
  :class:`ConfigError` naming the field and its rule.

A group may define ``cross_check(self, path)``, raising :class:`ConfigError` for a rule over
several of its fields; both builders call it. Nothing here imports ROS.
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import numbers
import re
import typing
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import MISSING, field
from typing import Any, NamedTuple

REQUIRED = MISSING     # setting(REQUIRED, ...): no default, the value must be given


class ConfigError(ValueError):
    """A configuration value is missing, of the wrong type, or out of its allowed range."""


def rule(description: str, *, ge=None, gt=None, le=None, lt=None, choices=None,
         length=None, min_length=None, pattern=None, items=None, words=None,
         read_only: bool = False) -> dict[str, Any]:
    """The metadata of one setting: description and validation rule (see :func:`setting`)."""
    return {"description": description, "ge": ge, "gt": gt, "le": le, "lt": lt,
            "words": tuple(words) if words else None,
            "choices": tuple(choices) if choices else None, "length": length,
            "min_length": min_length, "pattern": pattern,
            "items": items.__name__ if isinstance(items, type) else items,
            "read_only": read_only}


def setting(default, description, **rules):
    """A dataclass field carrying its own description and validation rule.

    ``ge``/``gt``/``le``/``lt``: bounds (of each element, for arrays); ``choices``: allowed
    strings; ``length``: array length; ``pattern``: regular expression a string must match;
    ``items=str``: an array of strings (default: of numbers); ``words``: strings a number
    setting also takes (``threshold: auto``); ``read_only``: fixed after the ROS node
    started. ``default=REQUIRED``: the value must be given.
    """
    return field(default=default, metadata=rule(description, **rules))


def _kind(default, meta: Mapping[str, Any]) -> str:
    if meta.get("words"):
        return "float"
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    return "str_array" if meta.get("items") == "str" else "float_array"


_HINT_KINDS = {bool: "bool", int: "int", float: "float", str: "str"}


@functools.cache
def fields_of(cls) -> tuple[tuple[dataclasses.Field, str, Any], ...]:
    """``(field, kind, nested group class or None)`` for every field of a group."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            out.append((f, "group", hint))
        elif f.default is not MISSING:
            out.append((f, _kind(f.default, f.metadata), None))
        else:
            out.append((f, _HINT_KINDS.get(hint, "float_array"), None))
    return tuple(out)


class ParamSpec(NamedTuple):
    """One setting as a (ROS) parameter: dotted name, default and rule (metadata)."""

    name: str
    default: Any
    meta: Mapping[str, Any]

    @property
    def kind(self) -> str:
        return self.meta.get("kind") or _kind(self.default, self.meta)

    @property
    def description(self) -> str:
        return self.meta["description"]

    @property
    def read_only(self) -> bool:
        return bool(self.meta.get("read_only"))

    @property
    def choices(self) -> tuple[str, ...]:
        return self.meta.get("choices") or ()

    @property
    def low(self) -> float | None:
        """Inclusive lower bound (the ROS descriptor's range), None when there is none."""
        return self.meta.get("ge")

    @property
    def high(self) -> float | None:
        """Inclusive upper bound, None when there is none."""
        return self.meta.get("le")


def spec(name: str, default, description: str, **rules) -> ParamSpec:
    """A parameter that is not a dataclass field (a name known only at run time)."""
    return ParamSpec(name, default, rule(description, **rules))


def parameter_specs(cls, prefix: str = "") -> Iterator[ParamSpec]:
    """Every setting of a group, nested groups as ``<group>.<setting>``."""
    for f, kind, sub in fields_of(cls):
        if kind == "group":
            yield from parameter_specs(sub, f"{prefix}{f.name}.")
        else:
            yield ParamSpec(f"{prefix}{f.name}", f.default, {**f.metadata, "kind": kind})


def refuse_unknown(given: Iterable[str], known: Iterable[str], where: str) -> None:
    """ConfigError naming each of ``given`` that is not in ``known`` and the closest known
    name (a typo in a params file must not leave the setting at its default unnoticed)."""
    known = sorted(known)
    unknown = sorted(set(given) - set(known))
    if not unknown:
        return
    parts = []
    for name in unknown:
        close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
        parts.append(f"{name}: not a parameter of {where}" + (
            f" (did you mean `{close[0]}`?)" if close else ""))
    raise ConfigError("; ".join(parts))


def range_text(meta: Mapping[str, Any], default=None) -> str:
    """Human text of a field's allowed range, e.g. '> 0' or 'one of observer'."""
    parts = []
    if isinstance(default, bool) or meta.get("kind") == "bool":
        return "true or false"
    if meta.get("choices"):
        return "one of " + ", ".join(map(str, meta["choices"]))
    if meta.get("words"):
        numeric = range_text({**meta, "words": None})
        return f"{numeric} or " + " or ".join(meta["words"])
    if meta.get("pattern"):
        return f"a name matching {meta['pattern']}"
    for key, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if meta.get(key) is not None:
            parts.append(f"{op} {meta[key]:g}")
    if meta.get("length") is not None:
        parts.append(f"length {meta['length']}")
    if meta.get("kind") == "str_array" or meta.get("items") == "str":
        return "a list of strings"
    if isinstance(default, tuple):
        return "a list of numbers" + (" each " + " and ".join(parts) if parts else "")
    return " and ".join(parts) if parts else "any finite value"


def _check_number(path: str, value, meta) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ConfigError(f"{path}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{path}: must be finite, got {value!r}")
    bad = ((meta.get("gt") is not None and not value > meta["gt"])
           or (meta.get("ge") is not None and not value >= meta["ge"])
           or (meta.get("lt") is not None and not value < meta["lt"])
           or (meta.get("le") is not None and not value <= meta["le"]))
    if bad:
        raise ConfigError(f"{path}: must be {range_text(meta)}, got {value!r}")
    return value


def _check_str(path: str, value, meta) -> str:
    if not isinstance(value, str) or (meta.get("choices") and value not in meta["choices"]):
        raise ConfigError(f"{path}: must be {range_text(meta)}, got {value!r}")
    if meta.get("pattern") and not re.fullmatch(meta["pattern"], value):
        raise ConfigError(f"{path}: must match {meta['pattern']}, got {value!r}")
    return value


def check_value(path: str, value, kind: str, meta: Mapping[str, Any]):
    """Validate one value of a setting of ``kind`` (see :func:`fields_of`); return it
    normalised (ints of float settings as floats, arrays as tuples)."""
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{path}: expected true or false, got {value!r}")
        return value
    if kind == "str":
        return _check_str(path, value, meta)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ConfigError(f"{path}: expected an integer, got {value!r}")
        return int(_check_number(path, value, meta))
    if kind == "float":
        if meta.get("words") and isinstance(value, str):
            if value not in meta["words"]:
                raise ConfigError(f"{path}: must be {range_text(meta)}, got {value!r}")
            return value
        return float(_check_number(path, value, meta))
    noun = "strings" if kind == "str_array" else "numbers"
    if isinstance(value, str | bytes) or not hasattr(value, "__iter__"):
        raise ConfigError(f"{path}: expected a list of {noun}, got {value!r}")
    items = tuple(value)
    length = meta.get("length")
    if length is not None and len(items) != length:
        raise ConfigError(f"{path}: expected {length} {noun}, got {len(items)}")
    if kind == "str_array":
        return tuple(_check_str(f"{path}[{i}]", v, meta) for i, v in enumerate(items))
    elem_meta = {k: meta.get(k) for k in ("gt", "ge", "lt", "le")}
    return tuple(float(_check_number(f"{path}[{i}]", v, elem_meta)) for i, v in enumerate(items))


def sub_path(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def build_group(cls, values: Mapping[str, Any] | None, path: str):
    """Build one group (nested groups from nested mappings), validating every given field,
    then the group's ``cross_check``."""
    if values is not None and not isinstance(values, Mapping):
        raise ConfigError(f"{path or '(top level)'}: expected a mapping, got {values!r}")
    values = dict(values or {})
    known = {f.name: (f, kind, sub) for f, kind, sub in fields_of(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        nested = all(kind == "group" for _, kind, _ in known.values())
        allowed = ", ".join(known) if nested else ", ".join(sorted(known))
        raise ConfigError(f"{sub_path(path, unknown[0])}: unknown "
                          f"{'block' if nested else 'setting'} (allowed: {allowed})")
    kwargs = {}
    for name, (f, kind, sub) in known.items():
        where = sub_path(path, name)
        if kind == "group":
            if name in values or (f.default is MISSING and f.default_factory is MISSING):
                kwargs[name] = build_group(sub, values.get(name), where)
        elif name in values:
            kwargs[name] = check_value(where, values[name], kind, f.metadata)
        elif f.default is MISSING:
            raise ConfigError(f"{where}: required ({f.metadata['description']})")
    obj = cls(**kwargs)
    if hasattr(obj, "cross_check"):
        obj.cross_check(path)
    return obj


def validate_group(obj, path: str) -> None:
    """Check an instance built in code against its group's rules (ConfigError naming the
    field); nested groups must be instances of their class."""
    for f, kind, sub in fields_of(type(obj)):
        value = getattr(obj, f.name)
        where = sub_path(path, f.name)
        if kind == "group":
            if not isinstance(value, sub):
                raise ConfigError(f"{where}: must be a {sub.__name__}, got "
                                  f"{type(value).__name__}")
            validate_group(value, where)
        else:
            check_value(where, value, kind, f.metadata)
    if hasattr(obj, "cross_check"):
        obj.cross_check(path)


def flatten(obj, prefix: str = "") -> dict[str, Any]:
    """A group instance -> ``{dotted_name: value}`` (the inverse of :func:`unflatten`)."""
    out: dict[str, Any] = {}
    for f, kind, _ in fields_of(type(obj)):
        value = getattr(obj, f.name)
        if kind == "group":
            out.update(flatten(value, f"{prefix}{f.name}."))
        else:
            out[f"{prefix}{f.name}"] = value
    return out


def unflatten(flat: Mapping[str, Any]) -> dict[str, Any]:
    """``{dotted_name: value}`` -> nested mappings ``{group: {field: value}}``."""
    nested: dict[str, Any] = {}
    for dotted, value in flat.items():
        *groups, name = dotted.split(".")
        target = nested
        for group in groups:
            target = target.setdefault(group, {})
        target[name] = value
    return nested


def _json_field(kind: str, meta) -> dict[str, Any]:
    schema: dict[str, Any] = {"description": meta["description"]}
    bounds = {"minimum": meta.get("ge"), "exclusiveMinimum": meta.get("gt"),
              "maximum": meta.get("le"), "exclusiveMaximum": meta.get("lt")}
    bounds = {k: v for k, v in bounds.items() if v is not None}
    if kind == "bool":
        schema["type"] = "boolean"
    elif kind == "str":
        schema["type"] = "string"
        if meta.get("choices"):
            schema["enum"] = list(meta["choices"])
        if meta.get("pattern"):
            schema["pattern"] = meta["pattern"]
    elif kind == "int":
        schema.update(type="integer", **bounds)
    elif kind == "float" and meta.get("words"):
        schema["anyOf"] = [{"type": "number", **bounds}, {"enum": list(meta["words"])}]
    elif kind == "float":
        schema.update(type="number", **bounds)
    else:
        item = {"type": "string"} if kind == "str_array" else {"type": "number", **bounds}
        schema.update(type="array", items=item)
        if meta.get("length") is not None:
            schema.update(minItems=meta["length"], maxItems=meta["length"])
    return schema


def json_schema_of(cls) -> dict[str, Any]:
    """JSON Schema of a group: an object of its fields, required where there is no default
    (cross-field rules are not expressible there; :func:`build_group` applies them)."""
    properties = {f.name: json_schema_of(sub) if kind == "group" else _json_field(kind,
                                                                                f.metadata)
                  for f, kind, sub in fields_of(cls)}
    required = [f.name for f, _, _ in fields_of(cls)
                if f.default is MISSING and f.default_factory is MISSING]
    schema: dict[str, Any] = {"type": "object", "additionalProperties": False}
    if required:
        schema["required"] = required
    schema["properties"] = properties
    return schema
