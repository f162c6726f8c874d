"""Hardware description of one robot module: link, actuator, torque sensor, encoder.

Frozen dataclasses whose field names are the contract with the scenario file. They model the
module of the paper: rotor (inertia I_m) -> rigid speed reducer (ratio gamma) -> joint torque
sensor -> link. Friction follows eq. (4)/(5), the torque sensor eq. (8). The classes do not
validate themselves on construction; `ModuleHardware.validate(path)` (called by `ChainPlant`)
raises ValueError naming the offending field, e.g. "modules[1].link.mass: must be > 0, got -1".
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

__all__ = [
    "ActuatorSpec",
    "EncoderSpec",
    "FrictionSpec",
    "LinkSpec",
    "ModuleHardware",
    "SensorSample",
    "TorqueSensorSpec",
]


def _real(value: object, path: str) -> float:
    """`value` as a finite float, or ValueError naming `path`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{path}: must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{path}: must be finite, got {value!r}")
    return x


def _positive(value: object, path: str) -> float:
    x = _real(value, path)
    if x <= 0.0:
        raise ValueError(f"{path}: must be > 0, got {value!r}")
    return x


def _non_negative(value: object, path: str) -> float:
    x = _real(value, path)
    if x < 0.0:
        raise ValueError(f"{path}: must be >= 0, got {value!r}")
    return x


def _check_type(value: object, cls: type, path: str) -> None:
    if not isinstance(value, cls):
        raise ValueError(f"{path}: must be a {cls.__name__}, got {type(value).__name__}")


@dataclass(frozen=True)
class FrictionSpec:
    """Joint friction of eq. (4), expressed on the rotor side as a function of the JOINT velocity.

    f(q_dot) = viscous*q_dot + (coulomb + static*exp(-stribeck*q_dot**2))*sat(q_dot),
    sat = sign with sat(0) = 0 (eq. 5). The generalised force on the joint is gamma*f.

    viscous:  B    [N·m·s/rad]
    coulomb:  F_c  [N·m]
    static:   F_s  [N·m]   (Stribeck peak above Coulomb; breakaway level is F_c + F_s)
    stribeck: F_tau [s²/rad²]
    """

    viscous: float
    coulomb: float
    static: float
    stribeck: float

    def validate(self, path: str = "friction") -> None:
        for name in ("viscous", "coulomb", "static", "stribeck"):
            _non_negative(getattr(self, name), f"{path}.{name}")


@dataclass(frozen=True)
class LinkSpec:
    """Rigid link of a planar chain (a rod along its local x axis).

    mass:    [kg]   (the rotor of the NEXT module, which sits on this link, is lumped in here)
    length:  [m]    joint axis to the next joint axis (or to the tip for the last link)
    com:     [m]    joint axis to the centre of mass, along the link, 0 <= com <= length
    inertia: [kg·m²] about the COM, around the joint (z) axis
    """

    mass: float
    length: float
    com: float
    inertia: float

    def validate(self, path: str = "link") -> None:
        _positive(self.mass, f"{path}.mass")
        length = _positive(self.length, f"{path}.length")
        com = _non_negative(self.com, f"{path}.com")
        if com > length:
            raise ValueError(f"{path}.com: must be <= length ({length!r}), got {self.com!r}")
        _positive(self.inertia, f"{path}.inertia")


@dataclass(frozen=True)
class ActuatorSpec:
    """Motor + rigid speed reducer.

    rotor_inertia: I_m [kg·m²] about the rotor axis (parallel to the joint axis)
    gear_ratio:    gamma >= 1 [-]; rotor angle relative to its housing = gamma*q
    friction:      FrictionSpec of eq. (4)
    """

    rotor_inertia: float
    gear_ratio: float
    friction: FrictionSpec

    def validate(self, path: str = "actuator") -> None:
        _non_negative(self.rotor_inertia, f"{path}.rotor_inertia")
        gamma = _real(self.gear_ratio, f"{path}.gear_ratio")
        if gamma < 1.0:
            raise ValueError(f"{path}.gear_ratio: must be >= 1, got {self.gear_ratio!r}")
        _check_type(self.friction, FrictionSpec, f"{path}.friction")
        self.friction.validate(f"{path}.friction")


@dataclass(frozen=True)
class TorqueSensorSpec:
    """Joint torque sensor between gear output and link, eq. (8).

    The true coupling torque is tau_J = gain*tau_s + offset, so the sensor OUTPUT is
    tau_s = (tau_J - offset)/gain + N(0, noise_std²).

    gain:      eta [-], > 0
    offset:    mu [N·m]
    noise_std: [N·m] standard deviation of the additive white output noise (per sample)
    """

    gain: float = 1.0
    offset: float = 0.0
    noise_std: float = 0.0

    def validate(self, path: str = "torque_sensor") -> None:
        _positive(self.gain, f"{path}.gain")
        _real(self.offset, f"{path}.offset")
        _non_negative(self.noise_std, f"{path}.noise_std")


@dataclass(frozen=True)
class EncoderSpec:
    """Motor-side incremental encoder and the drive's velocity estimate.

    Position reported = quantized motor angle / gamma, so the joint resolution is
    2*pi/(counts_per_rev*gamma). Velocity as a servo drive measures it: the quantized motor
    position is differenced at every physics step, divided by gamma and passed through a
    first-order low-pass with cut-off velocity_filter_hz (discretised exactly for a held input:
    y += (1 - exp(-2*pi*f_c*dt))*(raw - y)); the filter starts at the initial true velocity.

    counts_per_rev:     counts per motor revolution (after interpolation); 0 = ideal, no
                        quantization
    velocity_filter_hz: [Hz] low-pass cut-off; 0 = no filter (raw difference quotient, which
                        equals the exact velocity when counts_per_rev = 0)
    """

    counts_per_rev: int = 1_048_576
    velocity_filter_hz: float = 200.0

    def validate(self, path: str = "encoder") -> None:
        cpr = self.counts_per_rev
        if isinstance(cpr, bool) or not isinstance(cpr, numbers.Integral) or cpr < 0:
            raise ValueError(f"{path}.counts_per_rev: must be an integer >= 0, got {cpr!r}")
        _non_negative(self.velocity_filter_hz, f"{path}.velocity_filter_hz")


@dataclass(frozen=True)
class ModuleHardware:
    """One module: its link (driven by its joint), actuator, torque sensor and encoder."""

    name: str
    link: LinkSpec
    actuator: ActuatorSpec
    torque_sensor: TorqueSensorSpec = field(default_factory=TorqueSensorSpec)
    encoder: EncoderSpec = field(default_factory=EncoderSpec)

    def validate(self, path: str = "module") -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"{path}.name: must be a non-empty string, got {self.name!r}")
        for attr, cls in (("link", LinkSpec), ("actuator", ActuatorSpec),
                          ("torque_sensor", TorqueSensorSpec), ("encoder", EncoderSpec)):
            value = getattr(self, attr)
            _check_type(value, cls, f"{path}.{attr}")
            value.validate(f"{path}.{attr}")


@dataclass(frozen=True)
class SensorSample:
    """What one module's controller may see at a control instant.

    t:     [s] plant time of the sample
    q:     [rad] joint position (quantized motor angle / gamma)
    qdot:  [rad/s] drive velocity estimate (see EncoderSpec)
    tau_s: [N·m] torque-sensor output, eq. (8)
    """

    t: float
    q: float
    qdot: float
    tau_s: float
