"""The rigid-body model of a whole chain for the centralised baselines (computed torque,
momentum observer): an independent pybullet world built from the same hardware list."""
from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence

import numpy as np
import pybullet

from mrr_sim_bridge.physics.chain import GRAVITY, _quiet_client, build_urdf
from mrr_sim_bridge.physics.hardware import ModuleHardware

PYTHON_UPTO = 8    # chains up to this long: plain-Python linear algebra (faster than numpy)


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
