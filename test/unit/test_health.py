"""K_tau estimator: converges on a closed loop, follows a fault after restart, stays bounded,
ignores a stuck joint, reads true once re-centred on a healthy fit."""
import dataclasses
import math

import numpy as np
import pytest

from mrr_ftc_nodes.core import health
from mrr_ftc_nodes.core.controller import AdaptiveController
from mrr_ftc_nodes.core.health import EffectivenessEstimator
from mrr_ftc_nodes.core.params import ControllerConfig, HealthConfig, NominalModel
from mrr_ftc_nodes.core.trajectory import paper_sec5
from test.unit.single_joint import SingleJoint

DT = 0.001


def closed_loop(seconds, fault_at, k_after, restart_on_fault=True, gravity_load=100.0,
                lost_every=0, plant_coulomb=1.0, recentre_at=None, readings=False):
    """The estimator on a controlled single joint; with ``lost_every`` every that many-th
    sample is lost: neither the controller nor the estimator sees it (the command is held
    over two periods, the next update's dt is two periods). ``recentre_at``: the time at
    which the reported reading is re-centred on the healthy fit (as self-commissioning
    does); ``readings``: the detector's reading too, as a fourth column."""
    plant = SingleJoint(gravity_load=gravity_load, coulomb=plant_coulomb)
    nominal = NominalModel()
    ctrl = AdaptiveController(ControllerConfig(), nominal)
    est = EffectivenessEstimator(HealthConfig(), nominal, 100.0, DT)
    traj = paper_sec5()
    tau_applied = 0.0
    history = []
    dt = DT
    for k in range(int(seconds / DT)):
        t = k * DT
        if t >= fault_at and plant.k_tau != k_after:
            plant.k_tau = k_after
            if restart_on_fault:
                est.restart()
        if lost_every and k % lost_every == lost_every - 1:
            plant.advance(tau_applied, DT)                  # the command held
            dt += DT
            continue
        if recentre_at is not None and t >= recentre_at:
            est.recentre_on_healthy()
            recentre_at = None
        k_hat = est.update(dt, plant.qdot, plant.tau_j, tau_applied)
        dt = DT
        history.append((t, k_hat, plant.k_tau, est.detection_k_hat) if readings
                       else (t, k_hat, plant.k_tau))
        out = ctrl.update(DT, plant.q, plant.qdot, plant.tau_j, *traj(t))
        tau_applied = out.tau_c
        plant.advance(out.tau_c, DT)
    return history


def worst_error(history, t0, t1):
    return max(abs(k_hat - k) for t, k_hat, k in history if t0 <= t < t1)


def test_estimates_effectiveness_before_and_after_a_fault():
    history = closed_loop(16.0, fault_at=8.0, k_after=0.4)
    assert worst_error(history, 3.0, 8.0) < 0.05
    assert worst_error(history, 10.0, 16.0) < 0.05     # within 2 s of the change


def test_lost_samples_do_not_bias_the_estimate():
    # one sample in 20 lost (5 %): the filters step over the two periods that passed
    history = closed_loop(8.0, fault_at=99.0, k_after=1.0, lost_every=20)
    assert worst_error(history, 3.0, 8.0) < 0.05


def test_a_friction_the_nominal_model_misses_biases_the_estimate_until_recentred():
    """A weak link load and three times the nominal Coulomb friction (a module in a chain
    its data sheet does not describe): the healthy estimate reads low, and a K_tau = 0.8
    fault lower still. Its reported reading re-centred on the healthy fit at 4 s, both read
    true."""
    kwargs = dict(fault_at=8.0, k_after=0.8, gravity_load=5.0, plant_coulomb=3.0)
    biased = closed_loop(16.0, **kwargs)
    assert worst_error(biased, 5.0, 8.0) > 0.15 and worst_error(biased, 13.0, 16.0) > 0.1
    recentred = closed_loop(16.0, recentre_at=4.0, **kwargs)
    assert worst_error(recentred, 5.0, 8.0) < 0.02
    assert worst_error(recentred, 13.0, 16.0) < 0.01


def test_recentring_moves_only_the_reported_reading_at_most_its_clip_and_is_resumed():
    nominal = NominalModel()
    est = EffectivenessEstimator(HealthConfig(), nominal, 100.0, DT)
    est._info[0, 0] += 1e6          # data that say K_tau = 0.5 with a 100 N m offset
    est._vec = est._info @ (est._p0 + np.array([-0.5, 0, 0, 0, 0, 100.0]))
    est.p = np.linalg.solve(est._info, est._vec)
    before = est.p.copy()
    est.recentre_on_healthy()
    c_std = HealthConfig().equation_noise / math.sqrt(est._prior[5, 5])
    assert est.centre[5] == pytest.approx(health.RECENTRE_CLIP * c_std)
    assert est.centre[0] == 1.0
    assert est.p.tolist() == before.tolist()            # the detector's reading unmoved
    assert est.detection_k_hat == pytest.approx(0.5)
    resumed = EffectivenessEstimator(HealthConfig(), nominal, 100.0, DT)
    resumed.load_state(est.state())
    assert resumed.k_hat == est.k_hat and resumed.detection_k_hat == est.detection_k_hat
    resumed.restart()
    resumed.update(DT, 0.5, 1.0, 1.0)      # a restart keeps the re-centred prior
    assert resumed.centre.tolist() == est.centre.tolist()
    old = {k: v for k, v in est.state().items() if k != "centre"}   # saved before centre
    resumed.load_state(old)
    assert resumed.k_hat == resumed.detection_k_hat


def test_the_two_readings_are_one_before_recentring_and_the_detectors_never_moves():
    kwargs = dict(fault_at=6.0, k_after=0.6, gravity_load=5.0, plant_coulomb=3.0,
                  readings=True)
    plain = closed_loop(9.0, **kwargs)
    assert all(k == d for _, k, _, d in plain)
    recentred = closed_loop(9.0, recentre_at=4.0, **kwargs)
    assert [d for *_, d in recentred] == [d for *_, d in plain]      # bit for bit
    assert any(k != d for t, k, _, d in recentred if 4.0 < t < 6.0)


def test_pure_inertia_load_leaves_k_tau_to_the_prior():
    """Documented limit: with tau_J proportional to qddot, K_tau and M trade off along a
    direction the data do not see, so the estimate is off (here by more than 0.1)."""
    history = closed_loop(8.0, fault_at=99.0, k_after=1.0, gravity_load=0.0)
    assert worst_error(history, 3.0, 8.0) > 0.1


def test_estimate_stays_in_its_physical_range():
    history = closed_loop(12.0, fault_at=4.0, k_after=0.1, restart_on_fault=False)
    assert all(0.0 <= k_hat <= 1.5 for _, k_hat, _ in history)


def stop_then_reverse(stick_speed):
    """Exact motor-equation data (K_tau = 0.4) of a joint that slows to a stop, sticks for
    0.1 s while the controller swings its command through zero (its measured velocity a hair
    above zero, so the sign still says "forward"), then moves backward. Returns the estimate
    before the stop and its extremes over the stop and the second after it."""
    nominal = NominalModel()
    config = dataclasses.replace(HealthConfig(), stick_speed=stick_speed)
    est = EffectivenessEstimator(config, nominal, nominal.stribeck, DT)
    inertia = nominal.rotor_inertia * nominal.gear_ratio
    k_tau, stop, go = 0.4, 3.0, 3.1

    def command(qdot, qddot, load):       # the tau_c that satisfies eq. (6) exactly
        s = math.copysign(1.0, qdot)
        stribeck = math.exp(-nominal.stribeck * qdot * qdot)
        friction = nominal.viscous * qdot + (nominal.coulomb + nominal.static * stribeck) * s
        return (inertia * qddot + friction + load) / k_tau

    before, after, tau_c_at_stop = [], [], 0.0
    for k in range(int(4.0 / DT)):
        t = k * DT
        load = 2.0 + 0.5 * math.sin(3.0 * t)    # eta tau_s / gamma, eta = 1, mu = 0
        if stop <= t < go:
            qdot = 1e-5
            tau_c = tau_c_at_stop * (1.0 - 2.0 * (t - stop) / (go - stop))
        else:
            w, t0 = (1.0, stop) if t < stop else (-1.0, go)
            qdot = w * 0.6 * (1.0 - math.cos(5.0 * (t - t0))) + 1e-5
            tau_c = command(qdot, w * 3.0 * math.sin(5.0 * (t - t0)), load)
            tau_c_at_stop = tau_c if t < stop else tau_c_at_stop
        k_hat = est.update(DT, qdot, load * nominal.gear_ratio, tau_c)
        (before if t < stop else after).append(k_hat)
    return before[-1], min(after), max(after)


def test_a_stuck_joint_does_not_move_the_estimate():
    k_before, low, high = stop_then_reverse(stick_speed=HealthConfig().stick_speed)
    assert abs(k_before - 0.4) < 0.01
    assert k_before - 0.01 < low and high < k_before + 0.01


def test_without_the_stick_guard_a_stop_pulls_the_estimate_down():
    """Why the guard exists: the stuck samples alone drag the estimate far from 0.4."""
    k_before, low, _ = stop_then_reverse(stick_speed=0.0)
    assert abs(k_before - 0.4) < 0.01
    assert low < 0.2
