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

from mrr_ftc_nodes.core.controller import boundary_sat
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
        inv_m, gamma = self._inv_m, n.gear_ratio
        k1, k2, width = c.k1, c.k2, c.sign_width
        rho_f, eps0 = c.rho_f, c.epsilon0
        steps = c.substeps
        h = dt / steps
        qdot0, dqdot = self._qdot, qdot - self._qdot
        tau_j0, dtau_j = self._tau_j, tau_j - self._tau_j
        v = self.v
        for k in range(1, steps + 1):
            frac = (k - 0.5) / steps             # midpoint of the sub-step
            w = qdot0 + frac * dqdot
            tj = tau_j0 + frac * dtau_j
            s = (w > 0.0) - (w < 0.0)            # eq. (5)
            friction = n.viscous * w + (n.coulomb + n.static * math.exp(-n.stribeck * w * w)) * s
            e = v - w                            # eq. (34)
            u_f = -rho_f * boundary_sat(e, eps0)                     # eq. (38)
            l_dot = k1 * e + k2 * boundary_sat(e, width) - u_f * inv_m   # eq. (37)
            v += h * (inv_m * (tau_c_applied - tj / gamma - friction) - l_dot)  # eqs. (35, 36)
        self.v = v
        self._qdot = qdot
        self._tau_j = tau_j
        return v - qdot
