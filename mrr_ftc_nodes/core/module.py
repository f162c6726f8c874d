"""One joint module's whole core: controller, observer, detector, health estimator.

:class:`JointModuleCore` is what a module node (or the offline runner) owns. It is fed only
with the module's own measurement ``(t, q, qdot, tau_s)`` and returns the motor command and
a small report. Nothing here knows other modules, link dynamics or ROS.

Input handling: a sample with a non-finite value, a magnitude beyond the ``input`` limits,
or a time that does not advance (duplicated or out-of-order stamps) is rejected. The module
then commands zero motor torque (the safe state chosen here: the brake or the joint's
friction holds it, and a zero command cannot inject energy), keeps its estimates untouched,
and reports ``state = 'invalid_input'`` with the reason. The next valid sample resumes
normal operation; the observer restarts from the measured velocity after a rejected sample
so the gap cannot show up as a residual spike.

Held joint: a sample may say which command was applied over the period it ends (``applied``:
the bridge's encoder ``effort[0]``, as a drive reports its torque). Zero while this module's
last command was not is a joint held by someone else (the bridge's brake, limp or detach
policy, or the probation of a module back after a loss): the commands then computed are not
applied, so neither the start blend nor the adaptation may run on across them (a blend that
runs on while the joint is braked winds the command up, and the jolt at the release reaches
the other modules through the chain: a neighbour read it as a torque-sensor fault). Each
such sample starts the hand-over again (:meth:`JointModuleCore.resync`: the detector
re-armed, the blend from the joint's state), and the first sample after the release
continues from the last held one. Carried by the samples themselves, the hold is seen in
order with them whatever the transport delivers late after a partition. A sample without
``applied`` (the offline runner, another drive) infers nothing.

Applied torque: where a sample says what was applied, that command is the observer's, the
K_tau estimator's and the isolation's input for the period it ends (eqs. 34-38 and 6 take
the torque the actuator was given), instead of the command this module sent last. They
differ when a command came late (realtime mode: the bridge keeps the one before on the
actuator) or was lost: assumed applied, it showed as a residual the size of the command's
change (false flags under message loss and in realtime runs with many late commands; README,
Failure handling). ``applied`` is the drive's set-point (what it was told to deliver), not
the torque it delivered: an effectiveness loss stays visible.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from mrr_ftc_nodes.core import status as st
from mrr_ftc_nodes.core.controller import AdaptiveController, Controller
from mrr_ftc_nodes.core.detector import FaultDetector
from mrr_ftc_nodes.core.health import EffectivenessEstimator
from mrr_ftc_nodes.core.isolation import ENCODER, SENSOR_CLASSES, FaultIsolator
from mrr_ftc_nodes.core.observer import VelocityObserver
from mrr_ftc_nodes.core.params import ModuleConfig
from mrr_ftc_nodes.core.trajectory import SineTrajectory

_LIMIT = {"q": "position", "qdot": "velocity", "tau_s": "torque"}
OK = "ok"
INVALID_INPUT = "invalid_input"


class ModuleOutput(NamedTuple):
    """What one step of a module produces (a named tuple: cheap to build every step)."""

    tau_c: float
    residual: float
    fault: bool
    fault_rising: bool
    k_hat: float
    q_d: float
    q_e: float
    state: str
    reason: str = ""
    fault_class: str = ""      # class of the latest detection ('' before any)


class JointModuleCore:
    """Controller (20)-(23), observer (34)-(38), detector and K_tau estimator of one module.

    ``controller`` replaces the adaptive controller by another one with the same interface
    (:class:`~mrr_ftc_nodes.core.controller.Controller`; the evaluation's baselines)."""

    def __init__(self, config: ModuleConfig, trajectory: SineTrajectory,
                 control_period: float, controller: Controller | None = None):
        if not (math.isfinite(control_period) and control_period > 0.0):
            raise ValueError(f"control_period: must be > 0 s, got {control_period!r}")
        self.config = config
        self.trajectory = trajectory
        self.control_period = control_period
        self.controller: Controller = (
            AdaptiveController(config.controller, config.nominal) if controller is None
            else controller)
        self.observer = VelocityObserver(config.observer, config.nominal)
        self.detector = FaultDetector(config.detector)
        self.health = EffectivenessEstimator(config.health, config.nominal,
                                             config.controller.stribeck, control_period)
        self.isolation = FaultIsolator(config.isolation, config.nominal, control_period)
        self._fault = False            # the module's flag: detector or a sensor signature
        self._health_saved: list[dict] = []     # K_tau fits of the last three windows
        iso = config.isolation
        self._save_every = max(1, round(max(iso.window, iso.step_window) / control_period))
        self._t_prev: float | None = None
        self._blend: tuple[float, float, float] | None = None   # t0, start error, its rate
        self._tau_applied = 0.0
        self._residual = 0.0
        self._max_gap = max(config.input.max_gap, 5.0 * control_period)
        self._handing_over = False     # the start blend is still far from q_d
        self.held = False              # the last sample said our command was not applied
        self._last_command = 0.0       # the last step's tau_c (not reset by resync)
        self._health_recentred = False  # in this commissioning window

    def step(self, t: float, q: float, qdot: float, tau_s: float,
             applied: float | None = None) -> ModuleOutput:
        """One control step from this module's own measurement at time ``t``; ``applied``:
        the command applied over the period this sample ends, if the sample says."""
        t, q, qdot, tau_s = float(t), float(q), float(qdot), float(tau_s)
        reason = self._reject_reason(t, q, qdot, tau_s)
        if reason:
            return self.reject(reason)
        self.samples, self.stale, self._reason = self.samples + 1, False, ""
        self.held = applied == 0.0 and self._last_command != 0.0
        if self.held:
            self.resync()                  # not applied: every sample starts the hand-over
        elif self._t_prev is not None and t - self._t_prev > self._max_gap:
            self.resync()                  # cut off meanwhile: a hand-over, not a period
            self.gaps += 1
        if applied is not None:
            # what the drive executed over the period that ended, not what we sent: a command
            # that came late or was lost left the one before on the actuator (docstring)
            self._tau_applied = applied
        first = self._t_prev is None
        dt = self.control_period if first else t - self._t_prev
        self._t_prev = t
        residual = self.observer.update(dt, qdot, tau_s, self._tau_applied)
        self._residual = residual
        q_d, qdot_d, qddot_d = self.trajectory(t)
        # K_tau is evidence only while the flag is down: a detection restarts its fit
        sensor_now = self.isolation.observe(dt, q, qdot, tau_s, self._tau_applied, qdot_d,
                                            judge=self.detector.armed,
                                            k_hat=(1.0 if self._fault
                                                   else self.health.detection_k_hat))
        if first:
            self._start_blend(t, q - q_d, qdot - qdot_d)
        adapt = True
        if self._blend is not None:
            q_d0 = q_d
            q_d, qdot_d, qddot_d = self._blended(t, q_d, qdot_d, qddot_d)
            adapt = abs(q_d - q_d0) <= self.config.controller.start_adaptation_hold
        if self._handing_over:
            self.detector.rearm()          # armed arm_delay after the hand-over, not during
        self._handing_over = not adapt
        self.detector.update(t, residual, qdot, q - q_d, self.health.detection_k_hat)
        self._recentre_health_when_due()
        rising = self._update_flag(t, sensor_now)     # K_tau restarted or frozen by class
        k_hat = self._update_health(dt, qdot, tau_s)
        out = self.controller.update(self.control_period, q, qdot, tau_s, q_d, qdot_d, qddot_d,
                                     adapt and not self.encoder_off)
        tau_c = 0.0 if self.encoder_off else out.tau_c
        self._tau_applied = self._last_command = tau_c
        return ModuleOutput(tau_c, residual, self._fault, rising, k_hat, q_d,
                            out.q_e, OK, "", self.fault_class)

    # --- isolation and its consequences ------------------------------------------------
    @property
    def fault(self) -> bool:
        """The module's fault flag: its detector's, or a sensor signature (isolation)."""
        return self._fault

    @property
    def fault_class(self) -> str:
        """Class of the latest detection ('' before any), see core/isolation.py."""
        dets = self.isolation.detections
        return dets[-1][1] if dets else ""

    @property
    def sensor_suspect(self) -> bool:
        """A sensor of this module is isolated as faulty (flag up): K_tau is frozen
        (invalid)."""
        return self._fault and self.fault_class in SENSOR_CLASSES

    @property
    def encoder_off(self) -> bool:
        """Policy: the encoder is faulty and ``isolation.policy_encoder`` is 'zero'."""
        return (self._fault and self.fault_class == ENCODER
                and self.config.isolation.policy_encoder == "zero")

    def _update_flag(self, t: float, sensor_now: str) -> bool:
        """The module's flag: the detector's, or a sensor signature once armed. On its rising
        edge the detection gets its class; a sensor signature seen within ``window`` after a
        residual detection names that detection instead."""
        iso = self.isolation
        armed = self.detector.armed
        if sensor_now and not armed:
            iso.sensor_fault = ""            # before arming no signature counts
        flag = self.detector.fault or bool(iso.sensor_fault)
        rising = flag and not self._fault
        self._fault = flag
        if rising:
            cls = iso.classify()
            iso.detections.append((t, cls))
            self._on_class(cls)
        elif (sensor_now and armed and iso.detections and iso.detections[-1][1]
              not in SENSOR_CLASSES and t - iso.detections[-1][0] <= iso.config.window):
            iso.detections[-1] = (iso.detections[-1][0], sensor_now)
            self._on_class(sensor_now)
        return rising

    def _on_class(self, cls: str) -> None:
        """K_tau: restarted on an actuator (or unknown) detection, as before isolation; put
        back to the fit of before the onset and frozen on a sensor detection."""
        if cls in SENSOR_CLASSES:
            if self._health_saved:
                self.health.load_state(self._health_saved[0])
        else:
            self.health.restart()

    def _recentre_health_when_due(self) -> None:
        """Self-commissioning calibrates the reported K_tau too: half-way through the window
        the estimator's reported reading is re-centred on its fit with K_tau = 1 (core/
        health.py), the assumption commissioning makes of the actuator anyway; the detector
        keeps judging the nominal-centred reading. Only on a module that has raised no flag
        since it started: after one, the healthy assumption is not safe."""
        learner = self.detector.learner
        if learner is None:
            return
        if not learner.second_half:
            self._health_recentred = False      # a restarted window: due again
        elif not (self._health_recentred or self._fault or self.isolation.detections):
            self.health.recentre_on_healthy()
            self._health_recentred = True

    def _update_health(self, dt: float, qdot: float, tau_s: float) -> float:
        if self.sensor_suspect:
            return self.health.k_hat
        if self.samples % self._save_every == 0 and not self._fault:
            self._health_saved = [*self._health_saved[-2:], self.health.state()]
        return self.health.update(dt, qdot, tau_s, self._tau_applied)

    # --- status: what the node reports ------------------------------------------------
    samples = 0          # samples offered (step and reject), per instance once counted
    rejected = 0         # of which refused
    gaps = 0             # hand-overs: a gap past input.max_gap, or a silence past the lease
    stale = False        # no measurement for input.timeout (mark_stale), until the next one
    _reason = ""         # why the last sample was refused, '' when it was accepted

    def reject(self, reason: str) -> ModuleOutput:
        """Refuse a sample (the caller found it malformed, or :meth:`step` did): zero
        command, estimates untouched, the observer restarts from the next measured velocity;
        reported as ERROR with ``reason`` until a sample is accepted."""
        self.samples, self.rejected, self.stale = self.samples + 1, self.rejected + 1, False
        self._reason = reason
        self._tau_applied = self._last_command = 0.0
        self.observer.v = None
        self.isolation.restart()
        return ModuleOutput(0.0, self._residual, self._fault, False,
                            self.health.k_hat, math.nan, math.nan, INVALID_INPUT, reason,
                            self.fault_class)

    def reset_fault(self) -> tuple[bool, str]:
        """Acknowledge a latched fault (maintenance); ``(accepted, message)``, the message
        saying what was done or why it was refused. The detector's rule decides (refused
        while its residual is still above the threshold); an accepted reset also clears a
        latched sensor fault, which rises again if its evidence persists. The class history
        is kept."""
        det = self.detector
        if not self._fault:
            return True, "no fault latched: nothing to reset"
        reason = det.acknowledge(self._t_prev) if det.fault else ""
        if reason:
            return False, f"reset refused: {reason}"
        self.isolation.sensor_fault = ""
        self.isolation.restart()
        self._fault = False
        when = "" if self._t_prev is None else f" at t = {self._t_prev:.3f} s"
        residual = "" if det.residual is None else f" (|e| = {abs(det.residual):.4g} rad/s)"
        return True, f"fault reset{when}{residual}"

    def mark_stale(self) -> None:
        """No measurement for ``input.timeout``: reported STALE until the next sample; the
        observer restarts from that sample's velocity (the caller commands zero meanwhile)."""
        self.stale = True
        self.observer.v = None
        self.isolation.restart()

    def continue_status(self, previous: JointModuleCore) -> None:
        """Take over the counters and the stale/refused state of the core this one replaces
        (a node rebuilds its core when parameters change; its report goes on)."""
        self.samples, self.rejected, self.gaps = previous.samples, previous.rejected, previous.gaps
        self.stale, self._reason, self.held = previous.stale, previous._reason, previous.held
        self._last_command = previous._last_command

    def status(self) -> st.Status:
        """Level, message and values of this module's health (``name`` left to the node)."""
        if self.stale:
            level, state = st.STALE, "stale"
            message = f"no measurement for more than {self.config.input.timeout:g} s"
        elif self._reason:
            level, message, state = st.ERROR, self._reason, INVALID_INPUT
        elif self._fault:
            level, state = st.WARN, "fault"
            t0, cls = (self.isolation.detections[-1] if self.isolation.detections
                       else (self.detector.first_detection or 0.0, "unknown"))
            message = f"{cls} fault latched at t = {t0:.3f} s"
        elif self.held:
            level, state = st.WARN, "held"
            message = "joint held: the drive applies none of its commands"
        elif self.samples == 0:
            level, message, state = st.OK, "waiting for measurements", "waiting"
        elif self.detector.commissioning:
            level, state = st.WARN, "commissioning"
            message = (f"commissioning: {self.detector.commissioned_time:.1f} of "
                       f"{self.config.detector.commissioning_time:g} s of motion learned")
        else:
            level, message, state = st.OK, "tracking", OK
        return st.Status(level, message, {
            "residual": f"{self._residual:.6g}", "threshold": f"{self.detector.threshold:.6g}",
            "k_hat": f"{self.health.k_hat:.4f}", "state": state,
            # what the detector's K_tau channel judges, and against what (core/health.py)
            "k_hat_detector": f"{self.health.detection_k_hat:.4f}",
            "k_threshold": f"{self.detector.k_threshold:.4f}",
            "k_hat_valid": "false" if self.sensor_suspect else "true",
            "fault_class": self.fault_class or "none",
            "fault_evidence": self.isolation.evidence if self._fault else "",
            "samples": str(self.samples), "rejected": str(self.rejected),
            "gaps": str(self.gaps)})

    @property
    def last_time(self) -> float | None:
        """Time of the last accepted sample (None before the first)."""
        return self._t_prev

    def resync(self) -> None:
        """Start a new time base (e.g. the simulation restarted at t = 0 after a pause): keep
        the learned estimates and the latched flag, restart the observer, the estimator's
        filters, the detector's arming and the start blend from the next sample."""
        self._t_prev = None
        self._tau_applied = 0.0
        self.observer.v = None
        self.detector.rearm()
        self.health.restart_filters()
        self.isolation.restart()

    def _start_blend(self, t0: float, err: float, err_rate: float) -> None:
        tau = self.config.controller.start_blend_time
        self._blend = (t0, err, err_rate) if tau > 0.0 and (err or err_rate) else None

    def _blended(self, t: float, q_d: float, qdot_d: float, qddot_d: float):
        """q_d + (a + b s) e^(-s/tau), s = t - t0, matching the start error and its rate."""
        t0, a, rate = self._blend
        tau = self.config.controller.start_blend_time
        s = t - t0
        if s > 20.0 * tau:
            self._blend = None
            return q_d, qdot_d, qddot_d
        b = rate + a / tau
        decay = math.exp(-s / tau)
        off = (a + b * s) * decay
        off_d = (b - (a + b * s) / tau) * decay
        off_dd = (-2.0 * b / tau + (a + b * s) / (tau * tau)) * decay
        return q_d + off, qdot_d + off_d, qddot_d + off_dd

    STATE_VERSION = 1

    def snapshot(self) -> dict:
        """The module's learned and detected state, as plain JSON-able data: adaptive
        estimate, K_tau fit, latched flag and detections (not the observer, which restarts
        from the measured velocity)."""
        return {"version": self.STATE_VERSION, "t": self._t_prev,
                "theta_hat": list(self.controller.theta_hat),
                "health": self.health.state(), "detector": self.detector.state(),
                "isolation": self.isolation.state()}

    def restore(self, state: dict) -> None:
        """Resume from :meth:`snapshot` output; ValueError (nothing changed) if it does not
        fit this module."""
        if not isinstance(state, dict) or state.get("version") != self.STATE_VERSION:
            raise ValueError(f"module state: expected a mapping with version "
                             f"{self.STATE_VERSION}")
        probe = JointModuleCore(self.config, self.trajectory, self.control_period)
        probe.controller.load_state(state["theta_hat"])
        probe.health.load_state(state["health"])
        probe.detector.load_state(state["detector"])
        probe.isolation.load_state(state.get("isolation", {}))
        self.controller.load_state(state["theta_hat"])
        self.health.load_state(state["health"])
        self.detector.load_state(state["detector"])
        self.isolation.load_state(state.get("isolation", {}))
        self._fault = self.detector.fault or bool(self.isolation.sensor_fault)

    def _reject_reason(self, t: float, q: float, qdot: float, tau_s: float) -> str:
        for name, value in (("t", t), ("q", q), ("qdot", qdot), ("tau_s", tau_s)):
            if not math.isfinite(value):
                return f"{name} is not finite ({value!r})"
        lim = self.config.input
        for name, value, bound in (("q", q, lim.max_abs_position),
                                   ("qdot", qdot, lim.max_abs_velocity),
                                   ("tau_s", tau_s, lim.max_abs_torque)):
            if abs(value) > bound:
                return f"|{name}| = {abs(value):.4g} exceeds input.max_abs_{_LIMIT[name]} " \
                       f"({bound:g})"
        if self._t_prev is not None and t <= self._t_prev:
            return f"time did not advance (t = {t!r} s after {self._t_prev!r} s)"
        return ""
