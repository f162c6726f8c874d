r"""Baseline controllers.

Controllers (``controller=``)

* ``ours``: the module core's adaptive controller, eqs. (20)-(23), unchanged.
* ``pd``: eq. (21) **without adaptation**: the same regressor, gains ``K_D``, ``lambda`` and
  robust term, with ``theta_hat`` frozen at the nominal ``[I_m gamma, B, F_c, F_s, eta/gamma,
  mu/gamma]`` (the core's controller with ``Gamma^-1 = 0``). A fixed-gain PD on the sliding
  variable plus nominal feed-forward.
* ``pid``: ``pd`` plus integral action on the sliding variable,
  :math:`\tau_c = Y\vartheta_0 - K_D q_r - K_I\int q_r\,dt + U_r`, the integral frozen while
  the command saturates (anti-windup). Default :math:`K_I = K_D^2 / (4 I_m\gamma)` (nominal
  rotor inertia): the sliding dynamics :math:`I_m\gamma\,\dot q_r = -K_D q_r - K_I\int q_r`
  are critically damped for the rotor alone, over-damped with the link load. So ``pd``,
  ``pid`` and ``ours`` differ only in how they deal with the unknown (no adaptation, integral
  action, adaptation).
* ``computed_torque`` (**centralised**): with the full rigid-body model
  :math:`\hat M(q)` (links from the hardware list, rotors, the scenario's initial payload) and
  :math:`\hat n(q,\dot q) = C(q,\dot q)\dot q + g(q)` from an independent pybullet model,
  the joint-side generalised force :math:`Q = \hat M(q)\,(\ddot q_a - K q_r) + \hat n`,
  :math:`K = \mathrm{diag}(k_i)`, and the rotor-side command
  :math:`\tau_{ci} = Q_i/\gamma_i + \hat f_i`, :math:`\hat f_i` the nominal friction (4) of
  module i (the same nominal values as its observer), its sign taken from :math:`\dot q_{ai}`
  through the controller's boundary layer as ours does. With an exact model the error obeys
  :math:`\ddot q_e + (\lambda + k)\dot q_e + \lambda k\, q_e = 0`. Default
  :math:`k_i = \lambda_i`: both poles at the paper's sliding slope (the textbook
  :math:`K_p = \lambda^2, K_v = 2\lambda`), a stiffer loop than ours on joints with a large
  inertia. ``computed_torque_bandwidth: matched`` gives
  :math:`k_i = \gamma_i K_{Di} / \hat M_{ii}(q_0)`, the same feedback
  :math:`\gamma_i K_{Di} q_{ri}` as ours at the initial pose, which tracks far worse (Section
  VI: 13 mrad RMS before the fault against 0.9 mrad with :math:`k = \lambda`); a number sets
  one k for all joints. It assumes :math:`K_\tau = 1` and does not use the torque sensors.
  Commands saturate at ``torque_limit`` like ours.
"""
from __future__ import annotations

import dataclasses
import math
from operator import mul

import numpy as np

from mrr_ftc_nodes.core.controller import AdaptiveController, ControlOutput, boundary_sat
from mrr_ftc_nodes.core.params import ModuleConfig, NominalModel
from mrr_sim_bridge.physics.chain_model import ChainModel
from mrr_sim_bridge.scenario import Scenario

PYTHON_UPTO = 8    # chains up to this long: plain-Python linear algebra (faster than numpy)


def nominal_friction(nominal: NominalModel, w: float, sign: float) -> float:
    """Rotor-side friction of eq. (4) with the nominal parameters; ``sign`` = sat(.) used."""
    return nominal.viscous * w + (nominal.coulomb
                                  + nominal.static * math.exp(-nominal.stribeck * w * w)) * sign


def frozen_config(config: ModuleConfig) -> ModuleConfig:
    """The module's settings with the adaptation switched off (Gamma^-1 = 0): the pd baseline."""
    return dataclasses.replace(config, controller=dataclasses.replace(
        config.controller, adaptation_rates=(0.0,) * 6))


def default_integral_gain(config: ModuleConfig) -> float:
    """K_I = K_D^2 / (4 I_m gamma): critically damped sliding dynamics for the rotor alone."""
    n = config.nominal
    return config.controller.k_d ** 2 / (4.0 * n.rotor_inertia * n.gear_ratio)


class PIDController:
    """Eq. (21) with the nominal, frozen estimate plus integral action on q_r (anti-windup).

    Drop-in for :class:`AdaptiveController` (same ``update`` signature and output)."""

    def __init__(self, config: ModuleConfig, k_i: float | None = None):
        ctrl = config.controller
        unlimited = dataclasses.replace(ctrl, adaptation_rates=(0.0,) * 6, torque_limit=math.inf)
        self._inner = AdaptiveController(unlimited, config.nominal)
        self.k_i = default_integral_gain(config) if k_i is None else float(k_i)
        self.limit = ctrl.torque_limit
        self.integral = 0.0
        self.theta_hat = self._inner.theta_hat

    def load_state(self, theta_hat) -> None:
        self._inner.load_state(theta_hat)
        self.theta_hat = self._inner.theta_hat

    def update(self, dt, q, qdot, tau_s, q_d, qdot_d, qddot_d, adapt=True) -> ControlOutput:
        out = self._inner.update(dt, q, qdot, tau_s, q_d, qdot_d, qddot_d)
        tau = out.tau_c - self.k_i * self.integral
        saturated = abs(tau) > self.limit
        if saturated:
            tau = math.copysign(self.limit, tau)
        else:
            self.integral += dt * out.q_r
        return ControlOutput(tau, out.q_e, out.q_r, saturated)


class HeldCommand:
    """A module core's controller when a centralised controller computes the commands: it
    returns the command :meth:`hold` set for this step, so the module's observer, detector
    and K_tau estimator see exactly what the motor was asked for."""

    def __init__(self, config: ModuleConfig):
        self.lam = config.controller.lam
        self.tau = 0.0
        self.saturated = False
        self.theta_hat = []

    def hold(self, tau: float, saturated: bool) -> None:
        """The command of the coming step, computed outside the module."""
        self.tau, self.saturated = tau, saturated

    def load_state(self, theta_hat) -> None:
        """Nothing to resume: the command comes from outside."""

    def update(self, dt, q, qdot, tau_s, q_d, qdot_d, qddot_d, adapt=True) -> ControlOutput:
        q_e = q - q_d
        return ControlOutput(self.tau, q_e, qdot - qdot_d + self.lam * q_e, self.saturated)


class ComputedTorque:
    """Centralised computed-torque controller (see the module docstring for the law)."""

    def __init__(self, scenario: Scenario, model: ChainModel, bandwidth: float | None = None):
        self.model = model
        self.trajectories = [m.trajectory for m in scenario.modules]
        cfgs = [m.config for m in scenario.modules]
        self.nominal = [c.nominal for c in cfgs]
        self.lam = np.array([c.controller.lam for c in cfgs])
        self.sign_width = [c.controller.friction_sign_width for c in cfgs]
        self.limit = np.array([c.controller.torque_limit for c in cfgs])
        self.gamma = model.gamma
        if bandwidth == "matched":
            q0 = [tr(0.0)[0] for tr in self.trajectories]
            m0 = np.diag(model.mass_matrix(q0))
            k_d = np.array([c.controller.k_d for c in cfgs])
            self.k = self.gamma * k_d / m0
        elif bandwidth is None:
            self.k = self.lam.copy()
        else:
            self.k = np.full(model.n, float(bandwidth))
        self.saturated = [False] * model.n
        self.lam_list, self.k_list = self.lam.tolist(), self.k.tolist()
        self.limit_list = self.limit.tolist()

    def commands(self, t: float, q: list[float], qdot: list[float]) -> list[float]:
        """Rotor-side commands of every joint from every joint's (q, qdot) at time t."""
        n = self.model.n
        lam, k, gamma = self.lam_list, self.k_list, self.model.gamma_list
        qdot_a, acc = [0.0] * n, [0.0] * n
        for i, tr in enumerate(self.trajectories):
            q_d, qdot_d, qddot_d = tr(t)
            q_e = q[i] - q_d
            qdot_a[i] = qdot_d - lam[i] * q_e
            q_r = qdot[i] - qdot_a[i]
            acc[i] = qddot_d - lam[i] * (qdot[i] - qdot_d) - k[i] * q_r   # qddot_a - k q_r
        bias = self.model.bias(q, qdot)
        if n <= PYTHON_UPTO:
            m = self.model.mass_rows(q)
            force = [sum(map(mul, m[i], acc)) + bias[i] for i in range(n)]
        else:
            force = (self.model.mass_matrix(q) @ np.asarray(acc) + np.asarray(bias)).tolist()
        out = []
        for i, nom in enumerate(self.nominal):
            wa = qdot_a[i]
            x = force[i] / gamma[i] + nominal_friction(nom, wa,
                                                       boundary_sat(wa, self.sign_width[i]))
            lim = self.limit_list[i]
            self.saturated[i] = abs(x) > lim
            out.append(math.copysign(lim, x) if self.saturated[i] else x)
        return out
