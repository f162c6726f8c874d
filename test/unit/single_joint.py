"""A one-joint test plant in closed form (no pybullet): rotor + gear + rigid link.

    (I_m gamma^2 + J) qddot = gamma (K tau_c - f(qdot)) - G sin q     (eq. 6)
    tau_J = J qddot + G sin q        (link inertia J and a gravity-like load G)

Integrated with small explicit steps; friction is eq. (4) with a smooth sign so the plant
needs no stick handling. Used by the controller, observer and estimator unit tests.
"""
import math
from dataclasses import dataclass


@dataclass
class SingleJoint:
    rotor_inertia: float = 0.4
    gear_ratio: float = 10.0
    link_inertia: float = 3.0
    viscous: float = 1.5
    coulomb: float = 1.0
    static: float = 3.5
    stribeck: float = 100.0
    gravity_load: float = 0.0
    k_tau: float = 1.0
    q: float = 0.0
    qdot: float = 0.0
    tau_j: float = 0.0

    def friction(self, w):
        s = math.tanh(w / 1e-3)
        stribeck = math.exp(-self.stribeck * w * w)
        return self.viscous * w + (self.coulomb + self.static * stribeck) * s

    def advance(self, tau_c: float, duration: float, substeps: int = 10):
        g = self.gear_ratio
        m = self.rotor_inertia * g * g + self.link_inertia
        h = duration / substeps
        for _ in range(substeps):
            load = self.gravity_load * math.sin(self.q)
            qddot = (g * (self.k_tau * tau_c - self.friction(self.qdot)) - load) / m
            self.tau_j = self.link_inertia * qddot + load
            self.qdot += h * qddot
            self.q += h * self.qdot
