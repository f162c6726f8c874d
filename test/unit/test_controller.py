"""Adaptive controller, eqs. (20)-(23): laws, projection, saturation, closed-loop tracking."""
import math
import random

import pytest

from mrr_ftc_nodes.core.controller import AdaptiveController, boundary_sat, nominal_theta
from mrr_ftc_nodes.core.params import ControllerConfig, NominalModel
from mrr_ftc_nodes.core.trajectory import paper_sec5
from test.unit.single_joint import SingleJoint


def test_boundary_sat_is_sign_without_width_and_linear_inside():
    assert [boundary_sat(x, 0.0) for x in (-2.0, 0.0, 3.0)] == [-1, 0, 1]
    assert boundary_sat(0.05, 0.1) == pytest.approx(0.5)
    assert boundary_sat(-0.3, 0.1) == -1.0


def test_command_is_eq_21_with_the_nominal_estimate():
    cfg = ControllerConfig(adaptation_rates=(0.0,) * 6, friction_velocity="measured",
                           friction_sign_width=0.0)
    ctrl = AdaptiveController(cfg, NominalModel())
    q, qdot, tau_s, q_d, qdot_d, qddot_d = 0.01, 0.2, 50.0, 0.0, 0.1, 1.0
    out = ctrl.update(0.001, q, qdot, tau_s, q_d, qdot_d, qddot_d)
    lam = cfg.lam
    q_r = (qdot - qdot_d) + lam * (q - q_d)
    qdot_a, qddot_a = qdot_d - lam * (q - q_d), qddot_d - lam * (qdot - qdot_d)
    m, b, fc, fs, kappa, l_ = nominal_theta(NominalModel())
    expected = (m * qddot_a + b * qdot_a + fc + fs * math.exp(-cfg.stribeck * qdot ** 2)
                + kappa * tau_s + l_ - cfg.k_d * q_r
                - cfg.rho * max(-1, min(1, q_r / cfg.epsilon)))
    assert out.q_r == pytest.approx(q_r)
    assert out.tau_c == pytest.approx(expected)


def test_adaptation_moves_against_q_r_and_stays_inside_projection_bounds():
    cfg = ControllerConfig(adaptation_rates=(1e6,) * 6)
    ctrl = AdaptiveController(cfg, NominalModel())
    rng = random.Random(1)
    for _ in range(2000):
        ctrl.update(0.001, rng.uniform(-1, 1), rng.uniform(-5, 5), rng.uniform(-200, 200),
                    0.0, 0.0, rng.uniform(-5, 5))
        for v, lo, hi in zip(ctrl.theta_hat, cfg.theta_min, cfg.theta_max, strict=True):
            assert lo <= v <= hi
    ctrl = AdaptiveController(ControllerConfig(adaptation_rates=(0, 0, 0, 0, 0, 1.0)),
                              NominalModel())
    before = ctrl.theta_hat[5]
    ctrl.update(0.001, 0.001, 0.0, 0.0, 0.0, 0.0, 0.0)      # q_r > 0: eq. (22) lowers l
    assert ctrl.theta_hat[5] < before


def test_saturated_command_is_limited_and_freezes_adaptation():
    cfg = ControllerConfig(torque_limit=5.0)
    ctrl = AdaptiveController(cfg, NominalModel())
    before = list(ctrl.theta_hat)
    out = ctrl.update(0.001, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert out.saturated and out.tau_c == 5.0
    assert ctrl.theta_hat == before


def run_loop(plant, ctrl, seconds, dt=0.001, fault_at=None, k_after=1.0):
    traj = paper_sec5()
    errors = []
    for k in range(int(seconds / dt)):
        t = k * dt
        if fault_at is not None and t >= fault_at:
            plant.k_tau = k_after
        q_d, qdot_d, qddot_d = traj(t)
        out = ctrl.update(dt, plant.q, plant.qdot, plant.tau_j, q_d, qdot_d, qddot_d)
        errors.append((t, abs(plant.q - q_d)))
        plant.advance(out.tau_c, dt)
    return errors


def test_tracks_and_tolerates_an_actuator_fault_on_a_single_joint():
    plant = SingleJoint()
    ctrl = AdaptiveController(ControllerConfig(), NominalModel())
    errors = run_loop(plant, ctrl, 20.0, fault_at=8.0, k_after=0.4)
    before = max(e for t, e in errors if 2.0 < t < 8.0)
    transient = max(e for t, e in errors if 8.0 <= t < 12.0)
    late = max(e for t, e in errors if t >= 16.0)
    assert before < 5e-4
    assert transient > before            # the fault does show in the tracking error ...
    assert late < 0.5 * transient        # ... and the adaptation brings it back down
    assert ctrl.theta_hat[0] > 1.5 * nominal_theta(NominalModel())[0]   # theta = theta/K grew
