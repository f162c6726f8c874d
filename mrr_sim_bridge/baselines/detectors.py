r"""Baseline fault detectors and the threshold tests applied to their residuals.

Detectors (``detector=``; all are threshold tests ``|r_i| > threshold_i`` armed after the
module's ``arm_delay``; thresholds are calibrated per detector as margin x fault-free maximum
by :mod:`mrr_sim_bridge.campaign`)

* ``ours``: the module core's velocity observer (boundary-layer sign, 10 sub-steps).
* ``paper_observer``: the same observer exactly as printed: ``sign_width = 0`` (sat = sign)
  and ``substeps = 1`` (explicit Euler at the control rate), otherwise the module's gains.
* ``tracking_error``: ``r_i = q_i - q_di`` [rad].
* ``gmo`` (**centralised**): the generalized-momentum observer of De Luca & Mattone (2003,
  2005), in joint coordinates of the whole chain (rotors included), per joint i [N m,
  joint side]:

  .. math::

      r(t) = K_O\Big[p(t) - p(0) - \int_0^t \big(\hat Q + \hat C^T(q,\dot q)\dot q - \hat g(q)
             + r\big)\,ds\Big],\qquad p = \hat M(q)\dot q,

      \hat Q_i = \gamma_i\big(\tau_{ci} - \hat f_i(\dot q_i)\big),

  i.e. :math:`\dot r = K_O(Q_{true} - \hat Q - r)` with an exact model: a first-order
  filtered estimate of the joint torque the model does not explain. An actuator fault gives
  :math:`r_i \to \gamma_i (K_{\tau i} - 1)\tau_{ci}` on joint i alone. :math:`\tau_{ci}` is
  the **command** (what the motor was asked for), :math:`\hat f_i` the nominal friction.
  Using :math:`\hat C^T\dot q - \hat g = \dot{\hat M}\dot q - \hat n(q,\dot q)`, one control
  period :math:`[t_{k-1}, t_k]` is integrated as
  :math:`\int \hat Q\,ds = \gamma(\tau_{c,k-1} - (\hat f_{k-1}+\hat f_k)/2)\,dt` (held
  command, trapezoidal friction), :math:`\int\dot{\hat M}\dot q\,ds =
  (\hat M_k - \hat M_{k-1})(\dot q_{k-1}+\dot q_k)/2`,
  :math:`\int\hat n\,ds = (\hat n_{k-1} + \hat n_k)\,dt/2`, :math:`\int r\,ds = r_{k-1}dt`;
  default :math:`K_O = 50` 1/s. The model knows the initial payload only: a payload change
  shows in r (the torque sensors of the decentralised scheme see it instead).
"""
from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from operator import mul

import numpy as np

from mrr_ftc_nodes.core.observer import VelocityObserver
from mrr_ftc_nodes.core.params import ConfigError, ModuleConfig, NominalModel
from mrr_sim_bridge.baselines.controllers import PYTHON_UPTO, nominal_friction
from mrr_sim_bridge.baselines.method import DEFAULT_GMO_GAIN
from mrr_sim_bridge.physics.chain_model import ChainModel

CLEAR_AFTER_S = 1.0  # an alarm episode ends after this long below threshold (alarm counting)


class PaperObserver:
    """The module's velocity observer read literally: sat = sign, one Euler step per period."""

    def __init__(self, config: ModuleConfig):
        literal = dataclasses.replace(config.observer, sign_width=0.0, substeps=1)
        self.observer = VelocityObserver(literal, config.nominal)

    def update(self, dt: float, qdot: float, tau_s: float, tau_applied: float) -> float:
        return self.observer.update(dt, qdot, tau_s, tau_applied)


class MomentumObserver:
    """Centralised generalized-momentum observer (see the module docstring for the form)."""

    def __init__(self, model: ChainModel, nominal: Sequence[NominalModel],
                 gain: float = DEFAULT_GMO_GAIN):
        if not gain > 0.0:
            raise ConfigError(f"momentum_observer_gain: must be > 0 1/s, got {gain!r}")
        self.model = model
        self.nominal = list(nominal)
        self.gain = float(gain)
        self.n = model.n
        self.r = [0.0] * model.n
        self._prev = None   # (M rows, qdot, bias, friction) of the previous sample
        self._p0: list[float] = []
        self._integral = [0.0] * model.n

    def update(self, dt: float, q: list[float], qdot: list[float],
               tau_applied: Sequence[float]) -> list[float]:
        """Feed the sample at t_k and the commands held over [t_{k-1}, t_k]; return r_k."""
        if self.n > PYTHON_UPTO:
            return self._update_np(dt, q, qdot, tau_applied)
        rng_n = range(self.n)
        m = self.model.mass_rows(q)
        bias = self.model.bias(q, qdot)
        fr = [nominal_friction(nom, w, (w > 0.0) - (w < 0.0))
              for nom, w in zip(self.nominal, qdot, strict=True)]
        p = [sum(map(mul, m[i], qdot)) for i in rng_n]
        if self._prev is None:
            self._p0 = p
            self._prev = (m, list(qdot), bias, fr)
            return list(self.r)
        m0, w0, b0, f0 = self._prev
        gamma, gain, r, integral, p0 = (self.model.gamma_list, self.gain, self.r,
                                        self._integral, self._p0)
        w_mid = [0.5 * (a + b) for a, b in zip(w0, qdot, strict=True)]
        for i in rng_n:
            mi, m0i = m[i], m0[i]
            dm_w = sum((mi[j] - m0i[j]) * w_mid[j] for j in rng_n)      # int Mdot qdot
            q_hat = gamma[i] * (tau_applied[i] - 0.5 * (f0[i] + fr[i]))
            integral[i] += dt * (q_hat - 0.5 * (b0[i] + bias[i]) + r[i]) + dm_w
        for i in rng_n:
            r[i] = gain * (p[i] - p0[i] - integral[i])
        self._prev = (m, list(qdot), bias, fr)
        return list(r)

    def _update_np(self, dt, q, qdot, tau_applied) -> list[float]:
        """update() with numpy linear algebra (long chains); the same discretisation."""
        m = self.model.mass_matrix(q)
        w = np.asarray(qdot, dtype=float)
        bias = np.asarray(self.model.bias(q, qdot))
        fr = np.array([nominal_friction(nom, x, (x > 0.0) - (x < 0.0))
                       for nom, x in zip(self.nominal, qdot, strict=True)])
        p = m @ w
        if self._prev is None:
            self._p0, self._prev = p, (m, w, bias, fr)
            self._integral = np.zeros(self.n)
            self.r = np.zeros(self.n)
            return self.r.tolist()
        m0, w0, b0, f0 = self._prev
        q_hat = self.model.gamma * (np.asarray(tau_applied, dtype=float) - 0.5 * (f0 + fr))
        self._integral += dt * (q_hat - 0.5 * (b0 + bias) + self.r) + (m - m0) @ (0.5 * (w0 + w))
        self.r = self.gain * (p - self._p0 - self._integral)
        self._prev = (m, w, bias, fr)
        return self.r.tolist()


def armed_mask(t: np.ndarray, arm_delay: float) -> np.ndarray:
    return t >= t[0] + arm_delay if t.size else np.zeros(0, bool)


def latched_flag(t: np.ndarray, residual: np.ndarray, threshold: float,
                 arm_delay: float) -> np.ndarray:
    """The detector's latched flag (confirm_samples = 1) for one residual series."""
    above = (np.abs(residual) > threshold) & armed_mask(t, arm_delay)
    return np.maximum.accumulate(above).astype(float) if above.size else above.astype(float)


def alarm_episodes(t: np.ndarray, residual: np.ndarray, threshold: float,
                   mask: np.ndarray | None = None, clear_after: float = CLEAR_AFTER_S
                   ) -> list[float]:
    """Start times of alarm episodes: |r| > threshold, a new episode only after the residual
    stayed at or below it for ``clear_after`` (the self-clearing flag of the detector)."""
    above = np.abs(residual) > threshold
    if mask is not None:
        above &= mask
    ta = t[above]
    if ta.size == 0:
        return []
    starts = [float(ta[0])]
    gaps = np.flatnonzero(np.diff(ta) > clear_after)
    starts += [float(x) for x in ta[gaps + 1]]
    return starts
