"""Scenario files: the chain's hardware, each module's settings, and timed events.

A scenario is YAML, validated against a JSON Schema (field path and allowed range in every
error) and turned into plain objects: the hardware list for the physics, one
:class:`~mrr_ftc_nodes.core.params.ModuleConfig` and trajectory per module, and the events.
The per-module blocks (``nominal``, ``controller``, ``observer``, ``detector``, ``health``,
``input``) are validated by the schema generated from :mod:`mrr_ftc_nodes.core.params`, the
same one the module node declares its ROS parameters from, with the rules over the control
rate (:func:`~mrr_ftc_nodes.core.params.check_rates`: refused, or kept as
``Scenario.warnings`` and logged); the hardware by the schema of
:mod:`mrr_sim_bridge.physics.hardware`, the same one the physics checks.
"""
from __future__ import annotations

import copy
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import yaml

from mrr_ftc_nodes import yaml_files
from mrr_ftc_nodes.core import params, schema
from mrr_ftc_nodes.core.params import ConfigError, ModuleConfig
from mrr_ftc_nodes.core.trajectory import SineTrajectory, spec_parameters
from mrr_ftc_nodes.core.trajectory import from_spec as trajectory_from_spec
from mrr_sim_bridge.loss import KINDS as LOSS_KINDS
from mrr_sim_bridge.loss import MessageLoss
from mrr_sim_bridge.physics.hardware import ModuleHardware
from mrr_sim_bridge.physics.sensors import SENSOR_FAULTS
from mrr_sim_bridge.report import RESERVED_KEYS

_log = logging.getLogger(__name__)
# Offline evaluation only (mrr_sim_bridge/baselines.py); the ROS nodes ignore the block.
EVALUATION_CONTROLLERS = ("ours", "pd", "pid", "computed_torque")
EVALUATION_DETECTORS = ("ours", "paper_observer", "tracking_error", "gmo")


def _num(description, **bounds):
    return {"type": "number", "description": description, **bounds}


_HARDWARE = schema.json_schema_of(ModuleHardware)      # name, link, actuator, sensor, encoder
_MODULE = {
    **_HARDWARE,
    "properties": {
        **_HARDWARE["properties"],
        "trajectory": {"type": "object", "required": ["type"],
                       "description": "desired q_d(t): sines, paper_sec5 or paper_sec6"},
        **params.json_schema(),
    },
}

def _fault_value_schema(key: str) -> dict:
    fault = SENSOR_FAULTS[key]
    if fault.kind is bool:
        return {"type": "boolean", "description": fault.description}
    low = {"exclusiveMinimum" if fault.low_open else "minimum": fault.low}
    return _num(fault.description, **low, maximum=fault.high)


# the keys of a module event: exactly one of them per event (with "module")
MODULE_CHANGES = ("actuator_effectiveness", *SENSOR_FAULTS)
DRIFT_KEYS = ("torque_sensor_offset", "torque_sensor_gain")
_EVENT = {
    "type": "object",
    "required": ["t"],
    "properties": {
        "t": _num("event time [s]", minimum=0),
        "module": {"type": "string"},
        "actuator_effectiveness": _num("new K_tau of the module [-]", minimum=0, maximum=1),
        "payload_mass": _num("new tip payload [kg]", minimum=0, maximum=1000),
        **{key: _fault_value_schema(key) for key in SENSOR_FAULTS},
        "drift": {"type": "boolean", "description": "true: one step of a slow drift of the "
                  "torque sensor (offset or gain), not a fault onset [-]"},
    },
    "additionalProperties": False,
    "oneOf": [
        *({"required": ["module", key],
           "not": {"anyOf": [{"required": [other]} for other in
                             (*MODULE_CHANGES, "payload_mass") if other != key]}}
          for key in MODULE_CHANGES),
        {"required": ["payload_mass"], "not": {"required": ["module"]}},
    ],
}

_EVALUATION = {
    "type": "object", "additionalProperties": False,
    "description": "offline evaluation only (mrr scenario, mrr campaign): baseline controller "
                   "and detector instead of the module core's; the ROS nodes ignore it",
    "properties": {
        "controller": {"enum": list(EVALUATION_CONTROLLERS)},
        "detector": {"enum": list(EVALUATION_DETECTORS)},
        "thresholds": {"type": "object",
                       "additionalProperties": _num("detector threshold per module, in the "
                                                    "detector's unit", exclusiveMinimum=0)},
        "pid_integral_gain": _num("K_I of the pid baseline, all modules [N m/rad]",
                                  minimum=0),
        "momentum_observer_gain": _num("K_O of the gmo baseline [1/s]", exclusiveMinimum=0),
        "computed_torque_bandwidth": {
            "anyOf": [_num("k of the computed-torque baseline, all joints [1/s]",
                           exclusiveMinimum=0), {"const": "matched"}],
            "description": "k [1/s] of the computed-torque baseline, or 'matched' (the "
                           "feedback of ours at the initial pose); default lambda"},
    },
}

_MESSAGE_LOSS = {
    "type": "object", "additionalProperties": False,
    "description": "injected message loss between the bridge and the modules "
                   "(mrr_sim_bridge/loss.py), offline and in the ROS bridge",
    "properties": {
        **{kind: _num(f"probability that one {kind} message of a module is lost [-]",
                      minimum=0, maximum=1) for kind in LOSS_KINDS},
        "seed": {"type": "integer", "minimum": 0,
                 "description": "seed of the loss draws"},
    },
}

SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "mrr_ftc scenario",
    "type": "object", "additionalProperties": False,
    "required": ["name", "duration", "control_rate", "modules"],
    "properties": {
        "name": {"type": "string", "minLength": 1},
        "description": {"type": "string"},
        "duration": _num("simulated time [s]", exclusiveMinimum=0, maximum=86400),
        "control_rate": _num("module control rate [Hz]", minimum=10, maximum=20000),
        "physics_rate": _num("physics rate, an integer multiple of control_rate [Hz]",
                             minimum=10, maximum=100000),
        "gravity": {"type": "boolean",
                    "description": "true: joint axes horizontal (vertical plane)"},
        "seed": {"type": "integer", "minimum": 0},
        "payload_mass": _num("tip payload at t = 0 [kg]", minimum=0, maximum=1000),
        "thresholds_file": {"type": "string", "minLength": 1,
                            "description": "YAML written by `mrr calibrate` (path relative "
                                           "to the scenario file); its thresholds replace "
                                           "detector.threshold of the modules it names"},
        "modules": {"type": "array", "minItems": 1, "maxItems": 64, "items": _MODULE},
        "events": {"type": "array", "items": _EVENT},
        "evaluation": _EVALUATION,
        "message_loss": _MESSAGE_LOSS,
    },
}

DEFAULT_PHYSICS_RATE = 2000.0


@dataclass(frozen=True)
class Event:
    """A timed change: a module's actuator effectiveness or one of its sensor faults
    (:data:`~mrr_sim_bridge.physics.sensors.SENSOR_FAULTS`), or the tip payload. ``drift``:
    a step of a slow sensor drift (not a fault onset)."""

    t: float
    module: str | None = None
    actuator_effectiveness: float | None = None
    payload_mass: float | None = None
    torque_sensor_offset: float | None = None
    torque_sensor_gain: float | None = None
    torque_sensor_stuck: bool | None = None
    torque_sensor_noise: float | None = None
    encoder_stuck: bool | None = None
    encoder_offset: float | None = None
    drift: bool = False

    @property
    def sensor_fault(self) -> tuple[str, float | bool] | None:
        """(key, value) of the sensor fault this event sets, None for another event."""
        for key in SENSOR_FAULTS:
            value = getattr(self, key)
            if value is not None:
                return key, value
        return None


FAULT_CLASSES = ("actuator", "torque_sensor", "encoder")


@dataclass(frozen=True)
class ModuleSetup:
    """One module of a scenario: its hardware (for the physics) and its own settings."""

    hardware: ModuleHardware
    config: ModuleConfig
    trajectory: SineTrajectory
    trajectory_spec: dict = field(compare=False)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario."""

    name: str
    duration: float
    control_rate: float
    physics_rate: float
    gravity: bool
    seed: int
    payload_mass: float
    modules: tuple[ModuleSetup, ...]
    events: tuple[Event, ...]
    raw: dict = field(compare=False, repr=False)
    evaluation: dict | None = field(default=None, compare=False)
    message_loss: MessageLoss = MessageLoss()
    warnings: tuple[str, ...] = field(default=(), compare=False)   # marginal settings

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.hardware.name for m in self.modules)

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_rate

    @property
    def substeps(self) -> int:
        return round(self.physics_rate / self.control_rate)

    def fault_onsets(self, module: str) -> list[float]:
        """Times at which a fault of the module starts (:meth:`fault_onset_kinds`)."""
        return [t for t, _ in self.fault_onset_kinds(module)]

    def fault_onset_kinds(self, module: str) -> list[tuple[float, str]]:
        """(time, true class) of every fault onset of the module: its K_tau drops below the
        previous value ('actuator'); its torque sensor's gain or offset changes (unless the
        event is a ``drift`` step), it gets stuck or a noise burst starts ('torque_sensor');
        its encoder gets stuck or its offset changes ('encoder')."""
        hw = next(m.hardware for m in self.modules if m.hardware.name == module)
        state: dict[str, float | bool] = {
            "actuator_effectiveness": 1.0, "torque_sensor_gain": hw.torque_sensor.gain,
            "torque_sensor_offset": hw.torque_sensor.offset, "torque_sensor_stuck": False,
            "torque_sensor_noise": 0.0, "encoder_stuck": False, "encoder_offset": 0.0}
        onsets = []
        for ev in self.events:
            if ev.module != module:
                continue
            key, value = (("actuator_effectiveness", ev.actuator_effectiveness)
                          if ev.actuator_effectiveness is not None else ev.sensor_fault)
            before, state[key] = state[key], value
            if key == "actuator_effectiveness":
                onset = value < before
            elif key in ("torque_sensor_stuck", "encoder_stuck"):
                onset = bool(value) and not before
            elif key == "torque_sensor_noise":
                onset = value > 0.0 and before == 0.0
            else:
                onset = value != before and not ev.drift
            if onset:
                onsets.append((ev.t, "actuator" if key == "actuator_effectiveness"
                               else key.split("_")[0] if key.startswith("encoder")
                               else "torque_sensor"))
        return onsets


def _path(error: jsonschema.ValidationError) -> str:
    out = ""
    for part in error.absolute_path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def _describe(error: jsonschema.ValidationError) -> str:
    if error.validator == "oneOf" and "t" in (error.instance or {}):
        return ("an event needs either 'payload_mass' (>= 0 kg) or 'module' with exactly one "
                "of "
                + ", ".join(f"'{key}'" for key in MODULE_CHANGES))
    message = error.message
    desc = error.schema.get("description") if isinstance(error.schema, dict) else None
    return f"{message} ({desc})" if desc else message


def validate(raw: Any) -> None:
    """Raise ConfigError with the field path and the rule of the first schema violation."""
    validator = jsonschema.Draft202012Validator(SCHEMA)
    errors = sorted(validator.iter_errors(raw), key=lambda e: (list(map(str, e.absolute_path))))
    if errors:
        error = errors[0]
        raise ConfigError(f"{_path(error)}: {_describe(error)}")


def _hardware(m: Mapping[str, Any], path: str) -> ModuleHardware:
    fields = _HARDWARE["properties"]
    return schema.build_group(ModuleHardware, {k: v for k, v in m.items() if k in fields}, path)


# detector settings a thresholds file's ``envelopes`` may set (mrr_sim_bridge/calibration.py)
ENVELOPE_SETTINGS = ("threshold", "stick_threshold", "threshold_ceiling", "tracking_threshold",
                     "tracking_stick_threshold", "k_threshold")


def _apply_thresholds(raw: dict) -> None:
    path = Path(raw["thresholds_file"])
    try:
        record = yaml_files.load(path, "thresholds file")
    except ConfigError as exc:
        raise ConfigError(f"thresholds_file: {exc}") from exc
    thresholds = record.get("thresholds") if isinstance(record, dict) else None
    if not isinstance(thresholds, dict):
        raise ConfigError(f"thresholds_file: {path} has no 'thresholds' mapping")
    envelopes = record.get("envelopes", {})
    if not isinstance(envelopes, dict):
        raise ConfigError(f"thresholds_file: {path}: 'envelopes' must be a mapping")
    by_name = {m["name"]: m for m in raw["modules"]}
    for name in [*thresholds, *envelopes]:
        if name not in by_name:
            raise ConfigError(f"thresholds_file: {path} names module {name!r}, not in the "
                              f"scenario ({', '.join(by_name)})")
    for name, module in by_name.items():
        detector = module.setdefault("detector", {})
        envelope = envelopes.get(name)
        # the envelope test (the default method) takes the calibrated envelope where the
        # file has one; the paper's test, and a file from before envelopes, the threshold
        if envelope is not None and detector.get("method", "envelope") == "envelope":
            if not isinstance(envelope, dict):
                raise ConfigError(f"thresholds_file: {path}: envelopes.{name} must be a "
                                  "mapping of detector settings")
            unknown = sorted(set(envelope) - set(ENVELOPE_SETTINGS))
            if unknown:
                raise ConfigError(f"thresholds_file: {path}: envelopes.{name}: unknown "
                                  f"setting {unknown[0]!r} (allowed: "
                                  f"{', '.join(ENVELOPE_SETTINGS)})")
            detector.update(envelope)
        elif name in thresholds:
            detector["threshold"] = thresholds[name]


def from_dict(raw: Mapping[str, Any]) -> Scenario:
    """Validate a scenario mapping and build the :class:`Scenario`."""
    raw = copy.deepcopy(dict(raw)) if isinstance(raw, Mapping) else raw
    validate(raw)
    if "thresholds_file" in raw:
        _apply_thresholds(raw)
        validate(raw)
    control_rate = float(raw["control_rate"])
    physics_rate = float(raw.get("physics_rate", max(DEFAULT_PHYSICS_RATE, control_rate)))
    ratio = physics_rate / control_rate
    if ratio < 1.0 - 1e-9 or abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(f"physics_rate: must be an integer multiple of control_rate "
                          f"({control_rate:g} Hz), got {physics_rate:g}")
    modules = []
    warnings: tuple[str, ...] = ()
    names: set[str] = set()
    for i, m in enumerate(raw["modules"]):
        path = f"modules[{i}]"
        if m["name"] in RESERVED_KEYS:
            raise ConfigError(f"{path}.name: {m['name']!r} is reserved (metrics.json key)")
        if m["name"] in names:
            raise ConfigError(f"{path}.name: module names must be unique, {m['name']!r} "
                              "appears twice")
        names.add(m["name"])
        blocks = {g: m[g] for g in params.GROUPS if g in m}
        traj_spec = dict(m.get("trajectory", {"type": "paper_sec5"}))
        hardware = _hardware(m, path)
        config = params.build_module_config(blocks, path)
        warnings += params.check_rates(config, control_rate, path)
        modules.append(ModuleSetup(
            hardware=hardware,
            config=config,
            trajectory=trajectory_from_spec(traj_spec, f"{path}.trajectory"),
            trajectory_spec=traj_spec,
        ))
    events = []
    for i, ev in enumerate(raw.get("events", [])):
        if "module" in ev and ev["module"] not in names:
            raise ConfigError(f"events[{i}].module: must be one of {', '.join(sorted(names))}, "
                              f"got {ev['module']!r}")
        events.append(Event(**ev))
    events.sort(key=lambda e: e.t)
    duration = float(raw["duration"])
    if not math.isfinite(duration):
        raise ConfigError(f"duration: must be finite, got {duration!r}")
    for warning in warnings:
        _log.warning("scenario %s: %s", raw["name"], warning)
    loss = MessageLoss(**raw.get("message_loss", {}))
    if loss.active and "evaluation" in raw:
        raise ConfigError("message_loss: not supported with an evaluation block (the "
                          "baselines run without the loss harness)")
    return Scenario(
        name=raw["name"], duration=duration, control_rate=control_rate,
        physics_rate=physics_rate, gravity=bool(raw.get("gravity", False)),
        seed=int(raw.get("seed", 0)), payload_mass=float(raw.get("payload_mass", 0.0)),
        modules=tuple(modules), events=tuple(events), raw=raw,
        evaluation=copy.deepcopy(raw["evaluation"]) if "evaluation" in raw else None,
        message_loss=loss, warnings=warnings,
    )


def load_raw(path: str | Path) -> dict:
    """Read a scenario YAML file; ConfigError when unreadable or not a mapping."""
    raw = yaml_files.load(path, "scenario file")
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: a scenario must be a mapping with name, duration, "
                          "control_rate and modules")
    if isinstance(raw.get("thresholds_file"), str):
        raw["thresholds_file"] = str((Path(path).parent / raw["thresholds_file"]).resolve())
    return raw


def load(path: str | Path) -> Scenario:
    """Read, validate and build a scenario file."""
    return from_dict(load_raw(path))


def module_parameters(scen: Scenario, name: str) -> dict:
    """The ROS parameters of module ``name``'s node for this scenario (nested mapping).

    Only settings that differ from the schema defaults are written, plus the control rate and
    trajectory, so a params file does not restate the defaults (they live in one place)."""
    setup = next(m for m in scen.modules if m.hardware.name == name)
    defaults = params.flatten(params.ModuleConfig())
    nested: dict[str, Any] = {"control_rate": float(scen.control_rate)}
    for dotted, value in params.flatten(setup.config).items():
        if value != defaults[dotted]:
            group, _, key = dotted.partition(".")
            nested.setdefault(group, {})[key] = (
                [float(v) for v in value] if isinstance(value, tuple)
                else float(value) if isinstance(value, float) else value)
    nested["trajectory"] = spec_parameters(setup.trajectory_spec)
    return nested


def params_file_text(scen: Scenario, source: str) -> str:
    """A ROS 2 params file with one section per module node (``/mrr/<m>/joint_module``)."""
    doc = {f"/mrr/{n}/joint_module": {"ros__parameters": module_parameters(scen, n)}
           for n in scen.names}
    return (f"# ROS 2 parameters of the joint_module nodes for scenario '{scen.name}'.\n"
            f"# Generated from {source} by `mrr params`; do not edit by hand\n"
            "# (test/unit/test_scenario.py checks it is up to date).\n"
            + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))
