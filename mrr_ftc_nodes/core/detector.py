r"""Fault test and fault-flag policy (Section IV), one per module.

**The paper's test** (``method: threshold``): a fault is declared when
:math:`|e| > \varepsilon_f` (``threshold``), :math:`e` the observer residual of eq. (34).

**The envelope test** (``method: envelope``, the default) uses the same residual and two
things the module already has, because a single fixed threshold is set by the largest
fault-free residual, which occurs only in the few milliseconds when stiction holds the joint
(the nominal model of eq. 35 has no friction at :math:`\dot q = 0`, so the observer sees the
unbalanced command), while elsewhere the fault-free residual is an order of magnitude smaller:

* a **stick indicator** :math:`z_k = \max\big(e^{-(\dot q_k/v_s)^2},\ z_{k-1}
  e^{-\Delta t/\tau_z}\big)` (``stick_speed`` :math:`v_s`, ``stick_memory`` :math:`\tau_z`):
  1 while the joint is stuck, decaying once it moves again (the observer error settles in a
  few :math:`1/(K_1 + K_2/w + \dots)`); the residual threshold is
  :math:`\min(\varepsilon_f + \varepsilon_{stick} z,\ \varepsilon_{max})` (``threshold``,
  ``stick_threshold``, ``threshold_ceiling``; no ceiling when 0; ``mrr calibrate`` writes the
  calibrated single threshold there, so the test flags whatever the paper's test flags);
* a **tracking-error channel**: :math:`|q - q_d| > \varepsilon_q + \varepsilon_{q,stick} z`
  (``tracking_threshold``, ``tracking_stick_threshold``; 0 = off). It covers what the
  residual cannot see: a fault while the joint is stuck (the lost torque then only shows as
  the joint not following), where the residual's threshold is raised. Its stick term may be
  negative: a joint held by stiction can follow a slow reference more closely than a moving
  one (Section VI), and the line then falls while stuck (to at most a third of
  :math:`\varepsilon_q` as learned or calibrated; a line reaching zero is refused).

* a **K_tau channel**: the module's own effectiveness estimate (``core/health.py``, a
  least-squares fit of the motor equation with the coupling absorbed in its inertia term)
  below ``k_threshold`` (0 = off), judged from ``K_CHANNEL_AFTER_S`` after arming (the estimate's
  start transient). It integrates over its 1.5 s forgetting window, so it sees a mild fault
  that the residual, a derivative-like signal, only shows near its threshold.

A fault is declared when any channel is above its threshold for ``confirm_samples``
consecutive samples. With only ``threshold`` given (the other terms 0), the envelope test is
exactly the paper's.

**Self-commissioning** (``threshold: auto``, the default): the module learns every threshold
of its method from its own signals, :mod:`mrr_ftc_nodes.core.commissioning`, during the first
``commissioning_time`` seconds of motion after it is armed; meanwhile :attr:`commissioning`
is True (the module reports WARN "commissioning") and the residual test is not applied.
A fault during commissioning: the K_tau estimate still reports it, and when it falls below
``commissioning_k_guard`` the flag is raised (a rising edge like any detection) and the
commissioning restarts, so the envelope armed later is learned on the actuator as it is then
(the guard stays off while the flag is raised: it would restart the window for ever).
A milder fault during commissioning is learned as normal (a limit: it is not flagged, later
faults are detected against it).

:attr:`statistic` is the test normalised so that the flag rises above 1: the largest of
:math:`|e|/\varepsilon_e(z)`, :math:`|q_e|/\varepsilon_q(z)` and
:math:`(1 - \hat K_\tau)/(1 - K_{thr})`, during commissioning
:math:`(1 - \hat K_\tau)/(1 - K_{guard})` (from ``GUARD_AFTER_S`` of motion on: the
estimate's own start transient lasts about a second).

Flag policy, stated because the paper leaves it open: the test is armed ``arm_delay`` after
the first sample (the observer starts from the measured velocity and needs a few 1/K_1 to
settle; the controller's estimates start at nominal values).

* ``latch = True`` (default): once raised, the flag stays raised until :meth:`acknowledge`
  (a maintenance acknowledgement: ``~/reset_fault`` of the node, ``mrr reset``). The adaptive
  controller keeps the joint tracking, so a self-clearing flag would hide a degraded actuator.
  An acknowledgement is refused while the last residual is above the threshold (the fault is
  still there: the flag would rise again at once) and before any residual was evaluated since
  the (re)start (nothing is known yet); ``resets`` keeps the time of each accepted one.
  A test channel other than the residual still above its threshold raises the flag again
  at the next sample.
* ``latch = False``: the flag clears after the test stayed at or below its threshold for
  ``clear_after`` seconds.

``detections`` keeps the time of every rising edge; ``first_detection`` the first one.
"""
from __future__ import annotations

import math

from mrr_ftc_nodes.core.commissioning import Envelope, EnvelopeLearner
from mrr_ftc_nodes.core.params import DetectorConfig

OFF = Envelope(math.inf, 0.0)
GUARD_AFTER_S = 1.0   # the K_tau guard of commissioning starts after this much motion [s]
# The K_tau channel is judged from this long after arming: the estimate starts from its
# prior and reads low for about its 1.5 s forgetting window (most on a distal module). A
# learned threshold starts later anyway (after commissioning); one set by hand from here.
# (Isolation's K_tau-above-one rule starts after 1 s: the transient reads low, not high.)
K_CHANNEL_AFTER_S = 1.5


class StickIndicator:
    """The stick indicator z of the envelope test (see the module docstring): 1 while the
    joint is stuck, held and decayed with ``stick_memory`` once it moves again."""

    def __init__(self, stick_speed: float, stick_memory: float):
        self._inv_vs = 1.0 / stick_speed
        self._memory = stick_memory
        self.z = 0.0

    def update(self, dt: float, qdot: float) -> float:
        x = qdot * self._inv_vs
        stuck = math.exp(-x * x)
        held = self.z * math.exp(-dt / self._memory) if dt > 0.0 else self.z
        self.z = stuck if stuck > held else held
        return self.z


class FaultDetector:
    """Threshold or envelope test with self-commissioning and a latch/clear policy."""

    def __init__(self, config: DetectorConfig):
        self.config = config
        self.fault = False
        self.detections: list[float] = []
        self.resets: list[float | None] = []     # times of accepted acknowledgements
        self.residual: float | None = None       # the last residual evaluated
        # the residual's threshold at the last sample (raised near stick; NaN while the
        # test is not applied: before arming, while commissioning)
        self.residual_threshold = math.nan
        self.statistic = 0.0
        self._above = 0
        self._below_since: float | None = None
        self._armed_at: float | None = None
        self._last_t = -math.inf
        self._stick = StickIndicator(config.stick_speed, config.stick_memory)
        self.learner: EnvelopeLearner | None = None
        if config.auto:
            self.learner = EnvelopeLearner(
                config.commissioning_time, config.commissioning_margin,
                config.commissioning_stick_margin, config.commissioning_k_step,
                config.motion_speed, config.commissioning_tracking_margin)
            self.residual_envelope, self.tracking_envelope = OFF, OFF
            self.k_threshold = 0.0
        elif config.method == "threshold":
            self.residual_envelope, self.tracking_envelope = Envelope(config.threshold, 0.0), OFF
            self.k_threshold = 0.0
        else:
            self.k_threshold = config.k_threshold
            self.residual_envelope = Envelope(
                config.threshold, config.stick_threshold,
                config.threshold_ceiling if config.threshold_ceiling > 0.0 else math.inf)
            self.tracking_envelope = (
                Envelope(config.tracking_threshold, config.tracking_stick_threshold)
                if config.tracking_threshold > 0.0 else OFF)
        self.threshold = math.nan if self.commissioning else self.residual_envelope.c0

    @property
    def armed(self) -> bool:
        return self._armed_at is not None and self._last_t >= self._armed_at

    @property
    def commissioning(self) -> bool:
        """Still learning its thresholds (``threshold: auto``)."""
        return self.learner is not None

    @property
    def commissioned_time(self) -> float:
        """Seconds of motion learned so far (the full window once armed)."""
        return (self.learner.motion_time if self.learner is not None
                else self.config.commissioning_time)

    def reset(self) -> None:
        """Acknowledge: clear the flag (it rises again if the test is still above)."""
        self.fault = False
        self._above = 0
        self._below_since = None

    def acknowledge(self, t: float | None) -> str:
        """Clear a latched flag at time ``t`` (of the last sample), unless the rule refuses:
        '' when cleared (or nothing was latched), else the reason it was refused."""
        if not self.fault:
            return ""
        if self.residual is None:
            return ("no residual evaluated since the start yet: the fault is not known to be "
                    "gone (reset once measurements come)")
        if abs(self.residual) > self.threshold:
            return (f"the residual |e| = {abs(self.residual):.4g} rad/s is still above the "
                    f"threshold {self.threshold:g} rad/s: the fault is still there")
        self.reset()
        self.resets.append(t)
        return ""

    def rearm(self) -> None:
        """Wait ``arm_delay`` again from the next sample (after a restart of the time base);
        what was learned is kept."""
        self._armed_at = None
        self._above = 0

    def state(self) -> dict:
        return {"fault": self.fault, "detections": list(self.detections),
                "resets": list(self.resets)}

    def load_state(self, state: dict) -> None:
        """Resume a latched flag and the detection history (re-armed as after a start)."""
        detections = [float(t) for t in state.get("detections", [])]
        fault = state.get("fault", False)
        if not isinstance(fault, bool):
            raise ValueError("detector state: 'fault' must be true or false")
        resets = [None if t is None else float(t) for t in state.get("resets", [])]
        self.fault = fault and self.config.latch
        self.detections = detections
        self.resets = resets

    @property
    def first_detection(self) -> float | None:
        return self.detections[0] if self.detections else None

    def update(self, t: float, residual: float, qdot: float = 0.0, q_e: float = 0.0,
               k_hat: float = 1.0) -> bool:
        """Feed one sample (residual, own velocity, tracking error, K_tau estimate);
        return True on a rising edge of the flag."""
        cfg = self.config
        dt = t - self._last_t if self._armed_at is not None else 0.0
        if self._armed_at is None:
            self._armed_at = t + cfg.arm_delay
        self._last_t = t
        self.residual = residual
        z = self._stick.update(dt, qdot)
        if t < self._armed_at:
            self.statistic = 0.0
            self.residual_threshold = math.nan
            return False
        learner = self.learner
        if learner is not None:
            self.residual_threshold = math.nan
            guarding = learner.motion_time >= GUARD_AFTER_S and not self.fault
            self.statistic = ((1.0 - k_hat) / (1.0 - cfg.commissioning_k_guard) if guarding
                              else 0.0)
            if guarding and k_hat < cfg.commissioning_k_guard:
                learner.restart()
                return self._above_threshold(t)
            if learner.add(dt, residual, q_e, qdot, z, k_hat):
                self._arm_learned()
            return self._below_threshold(t)
        thr_r = self.residual_threshold = self.residual_envelope.at(z)
        thr_e = self.tracking_envelope.at(z)
        a_r, a_e = abs(residual), abs(q_e)
        k_thr = self.k_threshold if t >= self._armed_at + K_CHANNEL_AFTER_S else 0.0
        self.statistic = max(a_r / thr_r, a_e / thr_e,
                             (1.0 - k_hat) / (1.0 - k_thr) if k_thr > 0.0 else 0.0)
        if a_r > thr_r or a_e > thr_e or k_hat < k_thr:
            return self._above_threshold(t)
        return self._below_threshold(t)

    def _arm_learned(self) -> None:
        residual, tracking = self.learner.envelopes()
        k_thr = self.learner.k_threshold()
        if self.config.method == "threshold":
            residual, tracking, k_thr = Envelope(residual.c0, 0.0), OFF, 0.0
        self.residual_envelope, self.tracking_envelope = residual, tracking
        self.k_threshold = k_thr
        self.threshold = residual.c0
        self.learner = None

    def _above_threshold(self, t: float) -> bool:
        self._above += 1
        self._below_since = None
        if not self.fault and self._above >= self.config.confirm_samples:
            self.fault = True
            self.detections.append(t)
            return True
        return False

    def _below_threshold(self, t: float) -> bool:
        self._above = 0
        if self.fault and not self.config.latch:
            if self._below_since is None:
                self._below_since = t
            if t - self._below_since >= self.config.clear_after:
                self.fault = False
                self._below_since = None
        return False
