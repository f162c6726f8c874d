"""Baselines (mrr_sim_bridge/baselines.py): the chain model, the momentum observer, the
baseline controllers, the evaluation loop (identical to runner.run for ours), the alarm
counting, the torque-sensor offset event and the isolation of the centralised code."""
from __future__ import annotations

import ast
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mrr_ftc_nodes.core.controller import AdaptiveController, nominal_theta
from mrr_ftc_nodes.core.params import ConfigError, ModuleConfig, NominalModel
from mrr_ftc_nodes.core.trajectory import SineTrajectory
from mrr_sim_bridge import baselines, runner, scenario
from mrr_sim_bridge.physics.chain import ChainPlant
from mrr_sim_bridge.physics.hardware import (
    ActuatorSpec,
    EncoderSpec,
    FrictionSpec,
    LinkSpec,
    ModuleHardware,
)
from test.unit.single_joint import SingleJoint

ROOT = Path(__file__).resolve().parents[2]
NO_FRICTION = FrictionSpec(0.0, 0.0, 0.0, 0.0)
IDEAL_ENCODER = EncoderSpec(counts_per_rev=0, velocity_filter_hz=0.0)
ZERO_FRICTION_NOMINAL = NominalModel(viscous=0.0, coulomb=0.0, static=0.0)


def hardware(friction=NO_FRICTION):
    masses, inertias, rotors = (8.0, 5.0, 4.0), (1.0, 0.8, 0.6), (0.4, 0.2, 0.1)
    return [ModuleHardware(f"m{i + 1}", LinkSpec(masses[i], 1.0, 0.5, inertias[i]),
                           ActuatorSpec(rotors[i], 10.0, friction), encoder=IDEAL_ENCODER)
            for i in range(3)]


def sec5(*overrides, duration=1.0):
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw["duration"] = duration
    for key, value in overrides:
        raw[key] = value
    return raw


# --------------------------------------------------------------------------- model and GMO
@pytest.mark.parametrize("gravity", [False, True])
def test_chain_model_reproduces_the_plant_mass_matrix(gravity):
    hw = hardware()
    plant = ChainPlant(hw, gravity=gravity, physics_dt=5e-4)
    plant.set_payload_mass(1.5)
    model = baselines.ChainModel(hw, gravity=gravity, payload_mass=1.5)
    rng = np.random.default_rng(0)
    try:
        for _ in range(5):
            q = rng.uniform(-2.0, 2.0, 3).tolist()
            np.testing.assert_allclose(model.mass_matrix(q), plant.mass_matrix(q), rtol=1e-12)
            np.testing.assert_allclose(model.mass_rows(q), plant.mass_matrix(q), rtol=1e-12)
    finally:
        plant.close()
        model.close()


def _gmo_run(fault_joint=None, k_tau=0.5, gravity=False, rate=1000.0, duration=1.0):
    """Friction-free chain, smooth open-loop commands, GMO with the exact model."""
    hw = hardware()
    dt, substeps = 1.0 / rate, round(2000.0 / rate)
    plant = ChainPlant(hw, gravity=gravity, physics_dt=dt / substeps)
    model = baselines.ChainModel(hw, gravity=gravity)
    gmo = baselines.MomentumObserver(model, [ZERO_FRICTION_NOMINAL] * 3, gain=50.0)
    applied = [0.0] * 3
    r_hist, u_hist, t_hist = [], [], []
    try:
        for k in range(int(duration * rate) + 1):
            t = k * dt
            if fault_joint is not None and t >= 0.5:
                plant.set_actuator_effectiveness(fault_joint, k_tau)
            q, qdot, _ = plant.true_state()
            r_hist.append(list(gmo.update(dt, q, qdot, applied)))
            u = [8.0 * math.sin(3.0 * t), -4.0 * math.cos(2.0 * t), 2.0 * math.sin(5.0 * t + 1)]
            u_hist.append(applied)
            t_hist.append(t)
            plant.apply_commands(u)
            plant.advance(substeps)
            applied = u
    finally:
        plant.close()
        model.close()
    return np.array(t_hist), np.array(r_hist), np.array(u_hist)


@pytest.mark.parametrize("gravity", [False, True])
def test_momentum_observer_is_quiet_with_an_exact_model(gravity):
    _, r, u = _gmo_run(gravity=gravity)
    scale = 10.0 * np.max(np.abs(u))  # joint-side torque of the commands, gamma = 10
    assert np.max(np.abs(r)) < 0.01 * scale


@pytest.mark.parametrize("rate", [1000.0, 200.0])
def test_momentum_observer_isolates_a_fault_and_estimates_the_lost_torque(rate):
    """With an exact model r is the lost joint torque gamma (K_tau - 1) tau_c through the
    first-order filter K_O/(s + K_O) of the printed form, on the faulted joint only."""
    t, r, u = _gmo_run(fault_joint=1, rate=rate)
    dt, gain = 1.0 / rate, 50.0
    lost = np.where(np.concatenate([[False], t[:-1] >= 0.5]), 10.0 * (0.5 - 1.0) * u[:, 1], 0.0)
    expected = np.zeros_like(t)
    for k in range(1, t.size):           # the held command over [t_k-1, t_k] is u[k]
        expected[k] = expected[k - 1] + gain * dt * (lost[k] - expected[k - 1])
    scale = np.max(np.abs(lost))
    assert scale > 10.0
    assert np.max(np.abs(r[:, 1] - expected)) < 0.01 * scale
    late = t >= 0.7                      # 10 time constants after the fault
    assert np.max(np.abs(r[late, 1] - lost[late])) < 0.15 * scale   # the filter's lag only
    assert np.max(np.abs(r[:, [0, 2]])) < 0.001 * scale
    assert np.max(np.abs(r[t <= 0.5])) < 0.001 * scale


def test_momentum_observer_numpy_path_matches_python_path(monkeypatch):
    _, r_py, _ = _gmo_run(fault_joint=2, duration=0.8)
    monkeypatch.setattr(baselines.detectors, "PYTHON_UPTO", 0)
    _, r_np, _ = _gmo_run(fault_joint=2, duration=0.8)
    np.testing.assert_allclose(r_np, r_py, rtol=1e-9, atol=1e-9)


def test_momentum_observer_rejects_a_bad_gain():
    model = baselines.ChainModel(hardware(), gravity=False)
    try:
        with pytest.raises(ConfigError, match="momentum_observer_gain"):
            baselines.MomentumObserver(model, [NominalModel()] * 3, gain=0.0)
    finally:
        model.close()


# --------------------------------------------------------------------------- controllers
def test_pd_is_eq_21_without_adaptation():
    cfg = baselines.frozen_config(ModuleConfig())
    assert cfg.controller.adaptation_rates == (0.0,) * 6
    ctrl = AdaptiveController(cfg.controller, cfg.nominal)
    for k in range(200):
        ctrl.update(1e-3, 0.01 * math.sin(k), 0.2, 50.0, 0.0, 0.1, 1.0)
    assert ctrl.theta_hat == list(nominal_theta(cfg.nominal))


def _hold(controller, plant, q_ref=0.5, seconds=6.0, dt=1e-3):
    traj = SineTrajectory((), offset=q_ref)
    for k in range(int(seconds / dt)):
        out = controller.update(dt, plant.q, plant.qdot, plant.tau_j, *traj(k * dt))
        plant.advance(out.tau_c, dt)
    return plant.q - q_ref


def test_pid_removes_the_steady_error_pd_leaves():
    """A constant load (G sin q) the nominal model does not know, and half the torque lost:
    the PD baseline keeps a steady error, the integral action removes it."""
    cfg = ModuleConfig()
    make = lambda: SingleJoint(gravity_load=300.0, k_tau=0.5)  # noqa: E731
    err_pd = _hold(AdaptiveController(baselines.frozen_config(cfg).controller, cfg.nominal),
                   make())
    err_pid = _hold(baselines.PIDController(cfg), make())
    assert abs(err_pd) > 1e-4
    assert abs(err_pid) < 0.01 * abs(err_pd)


def test_pid_default_gain_and_anti_windup():
    cfg = ModuleConfig()
    pid = baselines.PIDController(cfg)
    assert pid.k_i == pytest.approx(cfg.controller.k_d ** 2 / (4 * 0.4 * 10.0))
    out = pid.update(1e-3, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0)   # huge error: saturated
    assert out.saturated and abs(out.tau_c) == cfg.controller.torque_limit
    assert pid.integral == 0.0


def _ct_scenario(raw_overrides=(), duration=2.0):
    raw = sec5(duration=duration)
    raw.pop("thresholds_file")
    raw["events"] = []
    for m in raw["modules"]:
        m["actuator"]["friction"] = {"viscous": 0.0, "coulomb": 0.0, "static": 0.0,
                                     "stribeck": 0.0}
        m["nominal"].update(viscous=0.0, coulomb=0.0, static=0.0)
        m["encoder"] = {"counts_per_rev": 0, "velocity_filter_hz": 0.0}
        m["torque_sensor"]["noise_std"] = 0.0
    for key, value in raw_overrides:
        raw[key] = value
    return scenario.from_dict(raw)


def test_computed_torque_with_an_exact_model_tracks_and_decouples():
    """No friction, ideal sensors: the model is exact, so the error is what the sampling
    leaves; the stiffer default (k = lambda) tracks better than the matched gains."""
    scen = _ct_scenario()
    errs = {}
    for bw in (None, "matched"):
        trace = baselines.simulate(scen, "computed_torque", detectors=(),
                                   method=baselines.Method(controller="computed_torque",
                                                           computed_torque_bandwidth=bw))
        errs[bw] = float(np.max(np.abs(trace.q - trace.q_d)))
    assert errs[None] < 3e-6              # measured 2.6e-7
    assert errs[None] < errs["matched"] < 2e-5


def test_computed_torque_gains():
    scen = _ct_scenario()
    model = baselines.ChainModel([m.hardware for m in scen.modules], gravity=False)
    try:
        assert baselines.ComputedTorque(scen, model).k_list == [100.0] * 3
        matched = baselines.ComputedTorque(scen, model, "matched")
        m0 = np.diag(model.mass_matrix([0.0] * 3))
        np.testing.assert_allclose(matched.k_list, 10.0 * 100.0 / m0)
        assert baselines.ComputedTorque(scen, model, 7.0).k_list == [7.0] * 3
    finally:
        model.close()


# --------------------------------------------------------------------------- loop and detectors
def test_evaluation_loop_reproduces_runner_run_for_ours():
    """The loop the baselines run in is runner.run's: identical signals for our method."""
    raw = sec5(("events", [{"t": 0.5, "module": "m1", "actuator_effectiveness": 0.5}]))
    scen = scenario.from_dict(raw)
    rec = runner.run(scen).recorder
    trace = baselines.simulate(scen, "ours")
    for i, name in enumerate(scen.names):
        for key, arr in (("q", trace.q), ("q_d", trace.q_d), ("residual", trace.residuals["ours"]),
                         ("tau_c", trace.tau_c), ("tau_s", trace.tau_s), ("k_hat", trace.k_hat),
                         ("fault", trace.ours_fault)):
            np.testing.assert_array_equal(arr[:, i], rec.series(name, key), err_msg=key)
    np.testing.assert_array_equal(trace.residuals["tracking_error"], trace.q - trace.q_d)


def test_paper_observer_is_the_literal_reading():
    cfg = ModuleConfig()
    obs = baselines.PaperObserver(cfg).observer.config
    assert (obs.sign_width, obs.substeps) == (0.0, 1)
    assert (obs.k1, obs.k2, obs.rho_f, obs.epsilon0) == (
        cfg.observer.k1, cfg.observer.k2, cfg.observer.rho_f, cfg.observer.epsilon0)


def test_alarm_episodes_and_latched_flag():
    t = np.arange(0.0, 10.0, 0.01)
    r = np.zeros_like(t)
    r[(t > 1.0) & (t < 1.2)] = 2.0
    r[(t > 1.5) & (t < 1.6)] = -2.0      # 0.3 s later: the same episode
    r[(t > 4.0) & (t < 4.1)] = 2.0       # after > 1 s below: a new one
    assert baselines.alarm_episodes(t, r, 1.0) == pytest.approx([1.01, 4.01])
    assert baselines.alarm_episodes(t, r, 1.0, mask=t >= 3.0) == pytest.approx([4.01])
    assert baselines.alarm_episodes(t, r, 3.0) == []
    flag = baselines.latched_flag(t, r, 1.0, arm_delay=1.1)
    assert flag[t < 1.1].max() == 0.0 and flag[t >= 1.11].min() == 1.0


# --------------------------------------------------------------------------- scenario hooks
def test_an_evaluation_block_runs_through_the_baselines_not_the_runner(tmp_path):
    raw = sec5(("evaluation", {"controller": "pid", "detector": "gmo",
                               "thresholds": {"m1": 60.0, "m2": 60.0, "m3": 60.0}}))
    with pytest.raises(ConfigError, match="evaluation: this scenario names a baseline"):
        runner.run(scenario.from_dict(raw))
    result = baselines.run(scenario.from_dict(raw), tmp_path, plots=False)
    assert result.metrics["controller"] == "pid" and result.metrics["detector"] == "gmo"
    assert result.metrics["m1"]["threshold_rad_s"] == 60.0
    assert (tmp_path / "metrics.json").exists()
    raw["evaluation"].pop("thresholds")
    with pytest.raises(ConfigError, match=r"evaluation.thresholds.m1: required"):
        baselines.run(scenario.from_dict(raw))
    raw["evaluation"]["controller"] = "lqr"
    with pytest.raises(ConfigError, match="evaluation.controller"):
        scenario.from_dict(raw)


def test_torque_sensor_offset_event_shifts_the_sensor():
    raw = sec5(("events", [{"t": 0.5, "module": "m2", "torque_sensor_offset": 3.0}]),
               duration=1.0)
    for m in raw["modules"]:
        m["torque_sensor"]["noise_std"] = 0.0
    raw.pop("thresholds_file")
    drift = runner.run(scenario.from_dict(raw)).recorder
    raw["events"] = []
    clean = runner.run(scenario.from_dict(raw)).recorder
    t = clean.times
    step = drift.series("m2", "tau_s") - clean.series("m2", "tau_s")
    assert np.max(np.abs(step[t < 0.5])) == 0.0
    # tau_s = (tau_J - mu)/eta: the sensor reads 3 N m less at the switch (the loop then
    # reacts, so only the first sample is exact)
    assert step[np.searchsorted(t, 0.5)] == pytest.approx(-3.0, abs=1e-9)
    raw["events"] = [{"t": 0.5, "module": "m2", "torque_sensor_offset": 3.0,
                      "actuator_effectiveness": 0.5}]
    with pytest.raises(ConfigError, match="events\\[0\\]: an event needs either"):
        scenario.from_dict(raw)


def test_plant_offset_setter_validates():
    plant = ChainPlant(hardware(), gravity=False, physics_dt=5e-4)
    try:
        plant.set_torque_sensor_offset(0, 1.25)
        with pytest.raises(ValueError, match="index"):
            plant.set_torque_sensor_offset(7, 1.0)
        with pytest.raises(ValueError, match="finite"):
            plant.set_torque_sensor_offset(0, math.nan)
    finally:
        plant.close()


# --------------------------------------------------------------------------- isolation
def test_centralised_baselines_are_not_reachable_from_the_core():
    for path in sorted((ROOT / "mrr_ftc_nodes/core").glob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module:
                assert not node.module.startswith("mrr_sim_bridge"), path
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith("mrr_sim_bridge") for a in node.names), path
    code = ("import sys, mrr_ftc_nodes.core.module; "
            "print(any(m.startswith('mrr_sim_bridge') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
