"""The one parameter schema: validation messages, JSON Schema generation, round trips."""
import dataclasses

import pytest

from mrr_ftc_nodes.core import params
from mrr_ftc_nodes.core.params import ConfigError, build_module_config


def test_defaults_are_the_papers_section_v_values():
    cfg = build_module_config()
    assert (cfg.controller.k_d, cfg.controller.lam, cfg.controller.rho,
            cfg.controller.epsilon) == (100.0, 100.0, 2.0, 0.1)
    assert (cfg.observer.k1, cfg.observer.k2, cfg.observer.rho_f,
            cfg.observer.epsilon0) == (20.0, 10.0, 1.0, 0.2)
    assert (cfg.nominal.viscous, cfg.nominal.coulomb, cfg.nominal.static,
            cfg.nominal.stribeck) == (1.2, 1.0, 0.8, 80.0)


@pytest.mark.parametrize("values, expected", [
    ({"controller": {"k_d": -1.0}}, "m.controller.k_d: must be >= 0, got -1.0"),
    ({"observer": {"k1": 0.0}}, "m.observer.k1: must be > 0, got 0.0"),
    ({"observer": {"substeps": 2.5}}, "m.observer.substeps: expected an integer"),
    ({"controller": {"adaptation_rates": [1.0, 2.0]}},
     "m.controller.adaptation_rates: expected 6 numbers, got 2"),
    ({"controller": {"adaptation_rates": [1, 1, 1, 1, -1, 1]}},
     "m.controller.adaptation_rates[4]: must be >= 0"),
    ({"controller": {"friction_velocity": "guess"}},
     "m.controller.friction_velocity: must be one of measured, reference"),
    ({"detector": {"latch": "yes"}}, "m.detector.latch: expected true or false"),
    ({"detector": {"threshold": float("nan")}}, "m.detector.threshold: must be finite"),
    ({"observer": {"gain": 1.0}}, "m.observer.gain: unknown setting"),
    ({"observers": {}}, "m.observers: unknown block"),
    ({"controller": {"theta_min": [99, 0, 0, 0, 0, 0]}},
     "m.controller.theta_min[0]: must be <= theta_max[0]"),
], ids=lambda v: str(v)[:40])
def test_invalid_values_are_refused_naming_field_and_range(values, expected):
    with pytest.raises(ConfigError) as err:
        build_module_config(values, "m")
    assert expected in str(err.value)


def test_json_schema_covers_every_field_with_its_range():
    schema = params.json_schema()
    for group, cls in params.GROUPS.items():
        props = schema[group]["properties"]
        assert set(props) == {f.name for f in dataclasses.fields(cls)}
    assert schema["controller"]["properties"]["k_d"]["minimum"] == 0.0
    assert schema["observer"]["properties"]["k1"]["exclusiveMinimum"] == 0.0
    assert schema["controller"]["properties"]["adaptation_rates"]["minItems"] == 6


def test_flatten_unflatten_round_trip():
    cfg = build_module_config({"controller": {"k_d": 42.0}, "detector": {"latch": False}})
    flat = params.flatten(cfg)
    assert flat["controller.k_d"] == 42.0
    assert build_module_config(params.unflatten(flat)) == cfg
    assert {name for name, _, _ in params.parameter_specs()} == set(flat)
