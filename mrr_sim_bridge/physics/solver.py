"""Linear solves of a physics step: the free step and the stick/brake-constrained step.

Per step the plant solves (M_tot(q_m) + h/2 D) q_dd = Q' - D q_dot - bias (eq. 6 for every
joint, eq. 7 inside M_tot, friction of eqs 4-5 in Q'). Without held joints that is
:func:`make_solver`'s generated straight-line elimination; with held joints it is
:class:`ConstrainedSolver`:

* Stick model: a joint with Coulomb/static friction whose velocity is 0, or whose step would
  reach or cross 0, is held at q_dot+ = 0 by friction as a constraint; the constraint torque is
  computed with the full coupled M (other joints free). If it exceeds the breakaway level
  gamma_i (F_c + F_s) the joint is released, sliding with that friction level opposing the push,
  and the step is solved again (one joint at a time, each at most once). So sign friction never
  reverses a velocity by itself: no chatter at zero velocity, exact rest (q_dot = 0.0).
  The brake uses the same constraint without a torque limit.
"""
from __future__ import annotations

import math
from operator import mul

import numpy as np

__all__ = ["ConstrainedSolver", "make_solver", "sub_solve"]

_GENERATED_SOLVE_UPTO = 12  # chains up to this long use a generated straight-line solver
_NUMPY_CONSTRAINED_FROM = 12  # chains at least this long use numpy in the constrained step


def make_solver(n: int, c_rows: list[list[float]], c_np: np.ndarray):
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


def sub_solve(a: list[list[float]], b: list[float]) -> list[float]:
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


class ConstrainedSolver:
    """Step accelerations with brakes and sticking friction as velocity constraints.

    ``solve(mm, bias, fns, v, u, locked)`` returns (q_dd, generalised force Q = M_tot q_dd +
    bias per joint, held joints). Free rows: (M_tot + h/2 D) q_dd = u - f(q_dot) - D q_dot -
    bias. Held rows: q_dd = -q_dot/h (q_dot+ = 0) and the brake/stiction supplies lam =
    (M_tot q_dd)_i - (u - bias)_i. A joint held by friction breaks away when |lam| exceeds
    gamma (F_c + F_s) = ``cap``. Lists in Python up to _NUMPY_CONSTRAINED_FROM joints, numpy
    from there on; same algorithm.
    """

    def __init__(self, m_rot: np.ndarray, d_joint: list[float], cap: list[float], h: float):
        n = len(d_joint)
        self.n, self.h = n, h
        self._d, self._cap = d_joint, list(cap)
        self._stick = [i for i in range(n) if cap[i] > 0.0]
        self._m_rot, self._m_rot_rows = m_rot, m_rot.tolist()
        self._hh_d = [0.5 * h * x for x in d_joint]
        self.solve = self._solve_np if n >= _NUMPY_CONSTRAINED_FROM else self._solve_py

    def set_cap(self, index: int, cap: float) -> None:
        """Breakaway torque of joint ``index`` from now on (friction, plus a friction brake
        while it is engaged)."""
        self._cap[index] = cap
        self._stick = [i for i in range(self.n) if self._cap[i] > 0.0]

    def _solve_py(self, mm, bias, fns, v, u, locked):
        n, h = self.n, self.h
        hh_d, d, cap = self._hh_d, self._d, self._cap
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
                for i, x in zip(free, sub_solve(sub, b), strict=True):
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
            new = [i for i in self._stick if i not in held_set and i not in released
                   and v[i] * (v[i] + h * qdd[i]) <= 0.0]
            if not new:
                break
            held.extend(new)
        gen_force = [sum(map(mul, mt[i], qdd)) + bias[i] for i in range(n)]
        return qdd, gen_force, held

    def _solve_np(self, mm, bias, fns, v, u, locked):
        n, h = self.n, self.h
        v = np.asarray(v)
        d = np.asarray(self._d)
        cap = self._cap
        mt = np.asarray(mm) + self._m_rot                                  # M_tot
        a_mat = mt + np.diag(0.5 * h * d)
        w = np.asarray(u) - np.asarray(bias)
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
            new = [i for i in self._stick if i not in held_set and i not in released
                   and v[i] * v_next[i] <= 0.0]
            if not new:
                break
            held.extend(new)
        gen_force = mt @ qdd + np.asarray(bias)
        return qdd.tolist(), gen_force.tolist(), held
