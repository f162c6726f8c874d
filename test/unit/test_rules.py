"""Rules over several settings and the control rate: refused where the loop is known to break,
warned where it is marginal, alike for scenario files and a node's parameters."""
import pytest

from mrr_ftc_nodes.core.node_config import build_node_setup
from mrr_ftc_nodes.core.params import (
    ConfigError,
    ObserverConfig,
    build_module_config,
    check_rates,
    observer_rate,
)
from mrr_sim_bridge import scenario
from test.unit.test_observer import NOMINAL, M, consistent_samples
from test.unit.test_scenario import ROOT


def lam(value):
    return build_module_config({"controller": {"lam": value}})


@pytest.mark.parametrize("lam_value, rate, warned", [
    (100.0, 1000.0, False), (20.0, 200.0, False),      # lambda dt = 0.1: fine
    (25.0, 200.0, False), (12.5, 100.0, False),         # 0.125, the limit: fine
    (100.0, 200.0, True), (50.0, 100.0, True),          # 0.5: marginal (6-module chain)
    (36.0, 200.0, True), (99.0, 100.0, True),           # 0.18, 0.99: marginal
], ids=str)
def test_lambda_dt_below_one_is_accepted_and_above_an_eighth_warned(lam_value, rate, warned):
    warnings = check_rates(lam(lam_value), rate)
    assert bool(warnings) == warned
    if warned:
        assert "controller.lam * (1/control_rate)" in warnings[0] and "marginal" in warnings[0]


@pytest.mark.parametrize("lam_value, rate", [(100.0, 100.0), (150.0, 100.0), (20.0, 10.0)],
                         ids=str)
def test_lambda_dt_at_or_above_one_is_refused_with_the_limit(lam_value, rate):
    with pytest.raises(ConfigError) as err:
        check_rates(lam(lam_value), rate)
    message = str(err.value)
    assert f"controller.lam * (1/control_rate) = {lam_value / rate:.4} must be < 1" in message
    assert "unstable at or above 1" in message
    assert f"raise control_rate above {lam_value:g} Hz" in message
    assert f"lower lam below {rate:g} 1/s" in message


def observer(**changes):      # lambda dt 0.1 at 50 Hz: only the observer rule applies
    return build_module_config({"observer": changes, "controller": {"lam": 5.0}})


def test_observer_sub_step_rule_refuses_two_and_warns_above_one():
    cfg = observer(substeps=1)                       # rate 121.25 1/s
    assert observer_rate(cfg) == pytest.approx(20.0 + 10.0 / 0.1 + 1.0 / (0.2 * 4.0))
    assert check_rates(cfg, 1000.0) == ()            # 0.12 per sub-step
    warned = check_rates(observer(substeps=2), 50.0)  # 1.21
    assert len(warned) == 1 and "observer" in warned[0] and "sub-step" in warned[0]
    with pytest.raises(ConfigError, match=r"observer: .* = 2\.425 must be < 2 .* raise "
                                          r"observer\.substeps to 2 or more"):
        check_rates(cfg, 50.0)                       # 2.43


def test_the_refused_observer_step_does_break_and_the_warned_one_converges():
    """What the rule is for: at 2.4 per sub-step the error locks into an oscillation far
    above a detector threshold (0.01 rad/s); at 1.2 it rings, but decays."""
    for substeps, broken in ((1, True), (2, False)):
        cfg = ObserverConfig(substeps=substeps)
        rate = cfg.k1 + cfg.k2 / cfg.sign_width + cfg.rho_f / (cfg.epsilon0 * M)
        assert (rate * 0.02 / substeps >= 2.0) == broken
        res = consistent_samples(cfg, 0.5, 10.0, e0=0.01, steps=300, dt=0.02)
        tail = max(abs(r) for r in res[-50:])
        assert (tail > 0.05) if broken else (tail < 1e-9), (substeps, tail)
    assert NOMINAL.rotor_inertia * NOMINAL.gear_ratio == M


def raw_at(rate, **controller):
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw.pop("thresholds_file")
    raw["control_rate"] = rate
    for m in raw["modules"]:
        m.setdefault("controller", {}).update(controller)
    return raw


def test_a_scenario_at_100_hz_with_the_papers_lambda_is_refused():
    with pytest.raises(ConfigError, match=r"modules\[0\]\.controller\.lam \* \(1/control_rate"
                                          r"\) = 1\.0 must be < 1"):
        scenario.from_dict(raw_at(100))
    assert scenario.from_dict(raw_at(100, lam=12.5)).warnings == ()


def test_a_marginal_scenario_loads_with_its_warnings(caplog):
    scen = scenario.from_dict(raw_at(100, lam=70.0))
    assert len(scen.warnings) == 3
    assert scen.warnings[1].startswith("modules[1].controller.lam * (1/control_rate) = 0.7")
    assert "modules[2].controller.lam" in caplog.text


def test_a_node_configuration_gets_the_same_rules():
    with pytest.raises(ConfigError, match=r"^controller\.lam \* \(1/control_rate\) = 1\.0"):
        build_node_setup({"control_rate": 100.0})
    setup = build_node_setup({"control_rate": 100.0, "controller.lam": 70.0})
    assert len(setup.warnings) == 1 and setup.control_period == 0.01
    assert setup.module.controller.lam == 70.0
    assert build_node_setup({}).warnings == ()


def test_node_trajectory_arrays_must_have_equal_lengths():
    with pytest.raises(ConfigError, match="trajectory.amplitudes, trajectory.omegas, "
                                          "trajectory.phases: need equal lengths, got 2, 1, 2"):
        build_node_setup({"trajectory.type": "sines", "trajectory.omegas": (1.0,)})
    setup = build_node_setup({"trajectory.type": "sines", "trajectory.amplitudes": (0.3,),
                              "trajectory.omegas": (2.0,), "trajectory.offset": 0.1})
    assert setup.trajectory(0.0)[0] == pytest.approx(0.1)
