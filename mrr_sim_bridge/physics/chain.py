"""Planar serial chain of modules: rigid-gear rotor/link dynamics, friction, sensors, brakes.

Model (paper eqs 4-8, parallel joint axes z, base first):

* Rotor i sits in module i on link i-1 (module 1: on the fixed base); its angle relative to the
  housing is gamma_i*q_i, its absolute speed a_i.q_dot with a_i[k] = gamma_i (k = i), 1 (k < i),
  0 (k > i). Rotor mass is lumped into the link that carries it (LinkSpec.mass); rotors are
  axisymmetric, so they add only M_rot = sum_i I_mi a_i a_i^T (constant) to the inertia and no
  Coriolis term. Row i of M_tot q_dd = Q - bias is then eq. (6) with delta_i = I_mi sum_{j<i}
  q_dd_j (eq. 7) and the link-side coupling torque tau_Ji.
* M_tot(q) = M_link(q) + M_rot; M_link and bias = C(q, q_dot) q_dot + g(q) come from pybullet
  (calculateMassMatrix / calculateInverseDynamics on a URDF built from the modules: rods along
  x, continuous joints about z, tip payload as a point mass on a fixed link). gravity=False:
  horizontal plane, gravity=True: vertical plane, gravity (0, -9.81, 0).
* Generalised force Q_i = gamma_i (K_tau_i tau_ci - f_i(q_dot_i)), f_i of eq. (4) with sat =
  sign, sat(0) = 0 (eq. 5); tau_ci the commanded rotor-side motor torque, K_tau_i in [0, 1].
* Coupling torque at the sensor (gear output -> link): tau_Ji = Q_i - gamma_i I_mi a_i.q_dd,
  from the latest physics step; sensor output via eq. (8).
* Brake (set_joint_locked): acts on the motor shaft, holds q_dot_i = 0; its torque passes the
  gear, so it shows in tau_Ji like the motor torque does.

Numerics (velocity-level time stepping, one M and one bias evaluation per step, step h):

* Drift-kick-drift leapfrog: q_m = q + h/2 q_dot, v_m = q_dot + h/2 q_dd_prev (mid-step velocity
  extrapolated from the previous step, used only in the Coriolis term);
  (M_tot(q_m) + h/2 D) q_dd = Q' - D q_dot - bias(q_m, v_m), D = diag(gamma_i B_i),
  q_dot+ = q_dot + h q_dd, q+ = q_m + h/2 q_dot+. Viscous friction is trapezoidal-implicit
  (D (q_dot + q_dot+)/2, unconditionally stable), Coulomb/Stribeck explicit at q_dot. Second
  order for the smooth part at the cost of semi-implicit Euler: with friction and torque off the
  energy error is ~1e-5 of the kinetic energy over 20 s at h = 1 ms (semi-implicit Euler drifts
  secularly, ~3e-2 with gravity; RK4 would need 4 M/bias evaluations and cannot take the
  velocity-level stick constraint below).
* Stick model: a joint with Coulomb/static friction whose velocity is 0, or whose step would
  reach or cross 0, is held at q_dot+ = 0 by friction as a constraint; the constraint torque is
  computed with the full coupled M (other joints free). If it exceeds the breakaway level
  gamma_i (F_c + F_s) the joint is released, sliding with that friction level opposing the push,
  and the step is solved again (one joint at a time, each at most once). So sign friction never
  reverses a velocity by itself: no chatter at zero velocity, exact rest (q_dot = 0.0).
  The brake uses the same constraint without a torque limit.
* The torque sensor and every step satisfy the motor equation (6) exactly with
  q_dd = (q_dot+ - q_dot)/h, the friction actually applied and tau_J.
"""
from __future__ import annotations

import math
import os
import sys
import tempfile
from collections.abc import Sequence
from operator import mul

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from .hardware import ModuleHardware, SensorSample, _non_negative, _real

__all__ = ["ChainPlant", "GRAVITY"]

GRAVITY = 9.81  # m/s², along -y in the plane of motion when gravity=True
_TWO_PI = 2.0 * math.pi
_GENERATED_SOLVE_UPTO = 12  # chains up to this long use a generated straight-line solver
_NUMPY_CONSTRAINED_FROM = 12  # chains at least this long use numpy in the constrained step
_MAX_BODIES = 8  # payload variants kept loaded before the pybullet client is rebuilt
_SMALL_INERTIA = 1e-6  # kg·m², link inertia about its long (x) axis


def _fmt(x: float) -> str:
    return repr(float(x))


def build_urdf(hardware: Sequence[ModuleHardware], payload_mass: float = 0.0) -> str:
    """URDF of the chain: rods along x, continuous joints about z, payload point mass at the tip.

    Link inertia: izz as given; iyy = izz (a rod along x) and a small ixx, which keeps the
    tensor physical (pybullet zeroes tensors that violate the triangle inequality).
    """
    parts = ['<?xml version="1.0"?>', '<robot name="mrr_chain">',
             '<link name="base"><inertial><mass value="1.0"/>'
             '<inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>'
             '</inertial></link>']
    parent, offset = "base", 0.0
    for k, module in enumerate(hardware):
        link = module.link
        izz = _fmt(link.inertia)
        parts.append(
            f'<link name="link{k}"><inertial><origin xyz="{_fmt(link.com)} 0 0" rpy="0 0 0"/>'
            f'<mass value="{_fmt(link.mass)}"/><inertia ixx="{_fmt(_SMALL_INERTIA)}" ixy="0" '
            f'ixz="0" iyy="{izz}" iyz="0" izz="{izz}"/></inertial></link>')
        parts.append(
            f'<joint name="joint{k}" type="continuous"><parent link="{parent}"/>'
            f'<child link="link{k}"/><origin xyz="{_fmt(offset)} 0 0" rpy="0 0 0"/>'
            '<axis xyz="0 0 1"/><dynamics damping="0" friction="0"/></joint>')
        parent, offset = f"link{k}", float(link.length)
    parts.append(
        f'<link name="payload"><inertial><origin xyz="0 0 0" rpy="0 0 0"/>'
        f'<mass value="{_fmt(payload_mass)}"/>'
        '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>')
    parts.append(
        f'<joint name="payload_joint" type="fixed"><parent link="{parent}"/>'
        f'<child link="payload"/><origin xyz="{_fmt(offset)} 0 0" rpy="0 0 0"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts)


def _make_solver(n: int, c_rows: list[list[float]], c_np: np.ndarray):
    """solve(m, r) -> x with (m + C) x = r, m the list-of-lists mass matrix from pybullet.

    Up to _GENERATED_SOLVE_UPTO joints: straight-line Python generated for this n (symmetric
    Gaussian elimination on the upper triangle, C embedded as exact float literals); measured
    0.5 µs for n = 3 and 9 µs for n = 12 against 6-12 µs for np.linalg.solve with its array
    conversions. Longer chains use numpy.
    """
    if n > _GENERATED_SOLVE_UPTO:
        lin_solve, asarray = np.linalg.solve, np.asarray

        def solve(m, r):
            return lin_solve(asarray(m) + c_np, asarray(r)).tolist()
        return solve
    lines = ["def solve(m, r):",
             "    " + "".join(f"m{i}, " for i in range(n)) + "= m"]
    for i in range(n):
        lines += [f"    a{i}_{j} = m{i}[{j}] + {float(c_rows[i][j])!r}" for j in range(i, n)]
        lines.append(f"    b{i} = r[{i}]")
    for k in range(n - 1):  # M + C is symmetric positive definite: no pivoting needed
        lines.append(f"    p = 1.0 / a{k}_{k}")
        for i in range(k + 1, n):
            lines.append(f"    f = a{k}_{i} * p")
            lines += [f"    a{i}_{j} -= f * a{k}_{j}" for j in range(i, n)]
            lines.append(f"    b{i} -= f * b{k}")
    for i in range(n - 1, -1, -1):
        terms = "".join(f" - a{i}_{j} * x{j}" for j in range(i + 1, n))
        lines.append(f"    x{i} = (b{i}{terms}) / a{i}_{i}")
    lines.append("    return [" + ", ".join(f"x{i}" for i in range(n)) + "]")
    namespace: dict = {}
    exec("\n".join(lines), namespace)  # source built from ints and float reprs only
    return namespace["solve"]


def _quiet_client() -> BulletClient:
    """A DIRECT client; pybullet's C code prints 'argv[0]=' on stdout when it connects, which
    would garble the CLI's and the nodes' output, so stdout is muted at the fd level."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            return BulletClient(connection_mode=pybullet.DIRECT)
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class ChainPlant:
    """Simulated planar chain of modules (see the module docstring for the model)."""

    def __init__(self, hardware: Sequence[ModuleHardware], *, gravity: bool, physics_dt: float,
                 seed: int = 0, q0: Sequence[float] | None = None,
                 qdot0: Sequence[float] | None = None) -> None:
        self._client = None
        modules = self._validate_hardware(hardware)
        if not isinstance(gravity, bool):
            raise ValueError(f"gravity: must be a bool, got {gravity!r}")
        h = _real(physics_dt, "physics_dt")
        if not 0.0 < h <= 0.01:
            raise ValueError(f"physics_dt: must be in (0, 0.01] s, got {physics_dt!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed: must be an integer, got {seed!r}")
        n = len(modules)
        q_init = self._vector(q0, n, "q0")
        v_init = self._vector(qdot0, n, "qdot0")

        self.hardware: tuple[ModuleHardware, ...] = modules
        self.n = n
        self.names: list[str] = [m.name for m in modules]
        self.physics_dt = h
        self.gravity = gravity
        self._steps = 0
        self._rng = np.random.default_rng(int(seed))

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
        self._lengths = [float(m.link.length) for m in modules]
        self._coms = [float(m.link.com) for m in modules]
        self._masses = [float(m.link.mass) for m in modules]

        # Constant part of the step matrix: M_rot + h/2 D.
        a = np.zeros((n, n))
        for i in range(n):
            a[i, :i] = 1.0
            a[i, i] = g[i]
        self._m_rot = np.einsum("i,ij,ik->jk", np.asarray(self._rotor), a, a)
        self._m_rot_rows = self._m_rot.tolist()
        self._c_np = self._m_rot + 0.5 * h * np.diag(self._d_joint)
        self._c_rows = self._c_np.tolist()
        self._solve = _make_solver(n, self._c_rows, self._c_np)
        self._constrained = (self._constrained_step_np if n >= _NUMPY_CONSTRAINED_FROM
                             else self._constrained_step_py)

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

        # Torque sensors, eq. (8).
        self._ts_gain = [float(m.torque_sensor.gain) for m in modules]
        self._ts_offset = [float(m.torque_sensor.offset) for m in modules]
        self._ts_noise = [float(m.torque_sensor.noise_std) for m in modules]
        self._any_noise = any(s > 0.0 for s in self._ts_noise)

        # Encoders and drive velocity filters.
        self._enc_res = [(_TWO_PI / m.encoder.counts_per_rev) if m.encoder.counts_per_rev
                         else 0.0 for m in modules]
        self._enc_alpha = [1.0 - math.exp(-_TWO_PI * m.encoder.velocity_filter_hz * h)
                           if m.encoder.velocity_filter_hz > 0.0 else 1.0 for m in modules]
        self._enc_joints = [i for i in range(n)
                            if self._enc_res[i] > 0.0 or self._enc_alpha[i] < 1.0]
        self._enc_on = [i in self._enc_joints for i in range(n)]
        self._enc_theta = [self._quantize(i, q_init[i]) for i in range(n)]  # motor angle
        self._enc_vel = list(v_init)

        self._bodies: dict[float, int] = {}
        self._urdfs: dict[int, str] = {}
        self._load_body()   # private pybullet DIRECT client
        self._qdd, self._tau_j = self._dry_run()
        self._a_ext = list(self._qdd)

    # ------------------------------------------------------------------ construction helpers
    @staticmethod
    def _validate_hardware(hardware) -> tuple[ModuleHardware, ...]:
        if isinstance(hardware, (str, bytes)) or not isinstance(hardware, Sequence):
            raise ValueError(f"modules: must be a sequence of ModuleHardware, got "
                             f"{type(hardware).__name__}")
        if len(hardware) == 0:
            raise ValueError("modules: must contain at least one module")
        seen: dict[str, int] = {}
        for i, module in enumerate(hardware):
            path = f"modules[{i}]"
            if not isinstance(module, ModuleHardware):
                raise ValueError(f"{path}: must be a ModuleHardware, got "
                                 f"{type(module).__name__}")
            module.validate(path)
            if module.name in seen:
                raise ValueError(f"{path}.name: duplicate of modules[{seen[module.name]}].name "
                                 f"{module.name!r}")
            seen[module.name] = i
        return tuple(hardware)

    @staticmethod
    def _vector(values, n: int, name: str) -> list[float]:
        if values is None:
            return [0.0] * n
        if isinstance(values, (str, bytes)) or len(values) != n:
            raise ValueError(f"{name}: must have {n} entries, got {values!r}")
        return [_real(x, f"{name}[{i}]") for i, x in enumerate(values)]

    def _load_body(self) -> None:
        """Select (loading it if needed) the body of the current payload mass.

        pybullet 3.2.7 caches the inverse-dynamics tree that calculateMassMatrix and
        calculateInverseDynamics use per multibody; changeDynamics(mass=...) does not reach it,
        and after removeBody + loadURDF a new body can get the freed body's stale tree
        (measured). So bodies are never removed: one body per payload mass is kept loaded in
        the private client (about 0.3 ms per new mass); past _MAX_BODIES the client is rebuilt
        (about 13 ms), which drops every cache.
        """
        body = self._bodies.get(self._payload)
        if body is None:
            if self._client is None or len(self._bodies) >= _MAX_BODIES:
                self._new_client()
            body = self._load_urdf(build_urdf(self.hardware, self._payload))
            self._bodies[self._payload] = body
        self._body = body
        self.urdf = self._urdfs[body]

    def _new_client(self) -> None:
        if self._client is not None:
            self._client.disconnect()
        p = _quiet_client()
        p.setGravity(0.0, -GRAVITY if self.gravity else 0.0, 0.0)
        p.setTimeStep(self.physics_dt)
        self._client = p
        self._bodies = {}
        self._urdfs = {}
        # Bound once: BulletClient.__getattr__ builds a functools.partial per access (~1 µs).
        self._calc_mm = p.calculateMassMatrix
        self._calc_id = p.calculateInverseDynamics

    def _load_urdf(self, urdf: str) -> int:
        p = self._client
        fd, path = tempfile.mkstemp(prefix="mrr_chain_", suffix=".urdf")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(urdf)
            body = p.loadURDF(path, useFixedBase=True,
                              flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(path)
        for j in range(-1, p.getNumJoints(body)):
            p.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        p.setJointMotorControlArray(body, list(range(self.n)), pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * self.n)
        self._urdfs[body] = urdf
        return body

    def _quantize(self, i: int, q: float) -> float:
        """Quantized motor angle (relative to the housing) of joint i at joint angle q."""
        res = self._enc_res[i]
        theta = self._gamma[i] * q
        return math.floor(theta / res + 0.5) * res if res > 0.0 else theta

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

    def _index(self, index: int) -> int:
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) \
                or not 0 <= index < self.n:
            raise ValueError(f"index: must be an integer in [0, {self.n}), got {index!r}")
        return int(index)

    def set_actuator_effectiveness(self, index: int, value: float) -> None:
        """K_tau of joint `index` (1 healthy, 0 failed): the motor delivers K_tau*tau_c."""
        i = self._index(index)
        x = _real(value, f"actuator_effectiveness[{i}]")
        if not 0.0 <= x <= 1.0:
            raise ValueError(f"actuator_effectiveness[{i}]: must be in [0, 1], got {value!r}")
        self._k_tau[i] = x
        self._update_drive()

    def set_torque_sensor_offset(self, index: int, offset: float) -> None:
        """Offset mu of joint `index`'s torque sensor, eq. (8) [N·m] (e.g. a drift)."""
        i = self._index(index)
        self._ts_offset[i] = _real(offset, f"torque_sensor_offset[{i}]")

    def set_payload_mass(self, mass: float) -> None:
        """Point mass [kg] at the tip of the last link, >= 0.

        Switches to a pybullet body with that payload (see _load_body for why).
        """
        m = _non_negative(mass, "payload_mass")
        if m != self._payload:
            self._payload = m
            self._load_body()

    def set_joint_locked(self, index: int, locked: bool) -> None:
        """Engage/release the brake of joint `index` (holds q_dot = 0 from the next step on)."""
        i = self._index(index)
        if not isinstance(locked, (bool, np.bool_)):
            raise ValueError(f"locked: must be a bool, got {locked!r}")
        self._locked[i] = bool(locked)

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """One physics step with the held command."""
        self.advance(1)

    def advance(self, n_steps: int) -> None:
        """n_steps physics steps with the held command."""
        if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) \
                or n_steps < 0:
            raise ValueError(f"n_steps: must be an integer >= 0, got {n_steps!r}")
        if self._client is None:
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
        enc_joints, enc_res, enc_alpha = self._enc_joints, self._enc_res, self._enc_alpha
        enc_theta, enc_vel = self._enc_theta, self._enc_vel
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
                qdd, gen_force, held = self._constrained(mm, bias, fns)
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

    def _constrained_step_py(self, mm, bias, fns):
        """Step accelerations with brakes and sticking friction as velocity constraints.

        Returns (q_dd, generalised force Q = M_tot q_dd + bias per joint, held joints).
        Free rows: (M_tot + h/2 D) q_dd = u - f(q_dot) - D q_dot - bias. Held rows: q_dd =
        -q_dot/h (q_dot+ = 0) and the brake/stiction supplies lam = (M_tot q_dd)_i - (u - bias)_i.
        A joint held by friction breaks away when |lam| exceeds gamma (F_c + F_s).
        """
        n, h = self.n, self.physics_dt
        hh_d = [0.5 * h * x for x in self._d_joint]
        v, u, d = self._v, self._u, self._d_joint
        cap, locked = self._cap, self._locked
        mt = [[x + y for x, y in zip(mi, ri, strict=True)]
              for mi, ri in zip(mm, self._m_rot_rows, strict=True)]       # M_tot
        w = [u[i] - bias[i] for i in range(n)]
        r = [w[i] - fns[i] - d[i] * v[i] for i in range(n)]
        held = [i for i in range(n) if locked[i] or (cap[i] > 0.0 and v[i] == 0.0)]
        released: set[int] = set()
        qdd = [0.0] * n
        for _ in range(2 * n + 2):
            held_set = set(held)
            free = [i for i in range(n) if i not in held_set]
            qdd = [0.0] * n
            for i in held:
                qdd[i] = -v[i] / h
            if free:
                sub = [[mt[i][j] for j in free] for i in free]
                for k, i in enumerate(free):
                    sub[k][k] += hh_d[i]
                b = []
                for i in free:
                    row, s = mt[i], r[i]
                    for j in held:
                        s -= row[j] * qdd[j]
                    b.append(s)
                for i, x in zip(free, self._sub_solve(sub, b), strict=True):
                    qdd[i] = x
            worst, worst_ratio, worst_lam = -1, 1e-12, 0.0
            for i in held:
                if not locked[i]:  # held by friction: cap[i] > 0
                    lam = sum(map(mul, mt[i], qdd)) - w[i]
                    ratio = abs(lam) / cap[i] - 1.0
                    if ratio > worst_ratio:
                        worst, worst_ratio, worst_lam = i, ratio, lam
            if worst >= 0:  # break away: slide with the breakaway friction opposing the push
                held.remove(worst)
                released.add(worst)
                r[worst] = w[worst] - d[worst] * v[worst] + math.copysign(cap[worst], worst_lam)
                continue
            new = [i for i in self._stick_joints if i not in held_set and i not in released
                   and v[i] * (v[i] + h * qdd[i]) <= 0.0]
            if not new:
                break
            held.extend(new)
        gen_force = [sum(map(mul, mt[i], qdd)) + bias[i] for i in range(n)]
        return qdd, gen_force, held

    def _constrained_step_np(self, mm, bias, fns):
        """_constrained_step_py with numpy linear algebra (long chains); same algorithm."""
        n, h = self.n, self.physics_dt
        v = np.asarray(self._v)
        d = np.asarray(self._d_joint)
        cap, locked = self._cap, self._locked
        mt = np.asarray(mm) + self._m_rot                                  # M_tot
        a_mat = mt + np.diag(0.5 * h * d)
        w = np.asarray(self._u) - np.asarray(bias)
        r = w - np.asarray(fns) - d * v
        held = [i for i in range(n) if locked[i] or (cap[i] > 0.0 and v[i] == 0.0)]
        released: set[int] = set()
        qdd = np.zeros(n)
        for _ in range(2 * n + 2):
            held_set = set(held)
            if held:
                idx_h = np.asarray(held)
                free = np.asarray([i for i in range(n) if i not in held_set], dtype=int)
                qdd = np.zeros(n)
                qdd[idx_h] = -v[idx_h] / h
                if free.size:
                    qdd[free] = np.linalg.solve(a_mat[np.ix_(free, free)],
                                                r[free] - mt[np.ix_(free, idx_h)] @ qdd[idx_h])
                lam = mt[idx_h] @ qdd - w[idx_h]
            else:
                qdd = np.linalg.solve(a_mat, r)
            worst, worst_ratio, worst_lam = -1, 1e-12, 0.0
            for k, i in enumerate(held):
                if not locked[i]:
                    ratio = abs(lam[k]) / cap[i] - 1.0
                    if ratio > worst_ratio:
                        worst, worst_ratio, worst_lam = i, ratio, float(lam[k])
            if worst >= 0:
                held.remove(worst)
                released.add(worst)
                r[worst] = w[worst] - d[worst] * v[worst] + math.copysign(cap[worst], worst_lam)
                continue
            v_next = v + h * qdd
            new = [i for i in self._stick_joints if i not in held_set and i not in released
                   and v[i] * v_next[i] <= 0.0]
            if not new:
                break
            held.extend(new)
        gen_force = mt @ qdd + np.asarray(bias)
        return qdd.tolist(), gen_force.tolist(), held

    @staticmethod
    def _sub_solve(a: list[list[float]], b: list[float]) -> list[float]:
        """Solve the (small, SPD) reduced system a x = b; a and b are overwritten."""
        n = len(b)
        if n >= 5:  # measured: numpy is faster from here on for this generic routine
            return np.linalg.solve(np.asarray(a), np.asarray(b)).tolist()
        for k in range(n):  # SPD: Gaussian elimination without pivoting is stable
            ak = a[k]
            inv = 1.0 / ak[k]
            bk = b[k]
            for i in range(k + 1, n):
                ai = a[i]
                f = ai[k] * inv
                for j in range(k + 1, n):
                    ai[j] -= f * ak[j]
                b[i] -= f * bk
        x = [0.0] * n
        for i in range(n - 1, -1, -1):
            ai = a[i]
            s = b[i]
            for j in range(i + 1, n):
                s -= ai[j] * x[j]
            x[i] = s / ai[i]
        return x

    def _dry_run(self) -> tuple[list[float], list[float]]:
        """(q_dd, tau_J) of a step evaluated at the current state, without taking it."""
        q, v = self._q, self._v
        mm = self._calc_mm(self._body, q)
        bias = self._calc_id(self._body, q, v, self._zeros)
        fns = [math.copysign(self._fc_joint[i] + self._fs_joint[i]
                             * math.exp(-self._ftau[i] * x * x), x) if x else 0.0
               for i, x in enumerate(v)]
        qdd, gen_force, _ = self._constrained(mm, bias, fns)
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
        return list(self._locked)

    def read_sensors(self) -> list[SensorSample]:
        """Encoder position, drive velocity and torque-sensor output (eq. 8) per module."""
        t = self.t
        noise = (self._rng.standard_normal(self.n).tolist() if self._any_noise
                 else self._zeros)
        out = []
        for i in range(self.n):
            res = self._enc_res[i]
            q = self._q[i]
            if res > 0.0:
                g = self._gamma[i]
                q = math.floor(g * q / res + 0.5) * res / g
            qdot = self._enc_vel[i] if self._enc_on[i] else self._v[i]
            tau_s = ((self._tau_j[i] - self._ts_offset[i]) / self._ts_gain[i]   # eq. (8)
                     + self._ts_noise[i] * noise[i])
            out.append(SensorSample(t, q, qdot, tau_s))
        return out

    def true_state(self) -> tuple[list[float], list[float], list[float]]:
        """(q [rad], q_dot [rad/s], tau_J [N·m]) — tau_J from the latest physics step."""
        return list(self._q), list(self._v), list(self._tau_j)

    def last_acceleration(self) -> list[float]:
        """Joint accelerations (q_dot+ - q_dot)/dt of the latest physics step."""
        return list(self._qdd)

    def mass_matrix(self, q: Sequence[float] | None = None) -> list[list[float]]:
        """Total inertia M_link(q) + M_rot (incl. payload) at q (default: current state)."""
        qv = self._q if q is None else self._vector(q, self.n, "q")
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
        if self._client is not None:
            try:
                self._client.disconnect()
            except pybullet.error:
                pass
            self._client = None

    def __enter__(self) -> ChainPlant:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass
