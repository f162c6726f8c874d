r"""Velocity observer of the module's nominal motor dynamics, eqs. (34)-(38).

.. math::

    \dot v = \frac{1}{I_m\gamma}\Big[\tau_c - \frac{\tau_J}{\gamma} - B\dot q
             - (F_c + F_s e^{-F_\tau \dot q^2})\,\mathrm{sat}(\dot q)\Big] - \dot L  \quad (35, 36)

    \dot L = K_1 e + K_2\,\mathrm{sat}(e) - \frac{U_F}{I_m\gamma}                    \quad (37)

    U_F = -\rho_F\,\mathrm{sat}(e/\varepsilon_0)                                      \quad (38)

    e = v - \dot q                                                                    \quad (34)

with the nominal parameters, the nominal sensor calibration
:math:`\tau_J = \eta\tau_s + \mu` (eq. 8), and the command that was actually applied.
:math:`L` is not kept separately: (35) and (37) are integrated together as one state ``v``.

Discretisation and the choices the paper leaves open:

* Each control sample integrates the *past* period with ``substeps`` explicit sub-steps, the
  measured velocity and coupling torque interpolated linearly between the two samples and the
  command held (as it was on the actuator). At the control rate alone, the sign term chatters
  by about :math:`K_2\,dt`, which at 1 kHz is already joint 1's threshold.
* ``sat(e)`` in the :math:`K_2` term is read as a boundary layer of width ``sign_width``.
  Read as the sign (eq. 5), the :math:`K_2` term absorbs any disturbance smaller than
  :math:`K_2 I_m\gamma`, i.e. 40 N m on joint 1 of Section V, so the joint-1 fault
  (about 30 N m lost) never shows in the residual. ``sign_width = 0`` and ``substeps = 1``
  give the literal reading for comparison.
"""
from __future__ import annotations

import math

from mrr_ftc_nodes.core.params import NominalModel, ObserverConfig


class VelocityObserver:
    """Residual generator e = v - qdot for one joint module."""

    def __init__(self, config: ObserverConfig, nominal: NominalModel):
        self.config = config
        self.nominal = nominal
        self._inv_m = 1.0 / (nominal.rotor_inertia * nominal.gear_ratio)
        self.v: float | None = None
        self._qdot = 0.0
        self._tau_j = 0.0

    def coupling_torque(self, tau_s: float) -> float:
        """Nominal calibration of the torque sensor, eq. (8)."""
        return self.nominal.sensor_gain * tau_s + self.nominal.sensor_offset

    def reset(self, qdot: float, tau_s: float) -> None:
        """Start (or restart after a gap) with v = measured velocity, zero residual."""
        self.v = qdot
        self._qdot = qdot
        self._tau_j = self.coupling_torque(tau_s)

    def update(self, dt: float, qdot: float, tau_s: float, tau_c_applied: float) -> float:
        """Integrate over the period that ended with this sample; return the residual."""
        tau_j = self.coupling_torque(tau_s)
        if self.v is None:
            self.reset(qdot, tau_s)
            return 0.0
        c, n = self.config, self.nominal
        inv_m, inv_gamma = self._inv_m, 1.0 / n.gear_ratio
        k1, k2 = c.k1, c.k2
        inv_width = 1.0 / c.sign_width if c.sign_width > 0.0 else math.inf
        inv_eps0, rho_f_m = 1.0 / c.epsilon0, c.rho_f * inv_m
        viscous, coulomb, static, stribeck = n.viscous, n.coulomb, n.static, n.stribeck
        steps = c.substeps
        h = dt / steps
        dw = (qdot - self._qdot) / steps
        dtj = (tau_j - self._tau_j) / steps
        w = self._qdot + 0.5 * dw                  # midpoint of the first sub-step
        tj = self._tau_j + 0.5 * dtj
        v = self.v
        for _ in range(steps):
            s = (w > 0.0) - (w < 0.0)              # eq. (5)
            friction = viscous * w + (coulomb + static * math.exp(-stribeck * w * w)) * s
            e = v - w                              # eq. (34)
            x = e * inv_eps0
            sat_f = 1.0 if x > 1.0 else -1.0 if x < -1.0 else x
            x = e * inv_width if e else 0.0
            sat_e = 1.0 if x > 1.0 else -1.0 if x < -1.0 else x
            # eqs. (35)-(38): v' = model - L', L' = K1 e + K2 sat(e) - U_F/M, U_F = -rho_F sat
            v += h * (inv_m * (tau_c_applied - tj * inv_gamma - friction)
                      - k1 * e - k2 * sat_e - rho_f_m * sat_f)
            w += dw
            tj += dtj
        self.v = v
        self._qdot = qdot
        self._tau_j = tau_j
        return v - qdot
