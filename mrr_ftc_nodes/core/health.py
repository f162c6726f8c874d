r"""Local estimate of the actuator effectiveness :math:`\hat K_\tau` ("health", Section V).

The controller's adaptive estimate does not identify :math:`K_\tau` (it only needs
:math:`\vartheta = \theta/K_\tau` to make the tracking error small), so a dedicated estimator
fits the module's own motor equation, eqs. (6) and (8):

.. math::

    K_\tau \tau_c - M\ddot q - B\dot q - F_c s - F_s e^{-F_\tau\dot q^2} s - c
        = \frac{\eta\tau_s + \mu}{\gamma},\qquad s = \mathrm{sat}(\dot q)

with unknowns :math:`p = [K_\tau, M, B, F_c, F_s, c]`. :math:`M` also absorbs the part of
the coupling :math:`\delta_i` of eq. (7) that correlates with the joint's own acceleration;
:math:`c` absorbs offsets. Every signal goes through the same first-order filter
:math:`H(s) = a/(s+a)` (``filter_hz``); the filtered acceleration is the derivative of the
filtered velocity, so no raw differentiation is needed.

The fit is exponentially weighted least squares with a Gaussian prior around the nominal
model (ridge regularisation, re-weighted every update so the prior neither fades nor
accumulates):

.. math::

    \hat p = \arg\min_p \sum_k \lambda^{N-k}(y_k - \phi_k^T p)^2 + (p - p_0)^T R (p - p_0),
    \quad R = \mathrm{diag}(\sigma_j^{-2})

It is needed because, when the link load is nearly proportional to the joint acceleration
(outer joints), :math:`K_\tau` and :math:`M` can trade against each other along one
direction that the data do not see; the prior on :math:`M` (known from the data sheet) pins
that direction. Updates are skipped while the command is too small to carry information, and
wherever friction is not the model's sign function: right after a velocity reversal, and
while the joint sticks (:math:`|\dot q|` below ``stick_speed``) and for 2 filter time
constants after it, since the filters still hold the stuck samples. The stick guard matters
when a joint stops before it reverses: the measured velocity can stay a hair above zero
(so the sign, and the reversal guard, still say "moving forward") while the controller
swings its command through zero against the stuck joint's reactive friction. A handful of
such samples, where the command and the friction term are nearly collinear everywhere else,
pulled a Section VI module's estimate to nearly zero after a K_tau = 0.2 fault, its friction
terms to negative values (README, Limits).

When the module's own detector raises its flag, :meth:`restart` drops the pre-fault data:
least squares over data from two regimes (K_tau = 1 and K_tau = 0.3) is not a compromise but
can be wildly off along the weak direction (seen: K_tau estimate 0 for two seconds after the
Section V joint-3 fault with forgetting alone). Forgetting still tracks slow drifts and any
change the detector misses.

**Two readings of one fit.** The prior's centre is the nominal model, and a module placed in
a chain its data sheet does not describe (friction, the rotor coupling of eq. 7 that
correlates with its own motion) reads a healthy actuator low, by the share of the mismatch
that lies along the command's direction, and a fault lower still. Self-commissioning
(``detector.threshold: auto``) assumes a healthy actuator for its thresholds; half-way
through its window :meth:`EffectivenessEstimator.recentre_on_healthy` also takes the fit
with :math:`K_\tau = 1` as a second prior centre for every other parameter (at most
``RECENTRE_CLIP`` prior standard deviations from the nominal one). Both centres weigh the
same data, so the second reading is a solve of the same normal equations with the prior's
term moved, :math:`I^{-1}(v + R(p_c - p_0))`:

* :attr:`EffectivenessEstimator.k_hat`, the reported :math:`\hat K_\tau` (status, metrics,
  state), is the re-centred reading: the weak directions of the fit resolve toward the
  module's own healthy data instead of the data sheet;
* :attr:`EffectivenessEstimator.detection_k_hat`, the nominal-centred reading, is what the
  detector's K_tau channel, its commissioning guard and the isolation judge, so their
  thresholds and rules keep what was measured on them. Judged on the re-centred reading, a
  Section V base going limp moved the middle module's estimate onto a threshold
  ``commissioning_k_step`` below its healthy reading, and a larger step delayed Section V's
  mild faults by up to seconds (README, Choices, Health K_tau).

Before re-centring (a calibrated module never re-centres, nor one that raised a flag before
its window's half) the two readings are the same. What re-centring cannot remove: a change
of the neighbours' motion (a braked base) still moves the coupling the fit absorbed.

Limit, said plainly: :math:`K_\tau` and the torque-sensor gain enter the equation almost
alike, so a sensor-gain error of a few percent biases :math:`\hat K_\tau` by about as much.
"""
from __future__ import annotations

import math

import numpy as np

from mrr_ftc_nodes.core.params import HealthConfig, NominalModel

# Hold-off after the joint leaves the stick band, in filter time constants: the stuck samples'
# share of the filtered signals is then e^-2. With 4 (as after a restart) a Section V tip
# module's estimate drifted back toward its prior after a mild fault and its K_tau channel
# flagged the fault much later (README, Limits).
STICK_HOLD_TIME_CONSTANTS = 2.0
# How far recentre_on_healthy may move a parameter's prior centre from the nominal model, in
# that parameter's prior standard deviations.
RECENTRE_CLIP = 3.0


class EffectivenessEstimator:
    """Filtered-regressor, prior-regularised least squares estimate of K_tau."""

    def __init__(self, config: HealthConfig, nominal: NominalModel, stribeck: float,
                 control_period: float):
        self.config = config
        self.nominal = nominal
        self.stribeck = stribeck
        self._rate = 2.0 * math.pi * config.filter_hz        # the filter's pole [1/s]
        self._period = control_period
        self._alpha = 1.0 - math.exp(-self._rate * control_period)
        self._every = max(1, round(1.0 / (config.update_rate * control_period)))
        self._lambda = math.exp(-self._every * control_period / config.forgetting_time)
        m = nominal.rotor_inertia * nominal.gear_ratio
        self._p0 = np.array([1.0, m, nominal.viscous, nominal.coulomb, nominal.static, 0.0])
        sigma = np.array(config.prior_std) * np.array([1.0, m, 1.0, 1.0, 1.0, 1.0])
        self._prior = np.diag((config.equation_noise / sigma) ** 2)
        self._info = self._prior.copy()           # sum of weighted phi phi^T, plus R
        self._vec = self._prior @ self._p0        # sum of weighted phi y, plus R p0
        self.p = self._p0.copy()                  # the fit around the nominal model
        self.centre = self._p0.copy()             # the re-centred prior (recentre_on_healthy)
        self._shift = np.zeros(6)                 # R (centre - p0)
        self.p_reported = self.p.copy()           # the fit around the re-centred prior
        self._filt: list[float] | None = None     # [tau_c, qdot, sign, exp*sign, load]
        self._prev_qdot_f = 0.0
        self._count = 0
        time_constant = 1.0 / (2.0 * math.pi * config.filter_hz * control_period)  # samples
        self._holdoff_samples = round(4.0 * time_constant)
        self._holdoff = self._holdoff_samples     # the filters start from one raw sample
        self._stick_holdoff = round(STICK_HOLD_TIME_CONSTANTS * time_constant)

    def restart(self) -> None:
        """Forget the data of before a detected change (a fault) and wait until the
        filters no longer hold pre-change signals (4 filter time constants)."""
        self._info = self._prior.copy()
        self._vec = self._prior @ self._p0
        self._holdoff = self._holdoff_samples

    def recentre_on_healthy(self) -> None:
        r"""Take the fit with :math:`K_\tau = 1` as the reported reading's prior centre of
        every other parameter (module docstring): the Gaussian posterior's mean of
        :math:`p_{2..6}` given :math:`p_1 = 1`,
        :math:`\hat p_r - I_{rr}^{-1} I_{r1} (1 - \hat p_1)` with :math:`I` the
        information matrix, each at most ``RECENTRE_CLIP`` prior standard deviations from
        the nominal model, so a window with little excitation cannot put it anywhere."""
        p = np.linalg.solve(self._info, self._vec)
        rest = slice(1, 6)
        conditional = p[rest] - np.linalg.solve(
            self._info[rest, rest], self._info[rest, 0]) * (1.0 - p[0])
        reach = RECENTRE_CLIP * self.config.equation_noise / np.sqrt(np.diag(self._prior))
        centre = self._p0.copy()
        centre[rest] += np.clip(conditional - centre[rest], -reach[rest], reach[rest])
        self._set_centre(centre)

    def _set_centre(self, centre: np.ndarray) -> None:
        self.centre = centre
        self._shift = self._prior @ (centre - self._p0)
        self.p_reported = np.linalg.solve(self._info, self._vec + self._shift)

    def restart_filters(self) -> None:
        """Keep the fit, restart the signal filters from the next sample (with hold-off)."""
        self._filt = None
        self._holdoff = self._holdoff_samples

    def state(self) -> dict:
        """What a restarted module needs to resume: the fit (not the filter memory)."""
        return {"p": self.p.tolist(), "info": self._info.tolist(), "vec": self._vec.tolist(),
                "centre": self.centre.tolist()}

    def load_state(self, state: dict) -> None:
        """Resume a fit saved by :meth:`state`; the filters start afresh (with hold-off).
        A state without ``centre`` (saved before the reported reading could be re-centred)
        reports the nominal-centred fit."""
        p, info, vec = (np.array(state[k], dtype=float) for k in ("p", "info", "vec"))
        centre = np.array(state.get("centre", self._p0), dtype=float)
        if p.shape != (6,) or info.shape != (6, 6) or vec.shape != (6,) \
                or centre.shape != (6,) \
                or not all(np.all(np.isfinite(x)) for x in (p, info, vec, centre)):
            raise ValueError(
                "health state: expected finite p[6], info[6][6], vec[6], centre[6]")
        self.p, self._info, self._vec = p, info, vec
        self._set_centre(centre)

    @property
    def k_hat(self) -> float:
        """The reported estimate of K_tau (re-centred once commissioned), clipped to the
        physical range [0, 1.5]."""
        return _clipped(float(self.p_reported[0]))

    @property
    def detection_k_hat(self) -> float:
        """The nominal-centred estimate of K_tau, which the detector and the isolation
        judge (module docstring), clipped like :attr:`k_hat`."""
        return _clipped(float(self.p[0]))

    def update(self, dt: float, qdot: float, tau_s: float, tau_c_applied: float) -> float:
        """Feed one sample (the command applied over the period that ended now)."""
        n = self.nominal
        s = (qdot > 0.0) - (qdot < 0.0)
        es = math.exp(-self.stribeck * qdot * qdot) * s
        load = (n.sensor_gain * tau_s + n.sensor_offset) / n.gear_ratio      # eq. (8)
        raw = (tau_c_applied, qdot, float(s), es, load)
        cfg = self.config
        if abs(qdot) < cfg.stick_speed:
            self._holdoff = max(self._holdoff, self._stick_holdoff)
        f = self._filt
        if f is None:
            self._filt = list(raw)
            self._prev_qdot_f = qdot
            return self.k_hat
        # the filter's step over the time that passed: a lost sample leaves a gap of two
        # periods, and a one-period step then made the filtered velocity's derivative half
        # what it was (the inertia term of the fit wrong at every gap: a healthy module's
        # estimate fell for seconds under a few percent of lost samples; README, loss)
        a = self._alpha if abs(dt - self._period) <= 1e-9 else 1.0 - math.exp(-self._rate * dt)
        for i in range(5):
            f[i] += a * (raw[i] - f[i])
        qddot_f = (f[1] - self._prev_qdot_f) / dt
        self._prev_qdot_f = f[1]
        self._count += 1
        if self._holdoff > 0:
            self._holdoff -= 1
            return self.k_hat
        if (self._count % self._every or abs(f[0]) < cfg.min_excitation
                or abs(f[2]) < cfg.reversal_guard):
            return self.k_hat
        phi = np.array((f[0], -qddot_f, -f[1], -f[2], -f[3], -1.0))   # eqs. (6), (11)
        lam = self._lambda
        self._info = lam * self._info + np.outer(phi, phi) + (1.0 - lam) * self._prior
        self._vec = lam * self._vec + phi * f[4] + (1.0 - lam) * (self._prior @ self._p0)
        self.p = np.linalg.solve(self._info, self._vec)
        # a solve of its own: one with both right-hand sides differs in the last bits, and
        # the detector's reading stays exactly what it was before re-centring existed
        self.p_reported = (np.linalg.solve(self._info, self._vec + self._shift)
                           if self._shift.any() else self.p)
        return self.k_hat


def _clipped(k: float) -> float:
    return 0.0 if k < 0.0 else 1.5 if k > 1.5 else k
