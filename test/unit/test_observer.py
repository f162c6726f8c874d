"""Velocity observer, eqs. (34)-(38): designed error decay, fault forcing, the sign reading."""
import math

import pytest

from mrr_ftc_nodes.core.observer import VelocityObserver
from mrr_ftc_nodes.core.params import NominalModel, ObserverConfig

NOMINAL = NominalModel(viscous=1.5, coulomb=1.0, static=3.5, stribeck=100.0)
M = NOMINAL.rotor_inertia * NOMINAL.gear_ratio


def consistent_samples(observer_cfg, qdot, tau_c, *, k_tau=1.0, steps=2000, dt=0.001,
                       e0=0.0):
    """Constant-velocity motion whose motor equation holds with effectiveness k_tau."""
    obs = VelocityObserver(observer_cfg, NOMINAL)
    friction = NOMINAL.viscous * qdot + (NOMINAL.coulomb + NOMINAL.static
                                         * math.exp(-NOMINAL.stribeck * qdot ** 2))
    tau_j = NOMINAL.gear_ratio * (k_tau * tau_c - friction)      # qddot = 0
    obs.update(dt, qdot, tau_j, tau_c)
    obs.v += e0
    return [obs.update(dt, qdot, tau_j, tau_c) for _ in range(steps)]


def test_residual_decays_at_the_designed_linear_rate():
    cfg = ObserverConfig(sign_width=0.1, substeps=20)
    e0 = 0.01                    # inside both boundary layers: linear error dynamics (40)
    res = consistent_samples(cfg, 0.5, 10.0, e0=e0, steps=100)
    rate = cfg.k1 + cfg.k2 / cfg.sign_width + cfg.rho_f / (cfg.epsilon0 * M)
    h = 0.001 / cfg.substeps
    for k in (10, 30, 60):
        t = (k + 1) * 0.001
        # the continuous law, up to the Euler sub-step error (0.3 % of the rate here) ...
        assert res[k] == pytest.approx(e0 * math.exp(-rate * t), rel=0.03)
        # ... and exactly the discrete one
        assert res[k] == pytest.approx(e0 * (1 - rate * h) ** ((k + 1) * cfg.substeps),
                                       rel=1e-6)


def test_residual_stays_zero_without_fault_and_shows_the_lost_torque_with_one():
    cfg = ObserverConfig()
    healthy = consistent_samples(cfg, 0.5, 10.0)
    assert max(abs(r) for r in healthy) < 1e-9
    faulty = consistent_samples(cfg, 0.5, 10.0, k_tau=0.5)
    # eq. (40) with the fault forcing (K - 1) tau_c / M, in the linear region of both layers:
    rate = cfg.k1 + cfg.k2 / cfg.sign_width + cfg.rho_f / (cfg.epsilon0 * M)
    expected = 0.5 * 10.0 / M / rate
    assert faulty[-1] == pytest.approx(expected, rel=0.01)


def test_literal_sign_reading_absorbs_a_fault_below_k2_times_m():
    """Read as sign, K_2 sat(e) cancels any forcing below K_2 + rho_F/M: the residual stays
    at the chattering level K_2 dt instead of showing the fault."""
    literal = ObserverConfig(sign_width=0.0, substeps=1)
    forcing = 0.5 * 30.0 / M                       # 3.75 rad/s^2 < K_2 = 10 rad/s^2
    assert forcing < literal.k2
    fault_free = consistent_samples(literal, 0.5, 30.0)
    faulty = consistent_samples(literal, 0.5, 30.0, k_tau=0.5)
    chatter = literal.k2 * 0.001
    assert max(abs(r) for r in faulty[100:]) < 1.5 * chatter
    assert max(abs(r) for r in fault_free[100:]) < 1.5 * chatter   # indistinguishable
    layered = consistent_samples(ObserverConfig(), 0.5, 30.0, k_tau=0.5)
    assert abs(layered[-1]) > 2.5 * chatter
