r"""Baselines for the evaluation (offline only): controllers and fault detectors to compare
the decentralised scheme with, and the closed loop that runs any of them.

Everything here is evaluation code. The centralised baselines see the whole chain — every
joint's state and command and a model built from the hardware list — which no module of the
decentralised scheme can; they live in ``mrr_sim_bridge`` and nothing in
``mrr_ftc_nodes.core`` imports them.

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

:func:`simulate` runs one scenario with one controller and any set of detectors at once —
the detectors are passive, so all of them watch the same closed loop — and returns the
time series as arrays (:class:`Trace`). :func:`run` is what :func:`runner.run` delegates to
when a scenario has an ``evaluation`` block (``mrr scenario X --set
evaluation.controller=pid``): it writes the usual ``metrics.json``, time series and plots
with the chosen detector's residual and flag in the ``residual`` and ``fault`` channels.
"""
from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from operator import mul
from pathlib import Path

import numpy as np
import pybullet

from mrr_ftc_nodes.core.controller import AdaptiveController, ControlOutput, boundary_sat
from mrr_ftc_nodes.core.module import JointModuleCore
from mrr_ftc_nodes.core.observer import VelocityObserver
from mrr_ftc_nodes.core.params import ConfigError, ModuleConfig, NominalModel
from mrr_ftc_nodes.core.timebase import stamp_time
from mrr_sim_bridge.physics.chain import GRAVITY, _quiet_client, build_urdf
from mrr_sim_bridge.physics.hardware import ModuleHardware
from mrr_sim_bridge.runner import apply_event
from mrr_sim_bridge.scenario import (
    EVALUATION_CONTROLLERS,
    EVALUATION_DETECTORS,
    Scenario,
)

CONTROLLERS = EVALUATION_CONTROLLERS
DETECTORS = EVALUATION_DETECTORS
DEFAULT_GMO_GAIN = 50.0
_PYTHON_UPTO = 8    # chains up to this long: plain-Python linear algebra (faster than numpy)
CLEAR_AFTER_S = 1.0  # an alarm episode ends after this long below threshold (alarm counting)

UNITS = {"ours": "rad/s", "paper_observer": "rad/s", "tracking_error": "rad", "gmo": "N m"}


# --------------------------------------------------------------------------- selection
@dataclass(frozen=True)
class Method:
    """Which controller closes the loop, which detector's residual and flag are reported."""

    controller: str = "ours"
    detector: str = "ours"
    thresholds: Mapping[str, float] | None = None   # per module, for a detector other than ours
    pid_integral_gain: float | None = None           # one K_I for all modules; None: the rule
    gmo_gain: float = DEFAULT_GMO_GAIN
    computed_torque_bandwidth: float | str | None = None  # k [1/s], "matched"; None: lambda

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ConfigError(f"evaluation.controller: must be one of {', '.join(CONTROLLERS)}"
                              f", got {self.controller!r}")
        if self.detector not in DETECTORS:
            raise ConfigError(f"evaluation.detector: must be one of {', '.join(DETECTORS)}, "
                              f"got {self.detector!r}")

    @classmethod
    def of(cls, scenario: Scenario) -> Method:
        ev = dict(scenario.evaluation or {})
        return cls(controller=ev.get("controller", "ours"), detector=ev.get("detector", "ours"),
                   thresholds=ev.get("thresholds"),
                   pid_integral_gain=ev.get("pid_integral_gain"),
                   gmo_gain=float(ev.get("momentum_observer_gain", DEFAULT_GMO_GAIN)),
                   computed_torque_bandwidth=ev.get("computed_torque_bandwidth"))


# --------------------------------------------------------------------------- model
def nominal_friction(nominal: NominalModel, w: float, sign: float) -> float:
    """Rotor-side friction of eq. (4) with the nominal parameters; ``sign`` = sat(.) used."""
    return nominal.viscous * w + (nominal.coulomb
                                  + nominal.static * math.exp(-nominal.stribeck * w * w)) * sign


class ChainModel:
    """The rigid-body model of the whole chain, independent of the plant's pybullet client.

    Links and rotors from the hardware list, the given payload at the tip; ``M_tot(q) =
    M_link(q) + M_rot`` as the plant builds it (rotor i on link i-1), ``bias = C qdot + g``.
    """

    def __init__(self, hardware: Sequence[ModuleHardware], *, gravity: bool,
                 payload_mass: float = 0.0):
        self.n = n = len(hardware)
        self.gamma = np.array([float(m.actuator.gear_ratio) for m in hardware])
        rotor = np.array([float(m.actuator.rotor_inertia) for m in hardware])
        a = np.zeros((n, n))
        for i in range(n):
            a[i, :i] = 1.0
            a[i, i] = self.gamma[i]
        self.m_rot = np.einsum("i,ij,ik->jk", rotor, a, a)
        self._client = p = _quiet_client()
        p.setGravity(0.0, -GRAVITY if gravity else 0.0, 0.0)
        fd, path = tempfile.mkstemp(prefix="mrr_model_", suffix=".urdf")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(build_urdf(hardware, payload_mass))
            self._body = p.loadURDF(path, useFixedBase=True,
                                    flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(path)
        for j in range(-1, p.getNumJoints(self._body)):
            p.changeDynamics(self._body, j, linearDamping=0.0, angularDamping=0.0,
                             jointDamping=0.0)
        self._mm = p.calculateMassMatrix
        self._id = p.calculateInverseDynamics
        self._zeros = [0.0] * n
        self._m_rot_rows = self.m_rot.tolist()
        self.gamma_list = self.gamma.tolist()

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        return np.asarray(self._mm(self._body, list(q))) + self.m_rot

    def mass_rows(self, q: list[float]) -> list[list[float]]:
        """mass_matrix as a list of rows (cheaper than numpy for short chains)."""
        return [[a + b for a, b in zip(row, rot, strict=True)]
                for row, rot in zip(self._mm(self._body, q), self._m_rot_rows, strict=True)]

    def bias(self, q: Sequence[float], qdot: Sequence[float]) -> list[float]:
        """C(q, qdot) qdot + g(q), joint side."""
        return self._id(self._body, list(q), list(qdot), self._zeros)

    def close(self) -> None:
        if self._client is not None:
            try:
                self._client.disconnect()
            except pybullet.error:
                pass
            self._client = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------- controllers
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
    """Stands in for a module's controller when a centralised controller computes the
    commands: returns the command set for this step, so the module's observer, detector and
    K_tau estimator see exactly what the motor was asked for."""

    def __init__(self, config: ModuleConfig):
        self.lam = config.controller.lam
        self.tau = 0.0
        self.saturated = False
        self.theta_hat = []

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
        if n <= _PYTHON_UPTO:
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


# --------------------------------------------------------------------------- detectors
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
        if self.n > _PYTHON_UPTO:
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


# --------------------------------------------------------------------------- closed loop
@dataclass
class Trace:
    """Arrays of one run (rows = control steps, columns = modules)."""

    names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    q_d: np.ndarray
    tau_c: np.ndarray
    tau_s: np.ndarray
    k_true: np.ndarray
    k_hat: np.ndarray
    ours_fault: np.ndarray
    residuals: dict[str, np.ndarray]
    wall_time: float
    cores: list[JointModuleCore]


def build_cores(scenario: Scenario, controller: str,
                pid_integral_gain: float | None = None) -> list[JointModuleCore]:
    """One module core per module, its controller replaced for the pd/pid/ct baselines."""
    cores = []
    for m in scenario.modules:
        config = frozen_config(m.config) if controller == "pd" else m.config
        core = JointModuleCore(config, m.trajectory, scenario.control_period)
        if controller == "pid":
            core.controller = PIDController(m.config, pid_integral_gain)
        elif controller == "computed_torque":
            core.controller = HeldCommand(m.config)
        cores.append(core)
    return cores


def simulate(scenario: Scenario, controller: str = "ours", *,
             detectors: Sequence[str] = DETECTORS, method: Method | None = None,
             on_step: Callable[[int, float], None] | None = None) -> Trace:
    """Run the closed loop with ``controller`` and record every requested detector's residual.

    The loop is runner.run's: events at the first control instant at or after their time,
    sensors -> commands -> ``physics_rate/control_rate`` physics steps with the command held.
    Passive detectors get each sample and the commands applied over the period that ended.
    """
    from mrr_sim_bridge.runner import build_plant

    method = method or Method(controller=controller)
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller: must be one of {', '.join(CONTROLLERS)}, "
                          f"got {controller!r}")
    unknown = [d for d in detectors if d not in DETECTORS]
    if unknown:
        raise ConfigError(f"detector: must be one of {', '.join(DETECTORS)}, got {unknown[0]!r}")
    names = scenario.names
    n = len(names)
    index = {name: i for i, name in enumerate(names)}
    plant = build_plant(scenario)
    cores = build_cores(scenario, controller, method.pid_integral_gain)
    need_model = controller == "computed_torque" or "gmo" in detectors
    model = (ChainModel([m.hardware for m in scenario.modules], gravity=scenario.gravity,
                        payload_mass=scenario.payload_mass) if need_model else None)
    ct = (ComputedTorque(scenario, model, method.computed_torque_bandwidth)
          if controller == "computed_torque" else None)
    paper = ([PaperObserver(m.config) for m in scenario.modules]
             if "paper_observer" in detectors else None)
    gmo = (MomentumObserver(model, [m.config.nominal for m in scenario.modules],
                            method.gmo_gain) if "gmo" in detectors else None)
    want_te = "tracking_error" in detectors
    n_steps = int(round(scenario.duration * scenario.control_rate)) + 1
    dt = scenario.control_period
    substeps = scenario.substeps
    pending = list(scenario.events)
    k_true = [1.0] * n
    applied = [0.0] * n
    rows: list[tuple] = []
    r_paper: list[list[float]] = []
    r_gmo: list[list[float]] = []
    r_te: list[list[float]] = []
    rng_n = range(n)
    wall0 = time.perf_counter()
    try:
        for k in range(n_steps):
            t = stamp_time(k * dt)     # as runner.run: the time a module reads from a stamp
            while pending and pending[0].t <= t + 1e-9:
                apply_event(plant, pending.pop(0), index, k_true)
            samples = plant.read_sensors()
            if ct is not None:
                taus = ct.commands(t, [s.q for s in samples], [s.qdot for s in samples])
                for core, tau, sat in zip(cores, taus, ct.saturated, strict=True):
                    core.controller.tau = tau
                    core.controller.saturated = sat
            outs = [core.step(t, s.q, s.qdot, s.tau_s) for core, s in zip(cores, samples,
                                                                           strict=True)]
            commands = [o.tau_c for o in outs]
            if paper is not None:
                r_paper.append([paper[i].update(dt, samples[i].qdot, samples[i].tau_s,
                                                applied[i]) for i in rng_n])
            if gmo is not None:
                r_gmo.append(gmo.update(dt, [s.q for s in samples], [s.qdot for s in samples],
                                        applied))
            if want_te:
                r_te.append([samples[i].q - outs[i].q_d for i in rng_n])
            rows.append((t, [s.q for s in samples], [o.q_d for o in outs], commands,
                         [s.tau_s for s in samples], list(k_true), [o.k_hat for o in outs],
                         [o.residual for o in outs], [float(o.fault) for o in outs],
                         [s.qdot for s in samples]))
            if on_step is not None:
                on_step(k, t)
            applied = commands
            plant.apply_commands(commands)
            plant.advance(substeps)
    finally:
        plant.close()
        if model is not None:
            model.close()
    wall = time.perf_counter() - wall0
    cols = list(zip(*rows, strict=True))
    arr = [np.asarray(c, dtype=float) for c in cols]
    residuals = {}
    if "ours" in detectors:
        residuals["ours"] = arr[7]
    if paper is not None:
        residuals["paper_observer"] = np.asarray(r_paper)
    if want_te:
        residuals["tracking_error"] = np.asarray(r_te)
    if gmo is not None:
        residuals["gmo"] = np.asarray(r_gmo)
    return Trace(names, arr[0], arr[1], arr[9], arr[2], arr[3], arr[4], arr[5], arr[6], arr[8],
                 residuals, wall, cores)


# --------------------------------------------------------------------------- threshold tests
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


# --------------------------------------------------------------------------- runner hook
def run(scenario: Scenario, out: Path | None = None, *, progress: bool = False,
        plots: bool = True, csv_rate: float = 200.0,
        on_step: Callable[[int, float], None] | None = None):
    """runner.run for a scenario with an ``evaluation`` block: the chosen controller closes
    the loop, the chosen detector's residual and latched flag fill ``residual``/``fault``."""
    from mrr_sim_bridge import runner
    from mrr_sim_bridge.report import Recorder, compute_metrics, write_outputs

    method = Method.of(scenario)
    names = scenario.names
    if method.detector == "ours":
        thresholds = runner.thresholds_of(scenario)
    else:
        given = dict(method.thresholds or {})
        missing = [nm for nm in names if nm not in given]
        extra = sorted(set(given) - set(names))
        if extra:
            raise ConfigError(f"evaluation.thresholds: {extra[0]!r} is not a module of the "
                              f"scenario ({', '.join(names)})")
        if missing:
            raise ConfigError(f"evaluation.thresholds.{missing[0]}: required for detector "
                              f"{method.detector} (unit {UNITS[method.detector]}; `mrr campaign`"
                              " reports calibrated values)")
        thresholds = {nm: float(given[nm]) for nm in names}
    if progress:
        from tqdm import tqdm

        n_steps = int(round(scenario.duration * scenario.control_rate)) + 1
        bar = tqdm(total=n_steps, desc=f"{scenario.name} [{method.controller}/"
                                        f"{method.detector}]", unit="step", mininterval=0.5,
                   leave=False)

        def step_hook(k, t):
            if k % 1000 == 0:
                bar.update(min(1000, n_steps - bar.n))
            if on_step is not None:
                on_step(k, t)
    else:
        bar, step_hook = None, on_step
    try:
        trace = simulate(scenario, method.controller, detectors=(method.detector,),
                         method=method, on_step=step_hook)
    finally:
        if bar is not None:
            bar.close()
    armed_after = runner.armed_after_of(scenario)
    residual = trace.residuals[method.detector]
    rec = Recorder(names, trace.t.size)
    for i, name in enumerate(names):
        ch = rec.data[name]
        fault = (trace.ours_fault[:, i] if method.detector == "ours" else
                 latched_flag(trace.t, residual[:, i], thresholds[name], armed_after[name]))
        for key, values in (("q", trace.q[:, i]), ("q_d", trace.q_d[:, i]),
                            ("residual", residual[:, i]), ("fault", fault),
                            ("tau_c", trace.tau_c[:, i]), ("tau_s", trace.tau_s[:, i]),
                            ("k_true", trace.k_true[:, i]), ("k_hat", trace.k_hat[:, i])):
            ch[key][:] = values
    rec.t[:] = trace.t
    rec.size = trace.t.size
    onsets = runner.onsets_of(scenario)
    metrics = compute_metrics(rec, onsets=onsets, thresholds=thresholds,
                              duration=scenario.duration, control_rate=scenario.control_rate,
                              wall_time=trace.wall_time, armed_after=armed_after,
                              extra={"scenario": scenario.name,
                                     "controller": method.controller,
                                     "detector": method.detector,
                                     "residual_unit": UNITS[method.detector]})
    paths: list[Path] = []
    if out is not None:
        every = max(1, round(scenario.control_rate / csv_rate)) if csv_rate > 0 else 1
        paths = write_outputs(rec, metrics, Path(out), thresholds=thresholds, onsets=onsets,
                              title=f"{scenario.name} [{method.controller}/{method.detector}]",
                              csv_every=every, plots=plots)
    return runner.RunResult(scenario, rec, metrics, trace.cores, paths)
