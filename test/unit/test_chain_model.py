"""physics.chain_model.ChainModel: the plant's rigid-body model on its own gives the plant's
M_tot(q) and C(q, q_dot) q_dot + g(q)."""
from __future__ import annotations

import numpy as np
import pytest

from mrr_sim_bridge.physics.chain import ChainPlant
from mrr_sim_bridge.physics.chain_model import ChainModel, rotor_inertia
from mrr_sim_bridge.physics.hardware import (
    ActuatorSpec,
    EncoderSpec,
    FrictionSpec,
    LinkSpec,
    ModuleHardware,
)

NO_FRICTION = FrictionSpec(0.0, 0.0, 0.0, 0.0)
IDEAL_ENCODER = EncoderSpec(counts_per_rev=0, velocity_filter_hz=0.0)
MASS, LENGTH, INERTIA = (8.0, 5.0, 4.0), (1.0, 0.8, 0.6), (1.0, 0.8, 0.6)
ROTOR, GEAR = (0.4, 0.2, 0.1), (10.0, 50.0, 100.0)


def hardware(n):
    return [ModuleHardware(f"m{i}", LinkSpec(MASS[i % 3], LENGTH[i % 3], 0.5 * LENGTH[i % 3],
                                             INERTIA[i % 3]),
                           ActuatorSpec(ROTOR[i % 3], GEAR[i % 3], NO_FRICTION),
                           encoder=IDEAL_ENCODER)
            for i in range(n)]


def assert_close(actual, expected, tol=1e-12):
    actual, expected = np.asarray(actual), np.asarray(expected)
    assert actual.shape == expected.shape
    assert np.max(np.abs(actual - expected)) <= tol * max(1.0, np.max(np.abs(expected)))


def states(n, count=3):
    rng = np.random.default_rng(n)
    return [(rng.uniform(-2.0, 2.0, n).tolist(), rng.uniform(-2.0, 2.0, n).tolist())
            for _ in range(count)]


@pytest.mark.parametrize("gravity", [False, True])
@pytest.mark.parametrize("n", [1, 3, 6])
def test_mass_matrix_and_bias_equal_the_plants(n, gravity):
    hw = hardware(n)
    model = ChainModel(hw, gravity=gravity)
    try:
        for q, qdot in states(n):
            with ChainPlant(hw, gravity=gravity, physics_dt=5e-4, q0=q, qdot0=qdot) as plant:
                m_tot = plant.mass_matrix(q)
                assert_close(model.mass_matrix(q), m_tot)
                assert_close(model.mass_rows(q), m_tot)
                # Friction-free and no command: the plant's step at (q, qdot) solves
                # M_tot q_dd = -bias.
                bias = -np.asarray(m_tot) @ np.asarray(plant.last_acceleration())
                assert_close(model.bias(q, qdot), bias)
    finally:
        model.close()


@pytest.mark.parametrize("gravity", [False, True])
@pytest.mark.parametrize("n", [1, 3, 6])
def test_mass_matrix_with_payload_equals_the_plants(n, gravity):
    hw = hardware(n)
    model = ChainModel(hw, gravity=gravity, payload_mass=1.5)
    try:
        with ChainPlant(hw, gravity=gravity, physics_dt=5e-4) as plant:
            plant.set_payload_mass(1.5)
            for q, _ in states(n):
                assert_close(model.mass_matrix(q), plant.mass_matrix(q))
    finally:
        model.close()


def test_rotor_inertia_is_the_sum_of_the_rotors_outer_products():
    gamma, rotor = [10.0, 50.0, 100.0], [0.4, 0.2, 0.1]
    expected = np.zeros((3, 3))
    for i in range(3):
        a = np.zeros(3)
        a[:i] = 1.0
        a[i] = gamma[i]
        expected += rotor[i] * np.outer(a, a)
    assert_close(rotor_inertia(gamma, rotor), expected)


def test_close_is_idempotent():
    model = ChainModel(hardware(2), gravity=True)
    model.close()
    model.close()
