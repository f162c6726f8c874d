"""Rigid-body model of the whole chain: M_tot(q) = M_link(q) + M_rot and C(q, q_dot) q_dot + g(q).

The inertia and bias terms of eq. (6) for all joints at once, built exactly as the plant
(:class:`.chain.ChainPlant`) builds them: links from :func:`.urdf.build_urdf` in a private
pybullet world of :mod:`.client`, rotors as the constant M_rot of :func:`rotor_inertia`.

Rotor i sits in module i on link i-1 (module 1: on the fixed base); its angle relative to the
housing is gamma_i*q_i, its absolute speed a_i.q_dot with a_i[k] = gamma_i (k = i), 1 (k < i),
0 (k > i). Rotor mass is lumped into the link that carries it (LinkSpec.mass); rotors are
axisymmetric, so they add only M_rot = sum_i I_mi a_i a_i^T (constant) to the inertia and no
Coriolis term. Row i of M_tot q_dd = Q - bias is then eq. (6) with delta_i = I_mi sum_{j<i}
q_dd_j (eq. 7). The centralised baselines use :class:`ChainModel` as their model of the chain.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .client import ChainWorld
from .hardware import ModuleHardware

__all__ = ["ChainModel", "rotor_inertia"]


def rotor_inertia(gear_ratios: Sequence[float], rotor_inertias: Sequence[float]) -> np.ndarray:
    """M_rot = sum_i I_mi a_i a_i^T (see the module docstring), n x n."""
    n = len(gear_ratios)
    a = np.zeros((n, n))
    for i in range(n):
        a[i, :i] = 1.0
        a[i, i] = gear_ratios[i]
    return np.einsum("i,ij,ik->jk", np.asarray(rotor_inertias), a, a)


class ChainModel:
    """The rigid-body model of the whole chain, independent of the plant's pybullet client.

    Links and rotors from the hardware list, the given payload at the tip; ``M_tot(q) =
    M_link(q) + M_rot`` as the plant builds it (rotor i on link i-1), ``bias = C qdot + g``.
    """

    def __init__(self, hardware: Sequence[ModuleHardware], *, gravity: bool,
                 payload_mass: float = 0.0):
        self._world = None
        self.n = n = len(hardware)
        self.gamma = np.array([float(m.actuator.gear_ratio) for m in hardware])
        rotor = np.array([float(m.actuator.rotor_inertia) for m in hardware])
        self.m_rot = rotor_inertia(self.gamma, rotor)
        self._world = world = ChainWorld(hardware, gravity=gravity)
        world.select(payload_mass)
        self._body, self._mm, self._id = world.body, world.calc_mm, world.calc_id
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
        """Disconnect the private pybullet client (idempotent)."""
        if self._world is not None:
            self._world.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass
