r"""Adaptive fault-tolerant joint controller, eqs. (20)-(23) of the paper.

.. math::

    q_e = q - q_d,\quad \dot q_a = \dot q_d - \lambda q_e,\quad
    \ddot q_a = \ddot q_d - \lambda \dot q_e,\quad q_r = \dot q - \dot q_a      \quad (20)

    \tau_c = Y(\ddot q_a, \dot q_a, \dot q, \tau_s)\,\hat\vartheta - K_D q_r + U_r  \quad (21)

    \dot{\hat\vartheta} = -\Gamma^{-1} Y^T q_r                                      \quad (22)

    U_r = -\rho\,\mathrm{sat}(q_r/\varepsilon)                                       \quad (23)

with :math:`Y = [\ddot q_a, \dot q_a, s, e^{-F_\tau \dot q^2} s, \tau_s, 1]`,
:math:`s = \mathrm{sat}(\dot q)` and :math:`\hat\vartheta` the estimate of
:math:`K_\tau^{-1}[M, B, F_c, F_s, \kappa, l]`. The controller uses only the module's own
signals and never the fault flag (the paper's point: no detection delay in the loop).

Discretisation choices (the paper gives the continuous law only):

* (22) is integrated by forward Euler over the control period with a *per-entry* rate
  :math:`\Gamma^{-1} = \mathrm{diag}(\gamma_j)`. With :math:`\Gamma = I` the
  :math:`\kappa` entry, whose regressor :math:`\tau_s` is ~100 N m, makes the discrete
  adaptation loop unstable at 1 kHz, so each rate is scaled to its regressor's size.
* After each update the estimate is projected (clipped) into ``[theta_min, theta_max]``:
  bounded estimates whatever the noise, and K_tau down to healthy/upper-bound stays reachable.
* The command is saturated at ``torque_limit``; while saturated the adaptation is frozen
  (anti-windup), since the tracking error then says nothing about the parameter error.
  For the same reason the caller freezes it (``adapt=False``) while a (re)started module's
  start blend is far from q_d (``start_adaptation_hold``): measured, a restarted module that
  adapted while the bridge still braked its joint for 0.1-0.8 s lost its resumed estimate
  and tracked 1.6-15 times worse afterwards (0.15-1.45 against 0.096 mrad RMS).
* ``sat(qdot)`` in Y may use a narrow boundary layer (``friction_sign_width``) so that encoder
  noise around zero speed does not toggle the full friction compensation every sample.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Protocol

from mrr_ftc_nodes.core.params import ControllerConfig, NominalModel


def boundary_sat(x: float, width: float) -> float:
    """sat of eq. (5) (sign, sat(0) = 0) for width 0; linear inside |x| < width otherwise."""
    if width <= 0.0:
        return (x > 0.0) - (x < 0.0)
    y = x / width
    return 1.0 if y > 1.0 else -1.0 if y < -1.0 else y


def nominal_theta(nominal: NominalModel) -> tuple[float, ...]:
    """[M, B, F_c, F_s, kappa, l] of eq. (11) from the nominal model, healthy actuator."""
    g = nominal.gear_ratio
    return (nominal.rotor_inertia * g, nominal.viscous, nominal.coulomb, nominal.static,
            nominal.sensor_gain / g, nominal.sensor_offset / g)


class ControlOutput(NamedTuple):
    """One control step: the motor command and the signals behind it."""

    tau_c: float
    q_e: float
    q_r: float
    saturated: bool


class Controller(Protocol):
    """What a module core needs of its controller (the adaptive one here; the evaluation
    plugs baselines in through the same interface)."""

    theta_hat: list[float]

    def update(self, dt: float, q: float, qdot: float, tau_s: float, q_d: float,
               qdot_d: float, qddot_d: float, adapt: bool = True) -> ControlOutput: ...

    def load_state(self, theta_hat) -> None: ...


class AdaptiveController:
    """Eqs. (20)-(23) for one joint module, plain floats."""

    def __init__(self, config: ControllerConfig, nominal: NominalModel):
        self.config = config
        self._lo = config.theta_min
        self._hi = config.theta_max
        self._rates = config.adaptation_rates
        self._reference_friction = config.friction_velocity == "reference"
        initial = config.theta_initial or nominal_theta(nominal)
        self.theta_hat = [min(max(v, lo), hi)
                          for v, lo, hi in zip(initial, self._lo, self._hi, strict=True)]

    def load_state(self, theta_hat) -> None:
        """Resume from a saved estimate (projected into the configured bounds)."""
        values = [float(v) for v in theta_hat]
        if len(values) != 6 or not all(math.isfinite(v) for v in values):
            raise ValueError("controller state: expected 6 finite numbers for theta_hat")
        self.theta_hat = [min(max(v, lo), hi)
                          for v, lo, hi in zip(values, self._lo, self._hi, strict=True)]

    def update(self, dt: float, q: float, qdot: float, tau_s: float,
               q_d: float, qdot_d: float, qddot_d: float, adapt: bool = True) -> ControlOutput:
        """Command for this sample; then integrate (22) over the coming period ``dt``
        (unless ``adapt`` is False)."""
        c = self.config
        q_e = q - q_d                                        # eq. (20)
        qdot_e = qdot - qdot_d
        qdot_a = qdot_d - c.lam * q_e
        qddot_a = qddot_d - c.lam * qdot_e
        q_r = qdot - qdot_a
        w = qdot_a if self._reference_friction else qdot
        s = boundary_sat(w, c.friction_sign_width)
        y = (qddot_a, qdot_a, s, math.exp(-c.stribeck * w * w) * s, tau_s, 1.0)  # eq. (11)
        th = self.theta_hat
        u_r = -c.rho * boundary_sat(q_r, c.epsilon)          # eq. (23)
        tau = (y[0] * th[0] + y[1] * th[1] + y[2] * th[2] + y[3] * th[3] + y[4] * th[4]
               + y[5] * th[5] - c.k_d * q_r + u_r)           # eq. (21)
        limit = c.torque_limit
        saturated = abs(tau) > limit
        if saturated:
            tau = math.copysign(limit, tau)
        if adapt and not saturated:
            rates, lo, hi = self._rates, self._lo, self._hi
            for j in range(6):
                v = th[j] - dt * rates[j] * y[j] * q_r       # eq. (22), projected
                th[j] = lo[j] if v < lo[j] else hi[j] if v > hi[j] else v
        return ControlOutput(tau, q_e, q_r, saturated)
