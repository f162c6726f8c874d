"""pybullet worlds of the physics: one private DIRECT client each, the chain's bodies in it.

Every plant and model owns a BulletClient of its own (:class:`ChainWorld`), never pybullet's
module-global connection, so worlds share no bodies or caches. From the body of
:func:`.urdf.build_urdf` pybullet gives the link part of eq. (6): M_link(q)
(calculateMassMatrix) and C(q, q_dot) q_dot + g(q) (calculateInverseDynamics).
gravity=False: horizontal plane, gravity=True: vertical plane, gravity (0, -GRAVITY, 0).
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence

from .hardware import ModuleHardware
from .muted_output import STDERR, muted
from .urdf import build_urdf

with muted(STDERR):                  # its build-time banner
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

__all__ = ["GRAVITY", "ChainWorld", "disconnect", "load_chain", "new_world", "quiet_client"]

GRAVITY = 9.81  # m/s², along -y in the plane of motion when gravity=True
MAX_BODIES = 8  # payload variants kept loaded before the pybullet client is rebuilt


def quiet_client() -> BulletClient:
    """A DIRECT client; pybullet's C code prints 'argv[0]=' on stdout when it connects, which
    would garble the CLI's and the nodes' output, so stdout is muted at the fd level."""
    with muted():
        return BulletClient(connection_mode=pybullet.DIRECT)


def new_world(gravity: bool) -> BulletClient:
    """A quiet client with the plane's gravity set (see the module docstring)."""
    p = quiet_client()
    p.setGravity(0.0, -GRAVITY if gravity else 0.0, 0.0)
    return p


def load_chain(client: BulletClient, urdf: str, prefix: str = "mrr_chain_") -> int:
    """Load a chain URDF (text) as a fixed-base body with its own inertias, all damping off."""
    fd, path = tempfile.mkstemp(prefix=prefix, suffix=".urdf")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(urdf)
        body = client.loadURDF(path, useFixedBase=True,
                               flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    finally:
        os.unlink(path)
    for j in range(-1, client.getNumJoints(body)):
        client.changeDynamics(body, j, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
    return body


def disconnect(client: BulletClient) -> None:
    """Disconnect, ignoring a connection that is already gone."""
    try:
        client.disconnect()
    except pybullet.error:
        pass


class ChainWorld:
    """A private pybullet world of one chain, with one body per payload mass.

    pybullet 3.2.7 caches the inverse-dynamics tree that calculateMassMatrix and
    calculateInverseDynamics use per multibody; changeDynamics(mass=...) does not reach it,
    and after removeBody + loadURDF a new body can get the freed body's stale tree
    (measured). So bodies are never removed: one body per payload mass is kept loaded in
    the private client (about 0.3 ms per new mass); past MAX_BODIES the client is rebuilt
    (about 13 ms), which drops every cache. After :meth:`select`: ``client``, ``body`` and its
    ``urdf``, and the client's ``calc_mm``/``calc_id`` bound once (BulletClient.__getattr__
    builds a functools.partial per access, ~1 µs).
    """

    def __init__(self, hardware: Sequence[ModuleHardware], *, gravity: bool,
                 time_step: float | None = None):
        self.hardware, self.gravity, self.time_step = hardware, gravity, time_step
        self.client: BulletClient | None = None
        self.body, self.urdf = -1, ""
        self.calc_mm = self.calc_id = None
        self._bodies: dict[float, int] = {}
        self._urdfs: dict[int, str] = {}

    def select(self, payload_mass: float) -> None:
        """Make the body with this tip payload [kg] current, loading it if needed."""
        body = self._bodies.get(payload_mass)
        if body is None:
            if self.client is None or len(self._bodies) >= MAX_BODIES:
                self._new_client()
            urdf = build_urdf(self.hardware, payload_mass)
            p = self.client
            body = load_chain(p, urdf)
            n = len(self.hardware)
            p.setJointMotorControlArray(body, list(range(n)), pybullet.VELOCITY_CONTROL,
                                        forces=[0.0] * n)
            self._urdfs[body] = urdf
            self._bodies[payload_mass] = body
        self.body = body
        self.urdf = self._urdfs[body]

    def _new_client(self) -> None:
        if self.client is not None:
            self.client.disconnect()
        p = new_world(self.gravity)
        if self.time_step is not None:
            p.setTimeStep(self.time_step)
        self.client = p
        self._bodies = {}
        self._urdfs = {}
        self.calc_mm = p.calculateMassMatrix
        self.calc_id = p.calculateInverseDynamics

    def close(self) -> None:
        """Disconnect the client (idempotent; a later :meth:`select` opens a new one)."""
        if self.client is not None:
            disconnect(self.client)
            self.client = None
