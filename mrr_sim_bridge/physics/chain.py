"""Planar serial chain of modules: rigid-gear rotor/link dynamics, friction, sensors, brakes.

ChainPlant integrates the chain; its pieces live next to it: urdf (the links for pybullet),
client (one private pybullet world each), solver (the step's linear solves, stick/brake
constraints), sensors (torque sensor eq. 8, encoders), checks (argument checks).

Model (paper eqs 4-8, parallel joint axes z, base first):

* Rotor i sits in module i on link i-1 (module 1: on the fixed base), its absolute speed
  a_i.q_dot; rotors add only the constant M_rot = sum_i I_mi a_i a_i^T to the inertia
  (chain_model.rotor_inertia). Row i of M_tot q_dd = Q - bias is then eq. (6) with delta_i =
  I_mi sum_{j<i} q_dd_j (eq. 7) and the link-side coupling torque tau_Ji.
* M_tot(q) = M_link(q) + M_rot; M_link and bias = C(q, q_dot) q_dot + g(q) come from pybullet
  (calculateMassMatrix / calculateInverseDynamics on the body of urdf.build_urdf, see client),
  as in chain_model.ChainModel, the same rigid-body model on its own for the baselines.
* Generalised force Q_i = gamma_i (K_tau_i tau_ci - f_i(q_dot_i)), f_i of eq. (4) with sat =
  sign, sat(0) = 0 (eq. 5); tau_ci the commanded rotor-side motor torque, K_tau_i in [0, 1].
* Coupling torque at the sensor (gear output -> link): tau_Ji = Q_i - gamma_i I_mi a_i.q_dd,
  from the latest physics step; sensor output via eq. (8).
* Brake (set_joint_locked): acts on the motor shaft; its torque passes the gear, so it shows
  in tau_Ji like the motor torque does. A module's ``actuator.brake_torque`` > 0 makes it a
  friction brake, the way holding brakes work: while engaged it adds that joint-side torque
  to the Coulomb friction and to the breakaway level, so a moving joint decelerates at a
  bounded torque and stops, and a joint at rest is held until the load exceeds friction +
  brake. 0 is an ideal lock (q_dot_i = 0 from the next step, any torque): stopping a moving
  joint within one physics step is an impulse that the neighbours feel through the coupling
  (their detectors flag it), which no real brake delivers.

Numerics (velocity-level time stepping, one M and one bias evaluation per step, step h):

* Drift-kick-drift leapfrog: q_m = q + h/2 q_dot, v_m = q_dot + h/2 q_dd_prev (mid-step velocity
  extrapolated from the previous step, used only in the Coriolis term);
  (M_tot(q_m) + h/2 D) q_dd = Q' - D q_dot - bias(q_m, v_m), D = diag(gamma_i B_i),
  q_dot+ = q_dot + h q_dd, q+ = q_m + h/2 q_dot+. Viscous friction is trapezoidal-implicit
  (D (q_dot + q_dot+)/2, unconditionally stable), Coulomb/Stribeck explicit at q_dot. Second
  order for the smooth part at the cost of semi-implicit Euler: with friction and torque off the
  energy error is ~1e-5 of the kinetic energy over 20 s at h = 1 ms (semi-implicit Euler drifts
  secularly, ~3e-2 with gravity; RK4 would need 4 M/bias evaluations and cannot take the
  velocity-level stick constraint).
* Stick model (solver.ConstrainedSolver): a joint with Coulomb/static friction at rest, or whose
  step would reach or cross zero velocity, is held at q_dot+ = 0 until the holding torque
  exceeds gamma_i (F_c + F_s); the brake holds without a limit. No chatter, exact rest.
* The torque sensor and every step satisfy the motor equation (6) exactly with
  q_dd = (q_dot+ - q_dot)/h, the friction actually applied and tau_J.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .chain_model import rotor_inertia
from .checks import joint_index, joint_vector, validate_modules
from .client import GRAVITY, ChainWorld
from .hardware import ModuleHardware, SensorSample, non_negative, real_number
from .sensors import (
    Encoders,
    TorqueSensors,
    any_fault,
    check_sensor_fault,
    read_sensors,
    set_sensor_fault,
)
from .solver import ConstrainedSolver, make_solver

__all__ = ["ChainPlant", "GRAVITY"]


class ChainPlant:
    """Simulated planar chain of modules (see the module docstring for the model)."""

    def __init__(self, hardware: Sequence[ModuleHardware], *, gravity: bool, physics_dt: float,
                 seed: int = 0, q0: Sequence[float] | None = None,
                 qdot0: Sequence[float] | None = None) -> None:
        self._world = None
        modules = validate_modules(hardware)
        if not isinstance(gravity, bool):
            raise ValueError(f"gravity: must be a bool, got {gravity!r}")
        h = real_number(physics_dt, "physics_dt")
        if not 0.0 < h <= 0.01:
            raise ValueError(f"physics_dt: must be in (0, 0.01] s, got {physics_dt!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: must be an integer, got {seed!r}")
        n = len(modules)
        q_init = joint_vector(q0, n, "q0")
        v_init = joint_vector(qdot0, n, "qdot0")

        self.hardware: tuple[ModuleHardware, ...] = modules
        self.n = n
        self.names: list[str] = [m.name for m in modules]
        self.physics_dt = h
        self.gravity = gravity
        self._steps = 0

        # Per-joint constants (joint-side where noted).
        self._gamma = [float(m.actuator.gear_ratio) for m in modules]
        self._rotor = [float(m.actuator.rotor_inertia) for m in modules]
        fr = [m.actuator.friction for m in modules]
        g = self._gamma
        self._d_joint = [g[i] * fr[i].viscous for i in range(n)]          # gamma*B
        self._fc_joint = [g[i] * fr[i].coulomb for i in range(n)]         # gamma*F_c
        self._fs_joint = [g[i] * fr[i].static for i in range(n)]          # gamma*F_s
        self._ftau = [float(fr[i].stribeck) for i in range(n)]            # F_tau
        self._cap = [self._fc_joint[i] + self._fs_joint[i] for i in range(n)]  # breakaway
        self._stick_joints = [i for i in range(n) if self._cap[i] > 0.0]
        self._fc_free = list(self._fc_joint)           # Coulomb level without the brake
        self._cap_free = list(self._cap)
        self._brake_torque = [float(m.actuator.brake_torque) for m in modules]
        self._lengths = [float(m.link.length) for m in modules]
        self._coms = [float(m.link.com) for m in modules]
        self._masses = [float(m.link.mass) for m in modules]

        # Constant part of the step matrix: M_rot + h/2 D.
        self._m_rot = rotor_inertia(g, self._rotor)
        self._c_np = self._m_rot + 0.5 * h * np.diag(self._d_joint)
        self._c_rows = self._c_np.tolist()
        self._solve = make_solver(n, self._c_rows, self._c_np)
        self._constrained_solver = ConstrainedSolver(self._m_rot, self._d_joint, self._cap, h)
        self._constrained = self._constrained_solver.solve

        # State and inputs.
        self._q = q_init
        self._v = v_init
        self._tau_c = [0.0] * n
        self._k_tau = [1.0] * n
        self._u = [0.0] * n                 # gamma*K*tau_c, joint side
        self._locked = [False] * n
        self._payload = 0.0
        self._qdd = [0.0] * n
        self._tau_j = [0.0] * n
        self._zeros = [0.0] * n

        self._torque_sensors = TorqueSensors(modules, int(seed))   # eq. (8)
        self._encoders = Encoders(modules, self._gamma, h, q_init, v_init)
        self._sensor_faults = False          # some sensor stuck or offset (sensors.any_fault)
        self._last_read: list[SensorSample] | None = None

        self._world = ChainWorld(modules, gravity=gravity, time_step=h)
        self._load_body()   # private pybullet DIRECT client
        self._qdd, self._tau_j = self._dry_run()
        self._a_ext = list(self._qdd)

    # ------------------------------------------------------------------ construction helpers
    def _load_body(self) -> None:
        """Select (loading it if needed) the body of the current payload mass."""
        world = self._world
        world.select(self._payload)
        self._body, self.urdf = world.body, world.urdf
        self._calc_mm, self._calc_id = world.calc_mm, world.calc_id

    # ------------------------------------------------------------------ inputs
    def apply_commands(self, tau_c: Sequence[float]) -> None:
        """Commanded rotor-side motor torques [N·m], held until the next call."""
        n = self.n
        if len(tau_c) != n:
            raise ValueError(f"tau_c: must have {n} entries, got {len(tau_c)}")
        values = [float(x) for x in tau_c]
        for i, x in enumerate(values):
            if not math.isfinite(x):
                raise ValueError(f"tau_c[{i}]: must be finite, got {x!r}")
        self._tau_c = values
        self._update_drive()

    def _update_drive(self) -> None:
        g, k, t = self._gamma, self._k_tau, self._tau_c
        self._u = [g[i] * k[i] * t[i] for i in range(self.n)]

    def set_actuator_effectiveness(self, index: int, value: float) -> None:
        """K_tau of joint `index` (1 healthy, 0 failed): the motor delivers K_tau*tau_c."""
        i = joint_index(index, self.n)
        x = real_number(value, f"actuator_effectiveness[{i}]")
        if not 0.0 <= x <= 1.0:
            raise ValueError(f"actuator_effectiveness[{i}]: must be in [0, 1], got {value!r}")
        self._k_tau[i] = x
        self._update_drive()

    def set_torque_sensor_offset(self, index: int, offset: float) -> None:
        """Offset mu of joint `index`'s torque sensor, eq. (8) [N·m] (e.g. a drift)."""
        i = joint_index(index, self.n)
        self._torque_sensors.offset[i] = real_number(offset, f"torque_sensor_offset[{i}]")

    def set_sensor_fault(self, index: int, key: str, value: float | bool) -> None:
        """Sensor fault ``key`` of joint `index` (:data:`~.sensors.SENSOR_FAULTS`): a stuck
        sensor holds the latest reading (:meth:`read_sensors`) taken before this call."""
        i = joint_index(index, self.n)
        x = check_sensor_fault(key, value, f"{key}[{i}]")
        last = self._last_read[i] if self._last_read is not None else None
        set_sensor_fault(i, key, x, self._encoders, self._torque_sensors,
                         float(self.hardware[i].torque_sensor.noise_std), last)
        self._sensor_faults = any_fault(self._encoders, self._torque_sensors)

    def set_payload_mass(self, mass: float) -> None:
        """Point mass [kg] at the tip of the last link, >= 0.

        Switches to a pybullet body with that payload (see client.ChainWorld for why).
        """
        m = non_negative(mass, "payload_mass")
        if m != self._payload:
            self._payload = m
            self._load_body()

    def set_joint_locked(self, index: int, locked: bool) -> None:
        """Engage/release the brake of joint `index` from the next step on: an ideal lock
        (q_dot = 0), or a friction brake of the module's ``brake_torque`` (see the module
        docstring)."""
        i = joint_index(index, self.n)
        if not isinstance(locked, (bool, np.bool_)):
            raise ValueError(f"locked: must be a bool, got {locked!r}")
        brake = self._brake_torque[i]
        if brake == 0.0:
            self._locked[i] = bool(locked)
            return
        extra = brake if locked else 0.0
        self._fc_joint[i] = self._fc_free[i] + extra
        self._cap[i] = self._cap_free[i] + extra
        self._constrained_solver.set_cap(i, self._cap[i])
        self._stick_joints = [j for j in range(self.n) if self._cap[j] > 0.0]

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """One physics step with the held command."""
        self.advance(1)

    def advance(self, n_steps: int) -> None:
        """n_steps physics steps with the held command."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) \
                or n_steps < 0:
            raise ValueError(f"n_steps: must be an integer >= 0, got {n_steps!r}")
        if self._world.client is None:
            raise RuntimeError("ChainPlant is closed")
        n = self.n
        h = self.physics_dt
        hh = 0.5 * h
        rng_n = range(n)
        calc_mm, calc_id, body, zeros = self._calc_mm, self._calc_id, self._body, self._zeros
        solve = self._solve
        q, v, u, a_ext = self._q, self._v, self._u, self._a_ext
        d_j, fc_j, fs_j, ftau = self._d_joint, self._fc_joint, self._fs_joint, self._ftau
        stick = self._stick_joints
        any_locked = any(self._locked)
        gam = self._gamma
        gi_rot = [gam[i] * self._rotor[i] for i in rng_n]
        enc = self._encoders   # the encoder model of sensors.Encoders, updated inline below
        enc_joints, enc_res, enc_alpha, enc_theta, enc_vel = (
            enc.joints, enc.res, enc.alpha, enc.theta, enc.vel)
        exp, floor = math.exp, math.floor
        qdd = self._qdd
        tau_j = self._tau_j
        q_mid = [0.0] * n
        v_mid = [0.0] * n
        v_old = [0.0] * n
        fns = [0.0] * n
        rhs = [0.0] * n
        for _ in range(n_steps):
            for i in rng_n:
                vi = v[i]
                q_mid[i] = q[i] + hh * vi             # drift half a step
                v_mid[i] = vi + hh * a_ext[i]         # mid-step velocity, extrapolated
            mm = calc_mm(body, q_mid)
            bias = calc_id(body, q_mid, v_mid, zeros)
            slow = any_locked
            for i in rng_n:
                vi = v[i]
                if vi > 0.0:
                    f = fc_j[i] + fs_j[i] * exp(-ftau[i] * vi * vi)    # eq. (4)
                elif vi < 0.0:
                    f = -fc_j[i] - fs_j[i] * exp(-ftau[i] * vi * vi)   # eq. (4), (5)
                else:
                    f = 0.0                                            # sat(0) = 0, eq. (5)
                fns[i] = f
                rhs[i] = u[i] - f - d_j[i] * vi - bias[i]
            if not slow:
                qdd = solve(mm, rhs)
                for i in stick:
                    vi = v[i]
                    if vi * (vi + h * qdd[i]) <= 0.0:   # at rest, or reaching/crossing zero
                        slow = True
                        break
            if slow:
                qdd, gen_force, held = self._constrained(mm, bias, fns, v, u, self._locked)
                for i in rng_n:
                    vi = v[i]
                    v_old[i] = vi
                    v[i] = vi + h * qdd[i]
                    a_ext[i] = qdd[i]
                for i in held:
                    v[i] = 0.0
                    a_ext[i] = 0.0
                for i in rng_n:
                    q[i] += hh * (v_old[i] + v[i])
            else:
                gen_force = fns  # reuse the buffer: Q_i = gamma*(K*tau_c - f), eq. (6)
                for i in rng_n:
                    vi = v[i]
                    v_old[i] = vi
                    vn = vi + h * qdd[i]
                    v[i] = vn
                    q[i] += hh * (vi + vn)
                    gen_force[i] = u[i] - fns[i] - 0.5 * d_j[i] * (vi + vn)
                a_ext = qdd
            lower = 0.0
            tau_j = [0.0] * n
            for i in rng_n:
                qi = qdd[i]
                tau_j[i] = gen_force[i] - gi_rot[i] * (gam[i] * qi + lower)   # eq. (6), (7)
                lower += qi
            for i in enc_joints:
                res = enc_res[i]
                if res > 0.0:
                    theta = floor(gam[i] * q[i] / res + 0.5) * res
                    raw = (theta - enc_theta[i]) / (h * gam[i])
                    enc_theta[i] = theta
                else:
                    raw = 0.5 * (v_old[i] + v[i])   # = (q+ - q)/h exactly in exact arithmetic
                enc_vel[i] += enc_alpha[i] * (raw - enc_vel[i])
        self._a_ext = list(a_ext)
        self._qdd = list(qdd)
        self._tau_j = tau_j
        self._steps += n_steps

    def _dry_run(self) -> tuple[list[float], list[float]]:
        """(q_dd, tau_J) of a step evaluated at the current state, without taking it."""
        q, v = self._q, self._v
        mm = self._calc_mm(self._body, q)
        bias = self._calc_id(self._body, q, v, self._zeros)
        fns = [math.copysign(self._fc_joint[i] + self._fs_joint[i]
                             * math.exp(-self._ftau[i] * x * x), x) if x else 0.0
               for i, x in enumerate(v)]
        qdd, gen_force, _ = self._constrained(mm, bias, fns, v, self._u, self._locked)
        return qdd, self._coupling(qdd, gen_force)

    def _coupling(self, qdd, gen_force) -> list[float]:
        out, lower = [], 0.0
        for i in range(self.n):
            out.append(gen_force[i] - self._gamma[i] * self._rotor[i]
                       * (self._gamma[i] * qdd[i] + lower))
            lower += qdd[i]
        return out

    # ------------------------------------------------------------------ outputs
    @property
    def t(self) -> float:
        """Plant time [s] (steps taken * physics_dt)."""
        return self._steps * self.physics_dt

    @property
    def payload_mass(self) -> float:
        return self._payload

    @property
    def actuator_effectiveness(self) -> list[float]:
        return list(self._k_tau)

    @property
    def locked(self) -> list[bool]:
        """Per joint: its brake is engaged (an ideal lock or a friction brake)."""
        return [lock or cap > free
                for lock, cap, free in zip(self._locked, self._cap, self._cap_free, strict=True)]

    def read_sensors(self) -> list[SensorSample]:
        """Encoder position, drive velocity and torque-sensor output (eq. 8) per module."""
        out = read_sensors(self.t, self._q, self._v, self._tau_j, self._encoders,
                           self._torque_sensors, self._sensor_faults)
        self._last_read = out
        return out

    def true_state(self) -> tuple[list[float], list[float], list[float]]:
        """(q [rad], q_dot [rad/s], tau_J [N·m]) — tau_J from the latest physics step."""
        return list(self._q), list(self._v), list(self._tau_j)

    def last_acceleration(self) -> list[float]:
        """Joint accelerations (q_dot+ - q_dot)/dt of the latest physics step."""
        return list(self._qdd)

    def mass_matrix(self, q: Sequence[float] | None = None) -> list[list[float]]:
        """Total inertia M_link(q) + M_rot (incl. payload) at q (default: current state)."""
        qv = self._q if q is None else joint_vector(q, self.n, "q")
        return (np.asarray(self._calc_mm(self._body, qv)) + self._m_rot).tolist()

    def potential_energy(self) -> float:
        """Gravitational potential [J], zero with all links along +x (gravity along -y)."""
        if not self.gravity:
            return 0.0
        theta = y = energy = 0.0
        for i in range(self.n):
            theta += self._q[i]
            s = math.sin(theta)
            energy += self._masses[i] * (y + self._coms[i] * s)
            y += self._lengths[i] * s
        energy += self._payload * y
        return GRAVITY * energy

    def kinetic_energy(self) -> float:
        """Kinetic energy [J] of links, payload and rotors: ½ q_dotᵀ M_tot q_dot."""
        v = np.asarray(self._v)
        return 0.5 * float(v @ np.asarray(self.mass_matrix()) @ v)

    def energy(self) -> float:
        """Kinetic (incl. rotors) + gravitational potential energy [J]."""
        return self.kinetic_energy() + self.potential_energy()

    def close(self) -> None:
        """Disconnect the private pybullet client (idempotent)."""
        if self._world is not None:
            self._world.close()

    def __enter__(self) -> ChainPlant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass
