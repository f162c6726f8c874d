"""Scenario files: the shipped ones load, errors name the field, params files are current."""
import dataclasses
import re
from pathlib import Path

import pytest
import yaml

from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge import scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "config/scenarios").glob("paper_*[0-9].yaml"))


def base():
    return scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_scenarios_load(path):
    scen = scenario.load(path)
    assert scen.modules and scen.duration > 0
    assert all(m.config.detector.threshold > 0 for m in scen.modules)


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.stem)
def test_shipped_params_files_are_generated_from_the_scenarios(path):
    scen = scenario.load(path)
    shipped = (ROOT / "config/params" / path.name).read_text()
    assert shipped == scenario.params_file_text(scen, f"config/scenarios/{path.name}")


def test_thresholds_file_replaces_inline_thresholds():
    scen = scenario.load(ROOT / "config/scenarios/paper_sec5.yaml")
    inline = scenario.from_dict({k: v for k, v in base().items() if k != "thresholds_file"})
    assert [m.config.detector.threshold for m in inline.modules] == [0.01, 0.02, 0.02]
    assert [m.config.detector.threshold for m in scen.modules] != [0.01, 0.02, 0.02]


def thresholds_file(tmp_path, record):
    path = tmp_path / "t.thresholds.yaml"
    path.write_text(yaml.safe_dump(record))
    raw = base()
    raw["thresholds_file"] = str(path)
    return raw


ENVELOPE = {"threshold": 0.004, "stick_threshold": 0.2, "tracking_threshold": 3e-4,
            "tracking_stick_threshold": 3e-3}


def test_a_thresholds_file_envelope_goes_to_envelope_modules_its_threshold_to_the_paper_test(
        tmp_path):
    raw = thresholds_file(tmp_path, {
        "thresholds": {"m1": 0.011, "m2": 0.022, "m3": 0.033},
        "envelopes": {"m1": ENVELOPE, "m2": ENVELOPE}})
    raw["modules"][1].setdefault("detector", {})["method"] = "threshold"
    d1, d2, d3 = (m.config.detector for m in scenario.from_dict(raw).modules)
    assert (d1.threshold, d1.stick_threshold, d1.tracking_threshold,
            d1.tracking_stick_threshold) == (0.004, 0.2, 3e-4, 3e-3)
    assert (d2.threshold, d2.stick_threshold, d2.tracking_threshold) == (0.022, 0.0, 0.0)
    assert (d3.threshold, d3.stick_threshold) == (0.033, 0.0)      # no envelope for m3


@pytest.mark.parametrize("envelopes, message", [
    ({"m1": {**ENVELOPE, "gain": 2.0}}, "envelopes.m1: unknown setting 'gain'"),
    ({"m9": ENVELOPE}, "names module 'm9', not in the scenario"),
    ({"m1": 0.004}, "envelopes.m1 must be a mapping"),
    ({"m1": {**ENVELOPE, "stick_threshold": -1.0}}, "modules[0].detector.stick_threshold"),
    ({"m1": {**ENVELOPE, "tracking_stick_threshold": -1.0}},
     "modules[0].detector.tracking_stick_threshold: tracking_threshold + "),
])
def test_a_bad_thresholds_file_envelope_is_refused_naming_it(tmp_path, envelopes, message):
    raw = thresholds_file(tmp_path, {"thresholds": {"m1": 0.01}, "envelopes": envelopes})
    with pytest.raises(ConfigError) as err:
        scenario.from_dict(raw)
    assert message in str(err.value)


def edit(path, value):
    raw = base()
    raw.pop("thresholds_file")
    target = raw
    *head, last = path
    for key in head:
        target = target[key]
    if value is KeyError:
        del target[last]
    else:
        target[last] = value
    return raw


@pytest.mark.parametrize("path, value, message", [
    (("modules", 0, "link", "mass"), -1.0, "modules[0].link.mass: -1.0 is less than or equal"),
    (("modules", 1, "actuator", "gear_ratio"), 0.5, "modules[1].actuator.gear_ratio: 0.5 is "
                                                    "less than the minimum of 1"),
    (("modules", 0, "controller"), {"k_d": -3}, "modules[0].controller.k_d: -3 is less than"),
    (("modules", 0, "colour"), "red", "modules[0]: Additional properties are not allowed"),
    (("duration",), KeyError, "(top level): 'duration' is a required property"),
    (("physics_rate",), 1500, "physics_rate: must be an integer multiple of control_rate"),
    (("events",), [{"t": 1.0, "module": "m9", "actuator_effectiveness": 0.5}],
     "events[0].module: must be one of m1, m2, m3"),
    (("events",), [{"t": 1.0, "module": "m1", "actuator_effectiveness": 1.5}],
     "events[0].actuator_effectiveness: 1.5 is greater than the maximum of 1"),
    (("events",), [{"t": 1.0, "module": "m1"}], "events[0]: an event needs either"),
    (("modules", 1, "name"), "m1", "modules[1].name: module names must be unique"),
    (("modules", 0, "link", "com"), 2.0, "modules[0].link.com: must be <= link.length"),
    (("modules", 0, "trajectory"), {"type": "sines"}, "modules[0].trajectory.terms: required"),
    (("message_loss",), {"command": 1.5},
     "message_loss.command: 1.5 is greater than the maximum of 1"),
    (("message_loss",), {"encoder": 0.1, "commands": 0.1},
     "message_loss: Additional properties are not allowed ('commands' was unexpected)"),
    (("message_loss",), {"torque": -0.1}, "message_loss.torque: -0.1 is less than the minimum"),
], ids=lambda v: str(v)[:30])
def test_invalid_scenarios_name_the_field_and_rule(path, value, message):
    with pytest.raises(ConfigError) as err:
        scenario.from_dict(edit(path, value))
    assert message in str(err.value)


def test_message_loss_is_refused_with_an_evaluation_block():
    raw = edit(("message_loss",), {"encoder": 0.05})
    raw["evaluation"] = {"controller": "pd"}
    with pytest.raises(ConfigError, match="message_loss: not supported with an evaluation"):
        scenario.from_dict(raw)


def test_unreadable_and_non_mapping_files(tmp_path):
    with pytest.raises(ConfigError, match="cannot read scenario file"):
        scenario.load(tmp_path / "missing.yaml")
    bad = tmp_path / "list.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="a scenario must be a mapping"):
        scenario.load(bad)
    bad.write_text("name: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        scenario.load(bad)


def _replaced(obj, keys, value):
    if len(keys) == 1:
        return dataclasses.replace(obj, **{keys[0]: value})
    return dataclasses.replace(obj, **{keys[0]: _replaced(getattr(obj, keys[0]), keys[1:],
                                                           value)})


@pytest.mark.parametrize("keys, value", [
    (("link", "mass"), 0.0), (("link", "length"), 11.0), (("link", "com"), 5.0),
    (("actuator", "rotor_inertia"), -0.1), (("actuator", "gear_ratio"), 0.9),
    (("actuator", "friction", "static"), -1.0), (("torque_sensor", "offset"), 2e4),
    (("torque_sensor", "gain"), 0.0), (("encoder", "counts_per_rev"), -1),
    (("encoder", "velocity_filter_hz"), -1.0), (("name",), "M1"),
], ids=lambda v: str(v))
def test_the_scenario_and_the_physics_refuse_the_same_hardware(keys, value):
    """One definition (physics/hardware.py): the scenario's JSON Schema and the checks of
    hardware built in code refuse the same values, naming the same field."""
    where = re.escape("modules[0]." + ".".join(keys))
    with pytest.raises(ConfigError, match=where):
        scenario.from_dict(edit(("modules", 0, *keys), value))
    hardware = scenario.from_dict(edit(("description",), "")).modules[0].hardware
    with pytest.raises(ConfigError, match=where):
        _replaced(hardware, keys, value).validate("modules[0]")
