"""Behaviour of the ROS-free chain physics (mrr_sim_bridge.physics): energy, torque sensor,
closed-form 2R dynamics, payload, faults, brake, friction sticking, encoder, validation."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pybullet
import pytest
from pybullet_utils.bullet_client import BulletClient

from mrr_sim_bridge.physics.chain import ChainPlant
from mrr_sim_bridge.physics.client import GRAVITY
from mrr_sim_bridge.physics.hardware import (
    ActuatorSpec,
    EncoderSpec,
    FrictionSpec,
    LinkSpec,
    ModuleHardware,
    SensorSample,
    TorqueSensorSpec,
)

# Section V set-up.
MASS, INERTIA, ROTOR = (8.0, 5.0, 4.0), (1.0, 0.8, 0.6), (0.4, 0.2, 0.1)
GAMMA = 10.0
FRICTION = FrictionSpec(viscous=1.5, coulomb=1.0, static=3.5, stribeck=100.0)
NO_FRICTION = FrictionSpec(0.0, 0.0, 0.0, 0.0)
IDEAL_ENCODER = EncoderSpec(counts_per_rev=0, velocity_filter_hz=0.0)


def modules(n=3, friction=FRICTION, sensor=None, encoder=IDEAL_ENCODER):
    sensor = sensor or TorqueSensorSpec()
    return [ModuleHardware(f"m{i}", LinkSpec(MASS[i % 3], 1.0, 0.5, INERTIA[i % 3]),
                           ActuatorSpec(ROTOR[i % 3], GAMMA, friction), sensor, encoder)
            for i in range(n)]


@pytest.fixture
def plants():
    made = []

    def make(hardware, **kw):
        kw.setdefault("gravity", False)
        kw.setdefault("physics_dt", 1e-3)
        plant = ChainPlant(hardware, **kw)
        made.append(plant)
        return plant

    yield make
    for plant in made:
        plant.close()


def rotor_matrix(hw):
    n = len(hw)
    m = np.zeros((n, n))
    for i, mod in enumerate(hw):
        a = np.zeros(n)
        a[:i] = 1.0
        a[i] = mod.actuator.gear_ratio
        m += mod.actuator.rotor_inertia * np.outer(a, a)
    return m


def record(plant, n_steps, commands, events=None):
    """States before/after every step and tau_J after it: (q[k], v[k], tau_J[k+1])."""
    qs, vs, taus = [], [], []
    for k in range(n_steps):
        if events and k in events:
            events[k](plant)
        q, v, _ = plant.true_state()
        qs.append(q)
        vs.append(v)
        plant.apply_commands(commands(k))
        plant.step()
        taus.append(plant.true_state()[2])
    q, v, _ = plant.true_state()
    qs.append(q)
    vs.append(v)
    return np.array(qs), np.array(vs), np.array(taus)


def mid_step(qs, vs, k, h):
    """Evaluation point of step k (documented): q + h/2 v, v + h/2 a_prev (a_prev = 0 at rest)."""
    a_prev = (vs[k] - vs[k - 1]) / h
    a_prev[vs[k] == 0.0] = 0.0
    return qs[k] + 0.5 * h * vs[k], vs[k] + 0.5 * h * a_prev


# ---------------------------------------------------------------------------- 1. energy
@pytest.mark.parametrize("gravity", [False, True])
def test_energy_conserved_without_friction_and_torque(plants, gravity):
    """Leapfrog with mid-step Coriolis: energy error O(h²), no secular drift. Measured 2e-6 of
    the initial kinetic energy over 8 s at 1 ms (gravity on; 2e-8 off); 2e-5 leaves 10x margin,
    while a first-order scheme (semi-implicit Euler: ~1e-2) fails. Halving h must cut the error
    by about 4 (measured 4.0)."""
    rng = np.random.default_rng(3)
    q0 = rng.uniform(-1.0, 1.0, 3).tolist()
    v0 = rng.uniform(-1.5, 1.5, 3).tolist()
    errors = {}
    for h in (1e-3, 5e-4):
        plant = plants(modules(friction=NO_FRICTION), gravity=gravity, physics_dt=h, q0=q0,
                       qdot0=v0)
        e0, k0 = plant.energy(), plant.kinetic_energy()
        worst = 0.0
        steps_per_sample = round(0.01 / h)
        for _ in range(round(8.0 / 0.01)):
            plant.advance(steps_per_sample)
            worst = max(worst, abs(plant.energy() - e0))
        assert all(math.isfinite(x) for x in plant.true_state()[0])
        errors[h] = worst / k0
    assert errors[1e-3] < 2e-5, errors
    assert errors[1e-3] / errors[5e-4] > 3.0, errors


def test_energy_includes_rotors_and_gravity(plants):
    hw = modules(friction=NO_FRICTION)
    plant = plants(hw, gravity=True, q0=[0.0, 0.0, 0.0], qdot0=[1.0, 0.0, 0.0])
    # Arm straight along x: joint-1 inertia of the links + all rotors turning with joint 1.
    links = sum(m + i_c + 0.0 for m, i_c in zip(
        [MASS[0] * 0.25, MASS[1] * 1.5 ** 2, MASS[2] * 2.5 ** 2], INERTIA, strict=True))
    rotors = ROTOR[0] * GAMMA ** 2 + ROTOR[1] + ROTOR[2]
    assert plant.kinetic_energy() == pytest.approx(0.5 * (links + rotors), rel=1e-9)
    assert plant.potential_energy() == pytest.approx(0.0, abs=1e-12)
    up = plants(hw, gravity=True, q0=[math.pi / 2, 0.0, 0.0])
    assert up.potential_energy() == pytest.approx(
        GRAVITY * (MASS[0] * 0.5 + MASS[1] * 1.5 + MASS[2] * 2.5), rel=1e-12)


# ---------------------------------------------------------------------------- 2. torque sensor
@pytest.mark.parametrize(("n", "gravity"), [(3, False), (3, True), (8, True), (12, True)])
def test_torque_sensor_equals_link_side_inverse_dynamics(plants, tmp_path, n, gravity):
    """tau_J,k = [M_link q_dd + bias]_k + sum_{i>k} I_mi a_i.q_dd, from an independent pybullet
    client, at every step (including friction holding joints at rest and a brake engaging on a
    moving joint)."""
    hw = modules(n)
    h = 1e-3
    plant = plants(hw, gravity=gravity, physics_dt=h, qdot0=[0.8] * n)
    rng = np.random.default_rng(n)
    cmd = rng.uniform(-6.0, 6.0, (30, n))      # breakaway is 4.5 N·m: joints stick and slip
    def fastest(p):
        return int(np.argmax(np.abs(p.true_state()[1])))

    brake = {1000: lambda p: p.set_joint_locked(fastest(p), True)}   # brake a moving joint
    qs, vs, taus = record(plant, 1500, lambda k: cmd[k // 50], brake)
    assert np.any(vs[:1000] == 0.0), "no joint ever stuck: the stick path is not exercised"
    braked = int(np.argmax(np.abs(vs[1000])))
    assert vs[1000, braked] != 0.0 and np.all(vs[1001:, braked] == 0.0)

    urdf = tmp_path / "chain.urdf"
    urdf.write_text(plant.urdf)
    client = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        client.setGravity(0.0, -GRAVITY if gravity else 0.0, 0.0)
        body = client.loadURDF(str(urdf), useFixedBase=True,
                               flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        a_mat = np.zeros((n, n))
        for i in range(n):
            a_mat[i, :i] = 1.0
            a_mat[i, i] = GAMMA
        rotor = np.array([m.actuator.rotor_inertia for m in hw])
        for k in range(1, 1500):
            qdd = (vs[k + 1] - vs[k]) / h
            q_m, v_m = mid_step(qs, vs, k, h)
            link_side = np.array(client.calculateInverseDynamics(
                body, q_m.tolist(), v_m.tolist(), qdd.tolist()))
            rotor_acc = rotor * (a_mat @ qdd)           # I_mi a_i.q_dd
            expected = link_side + np.array([rotor_acc[j + 1:].sum() for j in range(n)])
            np.testing.assert_allclose(taus[k], expected, rtol=1e-7, atol=1e-7 * 100)
    finally:
        client.disconnect()


def test_torque_sensor_gain_offset_and_noise(plants):
    gain, offset = 0.9, 0.3
    ideal = plants(modules(), qdot0=[0.5, -0.4, 0.3], gravity=True)
    biased = plants(modules(sensor=TorqueSensorSpec(gain=gain, offset=offset)),
                    qdot0=[0.5, -0.4, 0.3], gravity=True)
    for p in (ideal, biased):
        p.apply_commands([3.0, -2.0, 1.0])
        p.advance(50)
    tau_j = np.array(ideal.true_state()[2])
    np.testing.assert_allclose(biased.true_state()[2], tau_j, rtol=1e-12, atol=1e-12)
    ideal_s = np.array([s.tau_s for s in ideal.read_sensors()])
    np.testing.assert_allclose(ideal_s, tau_j, rtol=0, atol=1e-12)
    biased_s = np.array([s.tau_s for s in biased.read_sensors()])
    np.testing.assert_allclose(gain * biased_s + offset, tau_j, rtol=1e-12, atol=1e-12)  # (8)

    noisy = [plants(modules(sensor=TorqueSensorSpec(gain, offset, noise_std=0.5)),
                    qdot0=[0.5, -0.4, 0.3], gravity=True, seed=s) for s in (7, 7, 8)]
    samples = []
    for p in noisy:
        p.apply_commands([3.0, -2.0, 1.0])
        p.advance(50)
        samples.append(np.array([[s.tau_s for s in p.read_sensors()] for _ in range(4000)]))
    clean = (tau_j - offset) / gain
    np.testing.assert_allclose(samples[0].mean(axis=0), clean, atol=4 * 0.5 / math.sqrt(4000))
    np.testing.assert_allclose(samples[0].std(axis=0), 0.5, rtol=0.05)
    np.testing.assert_array_equal(samples[0], samples[1])        # seeded per plant
    assert not np.array_equal(samples[0], samples[2])


# ---------------------------------------------------------------------------- 3. closed-form 2R
def two_link_model(q, v, hw, gravity):
    (m1, m2), (l1, _), (c1, c2), (i1, i2) = zip(
        *[(m.link.mass, m.link.length, m.link.com, m.link.inertia) for m in hw], strict=True)
    cos2, sin2 = math.cos(q[1]), math.sin(q[1])
    m11 = i1 + m1 * c1 ** 2 + i2 + m2 * (l1 ** 2 + c2 ** 2 + 2 * l1 * c2 * cos2)
    m12 = i2 + m2 * (c2 ** 2 + l1 * c2 * cos2)
    m22 = i2 + m2 * c2 ** 2
    mass = np.array([[m11, m12], [m12, m22]])
    hc = m2 * l1 * c2 * sin2
    coriolis = np.array([-hc * (2 * v[0] * v[1] + v[1] ** 2), hc * v[0] ** 2])
    g = GRAVITY if gravity else 0.0
    g12 = m2 * c2 * g * math.cos(q[0] + q[1])
    grav = np.array([(m1 * c1 + m2 * l1) * g * math.cos(q[0]) + g12, g12])
    return mass, coriolis + grav


def friction_force(spec, v):
    s = np.sign(v)
    return spec.viscous * v + (spec.coulomb + spec.static * np.exp(-spec.stribeck * v ** 2)) * s


@pytest.mark.parametrize("gravity", [False, True])
def test_two_link_matches_closed_form(plants, gravity):
    hw = modules(2)
    h = 1e-3
    rng = np.random.default_rng(11 + gravity)
    for _ in range(5):
        q0 = rng.uniform(-math.pi, math.pi, 2)
        v0 = rng.uniform(0.5, 2.0, 2) * rng.choice([-1.0, 1.0], 2)
        tau = rng.uniform(-20.0, 20.0, 2)
        k_tau = rng.uniform(0.3, 1.0, 2)
        plant = plants(hw, gravity=gravity, physics_dt=h, q0=q0.tolist(), qdot0=v0.tolist())
        for i in range(2):
            plant.set_actuator_effectiveness(i, float(k_tau[i]))
        plant.apply_commands(tau.tolist())
        qs, vs, _ = record(plant, 2, lambda k, tau=tau: tau.tolist())
        qdd = (vs[2] - vs[1]) / h
        q_m, v_m = mid_step(qs, vs, 1, h)
        mass, bias = two_link_model(q_m, v_m, hw, gravity)
        m_tot = mass + rotor_matrix(hw)
        np.testing.assert_allclose(plant.mass_matrix(q_m.tolist()), m_tot, rtol=1e-9, atol=1e-9)
        # Discretisation (documented): viscous trapezoidal, Coulomb/Stribeck at q_dot.
        d = np.diag([GAMMA * FRICTION.viscous] * 2)
        coulomb = friction_force(FRICTION, vs[1]) - FRICTION.viscous * vs[1]
        rhs = GAMMA * (k_tau * tau - coulomb) - d @ vs[1] - bias
        expected = np.linalg.solve(m_tot + 0.5 * h * d, rhs)
        np.testing.assert_allclose(qdd, expected, rtol=1e-8, atol=1e-8)
        # Continuous-time limit: the same state with a 100x smaller step.
        fine = plants(hw, gravity=gravity, physics_dt=h / 100, q0=q0.tolist(),
                      qdot0=v0.tolist())
        for i in range(2):
            fine.set_actuator_effectiveness(i, float(k_tau[i]))
        fine.apply_commands(tau.tolist())
        fine.step()
        mass0, bias0 = two_link_model(q0, v0, hw, gravity)
        rhs0 = GAMMA * (k_tau * tau - friction_force(FRICTION, v0)) - bias0
        continuous = np.linalg.solve(mass0 + rotor_matrix(hw), rhs0)
        np.testing.assert_allclose(fine.last_acceleration(), continuous, rtol=2e-3, atol=2e-3)


# ---------------------------------------------------------------------------- 4. payload etc.
def tip_jacobian(q, lengths):
    theta = np.cumsum(q)
    jac = np.zeros((2, len(q)))
    for k in range(len(q)):
        for j in range(k, len(q)):
            jac[0, k] -= lengths[j] * math.sin(theta[j])
            jac[1, k] += lengths[j] * math.cos(theta[j])
    return jac


def test_payload_is_a_point_mass_at_the_tip(plants):
    hw2 = modules(2)
    plant2 = plants(hw2)
    q = [0.4, -1.1]
    mass, _ = two_link_model(q, [0.0, 0.0], hw2, False)
    np.testing.assert_allclose(plant2.mass_matrix(q), mass + rotor_matrix(hw2), atol=1e-9)

    plant = plants(modules(3), gravity=True, q0=[0.3, 0.5, -0.2])
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = rng.uniform(-math.pi, math.pi, 3).tolist()
        m0 = np.array(plant.mass_matrix(q))
        plant.set_payload_mass(2.5)
        jac = tip_jacobian(q, [1.0, 1.0, 1.0])
        np.testing.assert_allclose(np.array(plant.mass_matrix(q)) - m0, 2.5 * jac.T @ jac,
                                   rtol=1e-9, atol=1e-9)
        plant.set_payload_mass(0.0)
        np.testing.assert_allclose(plant.mass_matrix(q), m0, rtol=0, atol=1e-9)
    assert plant.payload_mass == 0.0

    # Static gravity load with a payload shows in the torque sensors (all brakes on).
    q0 = [0.3, 0.5, -0.2]
    plant.set_payload_mass(1.5)
    for i in range(3):
        plant.set_joint_locked(i, True)
    plant.advance(5)
    theta = np.cumsum(q0)
    x_joint = np.concatenate([[0.0], np.cumsum(np.cos(theta))])
    x_com = x_joint[:3] + 0.5 * np.cos(theta)
    expected = [GRAVITY * (sum(MASS[j] * (x_com[j] - x_joint[k]) for j in range(k, 3))
                           + 1.5 * (x_joint[3] - x_joint[k])) for k in range(3)]
    np.testing.assert_allclose(plant.true_state()[0], q0, rtol=0, atol=0)
    np.testing.assert_allclose(plant.true_state()[2], expected, rtol=1e-9)


def test_actuator_effectiveness_scales_applied_torque(plants):
    hw = [ModuleHardware("solo", LinkSpec(2.0, 0.5, 0.25, 0.05),
                         ActuatorSpec(0.01, 50.0, NO_FRICTION), TorqueSensorSpec(), IDEAL_ENCODER)]
    accel = {}
    for k_tau in (1.0, 0.5, 0.0):
        plant = plants(hw)
        plant.set_actuator_effectiveness(0, k_tau)
        plant.apply_commands([0.2])
        plant.step()
        accel[k_tau] = plant.last_acceleration()[0]
    expected = 50.0 * 0.2 / (0.05 + 2.0 * 0.25 ** 2 + 0.01 * 50.0 ** 2)
    assert accel[1.0] == pytest.approx(expected, rel=1e-12)
    assert accel[0.5] == pytest.approx(0.5 * expected, rel=1e-12)
    assert accel[0.0] == 0.0
    assert plant.actuator_effectiveness == [0.0]
    for bad in (1.5, -0.1, float("nan")):
        with pytest.raises(ValueError, match=r"actuator_effectiveness\[0\]"):
            plant.set_actuator_effectiveness(0, bad)
    with pytest.raises(ValueError, match="index"):
        plant.set_actuator_effectiveness(1, 0.5)


def test_locked_joint_stays_put(plants):
    plant = plants(modules(3), gravity=True, qdot0=[0.5, 1.0, -0.5])
    plant.advance(100)
    plant.set_joint_locked(1, True)
    plant.step()
    q_locked = plant.true_state()[0][1]
    assert plant.true_state()[1][1] == 0.0
    rng = np.random.default_rng(2)
    moved = np.zeros(3)
    q_start = np.array(plant.true_state()[0])
    for _ in range(200):
        plant.apply_commands(rng.uniform(-30.0, 30.0, 3).tolist())
        plant.advance(10)
        q, v, _ = plant.true_state()
        assert q[1] == q_locked and v[1] == 0.0
        moved = np.maximum(moved, np.abs(np.array(q) - q_start))
    assert moved[0] > 0.05 and moved[2] > 0.05
    assert plant.locked == [False, True, False]
    plant.set_joint_locked(1, False)
    plant.apply_commands([0.0, 30.0, 0.0])
    plant.advance(100)
    assert plant.true_state()[0][1] != q_locked


def with_brake(hw, brake_torque):
    return [dataclasses.replace(m, actuator=dataclasses.replace(m.actuator,
                                                                brake_torque=brake_torque))
            for m in hw]


def test_a_friction_brake_stops_a_moving_joint_at_a_bounded_torque_and_holds_it(plants):
    """brake_torque > 0: the joint decelerates over many steps (not in one), the coupling
    torque stays near the brake torque instead of the ideal lock's impulse, and once at rest
    the joint is held against a load below friction + brake and slips above it."""
    brake = 150.0
    peak = {}
    for torque in (brake, 0.0):
        plant = plants(with_brake(modules(3), torque), qdot0=[0.0, 2.0, 0.0])
        plant.set_joint_locked(1, True)
        steps_to_rest, tau_peak = None, 0.0
        for k in range(2000):
            plant.step()
            _, v, tau = plant.true_state()
            tau_peak = max(tau_peak, abs(tau[0]))
            if v[1] == 0.0 and steps_to_rest is None:
                steps_to_rest = k + 1
        peak[torque] = tau_peak
        assert plant.locked == [False, True, False]
        if torque == 0.0:
            assert steps_to_rest == 1                       # the ideal lock: one step
        else:
            assert 20 < steps_to_rest < 2000, steps_to_rest  # decelerated, then at rest
    # the proximal neighbour's coupling torque: bounded by the brake, not an impulse
    assert peak[brake] < 2.0 * brake < peak[0.0], peak
    plant = plants(with_brake(modules(3), brake))
    plant.set_joint_locked(1, True)
    cap = GAMMA * (FRICTION.coulomb + FRICTION.static) + brake      # joint side
    plant.apply_commands([0.0, 0.8 * cap / GAMMA, 0.0])               # below: held
    plant.advance(500)
    assert plant.true_state()[1][1] == 0.0
    plant.apply_commands([0.0, 1.3 * cap / GAMMA, 0.0])               # above: it slips
    plant.advance(50)
    assert plant.true_state()[1][1] > 0.0
    plant.set_joint_locked(1, False)                                  # released: free again
    assert plant.locked == [False, False, False]


def test_brake_torque_is_validated():
    hw = with_brake(modules(1), -1.0)
    with pytest.raises(ValueError, match=r"actuator.brake_torque: must be >= 0"):
        ChainPlant(hw, gravity=False, physics_dt=1e-3)


# ---------------------------------------------------------------------------- friction
@pytest.mark.parametrize("h", [1e-4, 1e-3])
def test_friction_brings_chain_to_exact_rest_without_chatter(plants, h):
    plant = plants(modules(3), physics_dt=h, qdot0=[0.5, -1.0, 1.5])
    per_ms = round(1e-3 / h)
    trace = []
    for _ in range(3000):
        plant.advance(per_ms)
        trace.append(plant.true_state()[1])
    trace = np.array(trace)
    assert np.all(np.isfinite(trace))
    assert np.all(trace[-1000:] == 0.0)        # exact rest, held by static friction
    for j in range(3):
        stop = np.argmax(trace[:, j] == 0.0)
        assert np.max(np.abs(trace[stop:, j])) < 1e-3, j


@pytest.mark.parametrize("h", [1e-4, 1e-3])
def test_breakaway_and_reversal_without_chatter(plants, h):
    hw = modules(1)
    breakaway = FRICTION.coulomb + FRICTION.static
    below = plants(hw, physics_dt=h)
    below.apply_commands([0.99 * breakaway])
    below.advance(round(1.0 / h))
    q, v, tau_j = below.true_state()
    assert q == [0.0] and v == [0.0]
    assert tau_j[0] == pytest.approx(0.0, abs=1e-9)       # stiction at the rotor, link at rest

    above = plants(hw, physics_dt=h)
    above.apply_commands([1.01 * breakaway])
    above.advance(round(0.5 / h))
    assert above.true_state()[1][0] > 0.0

    # Sinusoidal drive, twice the breakaway torque: each reversal is one sign change.
    plant = plants(hw, physics_dt=h)
    sign_changes, last = 0, 0.0
    per_ms = round(1e-3 / h)
    for k in range(4000):
        plant.apply_commands([2.0 * breakaway * math.sin(2 * math.pi * 0.5 * k * 1e-3)])
        plant.advance(per_ms)
        v = plant.true_state()[1][0]
        if v != 0.0:
            if last != 0.0 and (v > 0.0) != (last > 0.0):
                sign_changes += 1
            last = v
    assert 2 <= sign_changes <= 4


def test_long_chain_is_stable(plants):
    n = 24
    plant = plants(modules(n), gravity=True, physics_dt=1e-3)
    rng = np.random.default_rng(1)
    for _ in range(100):
        plant.apply_commands(rng.uniform(-10.0, 10.0, n).tolist())
        plant.advance(10)
    q, v, tau = plant.true_state()
    assert all(math.isfinite(x) for x in q + v + tau)
    assert max(abs(x) for x in v) < 50.0
    assert plant.t == pytest.approx(1.0)


# ---------------------------------------------------------------------------- encoder
def test_encoder_quantization_step(plants):
    cpr, gamma = 1000, 10.0
    step = 2 * math.pi / (cpr * gamma)
    hw = [ModuleHardware("solo", LinkSpec(1.0, 1.0, 0.5, 0.1), ActuatorSpec(0.01, gamma,
                         NO_FRICTION), TorqueSensorSpec(), EncoderSpec(cpr, 0.0))]
    plant = plants(hw, q0=[0.1234], qdot0=[0.01])
    readings = []
    for _ in range(1000):
        plant.step()
        sample = plant.read_sensors()[0]
        true_q = plant.true_state()[0][0]
        assert abs(sample.q - true_q) <= 0.5 * step + 1e-15
        readings.append(sample.q)
    values = np.unique(readings)
    assert len(values) >= 5
    np.testing.assert_allclose(np.diff(values), step, rtol=1e-9)
    np.testing.assert_allclose(values / step, np.round(values / step), atol=1e-6)


def test_drive_velocity_filter_lag_and_ideal_velocity(plants):
    hw = [ModuleHardware("solo", LinkSpec(1.0, 1.0, 0.5, 0.1),
                         ActuatorSpec(0.01, 10.0, NO_FRICTION), TorqueSensorSpec(),
                         EncoderSpec(0, 50.0))]
    plant = plants(hw, physics_dt=1e-4)
    plant.apply_commands([0.05])
    plant.advance(5000)
    true_v = plant.true_state()[1][0]
    accel = true_v / plant.t
    lag = 1.0 / (2 * math.pi * 50.0)
    assert plant.read_sensors()[0].qdot == pytest.approx(accel * (plant.t - lag), rel=2e-3)

    exact = plants(modules(3), qdot0=[0.3, -0.2, 0.1])
    exact.apply_commands([5.0, 5.0, 5.0])
    exact.advance(37)
    samples = exact.read_sensors()
    q, v, _ = exact.true_state()
    assert [s.q for s in samples] == q and [s.qdot for s in samples] == v
    assert all(isinstance(s, SensorSample) and s.t == exact.t for s in samples)


def test_default_encoder_is_fine_and_filtered(plants):
    plant = plants(modules(3, encoder=EncoderSpec()), qdot0=[1.0, 0.5, -0.7])
    plant.apply_commands([10.0, 5.0, -5.0])
    plant.advance(200)
    q, v, _ = plant.true_state()
    samples = plant.read_sensors()
    step = 2 * math.pi / (1_048_576 * GAMMA)
    for s, qi, vi in zip(samples, q, v, strict=True):
        assert abs(s.q - qi) <= 0.5 * step + 1e-15
        assert s.qdot == pytest.approx(vi, abs=0.05)


# ---------------------------------------------------------------------------- validation
def _replace(hw, index, path, value):
    """Copy of hw with modules[index].<path> = value (path like 'link.mass')."""
    parts = path.split(".")

    def sub(obj, keys):
        if len(keys) == 1:
            return dataclasses.replace(obj, **{keys[0]: value})
        return dataclasses.replace(obj, **{keys[0]: sub(getattr(obj, keys[0]), keys[1:])})

    hw = list(hw)
    hw[index] = sub(hw[index], parts)
    return hw


@pytest.mark.parametrize(("path", "value", "message"), [
    ("link.mass", -1, "modules[1].link.mass: must be > 0, got -1"),
    ("link.length", 0.0, "modules[1].link.length: must be > 0"),
    ("link.com", 1.5, "modules[1].link.com: must be <= length"),
    ("link.com", -0.1, "modules[1].link.com: must be >= 0"),
    ("link.inertia", float("nan"), "modules[1].link.inertia: must be finite"),
    ("actuator.gear_ratio", 0.5, "modules[1].actuator.gear_ratio: must be >= 1"),
    ("actuator.rotor_inertia", -0.1, "modules[1].actuator.rotor_inertia: must be >= 0"),
    ("actuator.friction.viscous", -1.0, "modules[1].actuator.friction.viscous"),
    ("actuator.friction.stribeck", "x", "modules[1].actuator.friction.stribeck"),
    ("torque_sensor.gain", 0.0, "modules[1].torque_sensor.gain: must be > 0"),
    ("torque_sensor.noise_std", -1.0, "modules[1].torque_sensor.noise_std"),
    ("encoder.counts_per_rev", 1.5, "modules[1].encoder.counts_per_rev"),
    ("encoder.counts_per_rev", -1, "modules[1].encoder.counts_per_rev"),
    ("encoder.velocity_filter_hz", -5.0, "modules[1].encoder.velocity_filter_hz"),
    ("name", "m0", "modules[1].name: duplicate"),
    ("name", "", "modules[1].name"),
    ("link", None, "modules[1].link: must be a LinkSpec"),
])
def test_invalid_hardware_names_the_field(path, value, message):
    with pytest.raises(ValueError) as err:
        ChainPlant(_replace(modules(3), 1, path, value), gravity=False, physics_dt=1e-3)
    assert message in str(err.value)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"physics_dt": 0.0}, "physics_dt"),
    ({"physics_dt": 0.02}, "physics_dt"),
    ({"q0": [0.0, 0.0]}, "q0"),
    ({"qdot0": [0.0, float("inf"), 0.0]}, "qdot0[1]"),
    ({"gravity": "yes"}, "gravity"),
])
def test_invalid_constructor_arguments(kwargs, message):
    args = {"gravity": False, "physics_dt": 1e-3, **kwargs}
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        ChainPlant(modules(3), **args)
    with pytest.raises(ValueError, match="modules"):
        ChainPlant([], gravity=False, physics_dt=1e-3)


def test_invalid_runtime_inputs(plants):
    plant = plants(modules(3))
    with pytest.raises(ValueError, match="tau_c"):
        plant.apply_commands([1.0, 2.0])
    with pytest.raises(ValueError, match=r"tau_c\[2\]"):
        plant.apply_commands([1.0, 2.0, float("nan")])
    with pytest.raises(ValueError, match="payload_mass: must be >= 0"):
        plant.set_payload_mass(-1.0)
    with pytest.raises(ValueError, match="index"):
        plant.set_joint_locked(3, True)
    with pytest.raises(ValueError, match="n_steps"):
        plant.advance(-1)
    plant.close()
    plant.close()
    with pytest.raises(RuntimeError):
        plant.step()


def test_payload_change_keeps_state_and_time(plants):
    plant = plants(modules(3), gravity=True, qdot0=[0.5, 0.5, 0.5])
    plant.advance(123)
    before = plant.true_state()
    t = plant.t
    plant.set_payload_mass(1.0)
    assert plant.true_state()[:2] == before[:2] and plant.t == t
    assert plant.names == ["m0", "m1", "m2"] and plant.n == 3
