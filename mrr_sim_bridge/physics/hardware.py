"""Hardware description of one robot module: link, actuator, torque sensor, encoder.

Frozen dataclasses whose field names are the contract with the scenario file. They model the
module of the paper: rotor (inertia I_m) -> rigid speed reducer (ratio gamma) -> joint torque
sensor -> link. Friction follows eq. (4)/(5), the torque sensor eq. (8).

Each field is a setting of the one schema (:func:`mrr_ftc_nodes.core.schema.setting`): its
description and rule are written here once, and give both the scenario file's JSON Schema of
a module's hardware (:func:`~mrr_ftc_nodes.core.schema.json_schema_of`) and the checks of
hardware built in code. The classes do not validate themselves on construction;
`ModuleHardware.validate(path)` (called by `ChainPlant`) raises a ValueError
(:class:`~mrr_ftc_nodes.core.schema.ConfigError`) naming the offending field, e.g.
"modules[1].link.mass: must be > 0, got -1".
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from mrr_ftc_nodes.core.names import MODULE_NAME_PATTERN
from mrr_ftc_nodes.core.schema import REQUIRED, ConfigError, setting, validate_group

__all__ = [
    "ActuatorSpec",
    "EncoderSpec",
    "FrictionSpec",
    "LinkSpec",
    "ModuleHardware",
    "SensorSample",
    "TorqueSensorSpec",
]


def real_number(value: object, path: str) -> float:
    """`value` as a finite float, or ValueError naming `path`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{path}: must be a real number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{path}: must be finite, got {value!r}")
    return x


def non_negative(value: object, path: str) -> float:
    x = real_number(value, path)
    if x < 0.0:
        raise ValueError(f"{path}: must be >= 0, got {value!r}")
    return x


@dataclass(frozen=True)
class FrictionSpec:
    """Joint friction of eq. (4), expressed on the rotor side as a function of the JOINT velocity.

    f(q_dot) = viscous*q_dot + (coulomb + static*exp(-stribeck*q_dot**2))*sat(q_dot),
    sat = sign with sat(0) = 0 (eq. 5). The generalised force on the joint is gamma*f.
    static is the Stribeck peak above Coulomb; the breakaway level is F_c + F_s.
    """

    viscous: float = setting(REQUIRED, "B, rotor side [N m s/rad]", ge=0)
    coulomb: float = setting(REQUIRED, "F_c [N m]", ge=0)
    static: float = setting(REQUIRED, "F_s [N m]", ge=0)
    stribeck: float = setting(REQUIRED, "F_tau [s^2/rad^2]", ge=0)

    def validate(self, path: str = "friction") -> None:
        validate_group(self, path)


@dataclass(frozen=True)
class LinkSpec:
    """Rigid link of a planar chain (a rod along its local x axis).

    The rotor of the NEXT module, which sits on this link, is lumped into its mass; the
    centre of mass lies on the link, 0 <= com <= length.
    """

    mass: float = setting(REQUIRED, "link mass [kg]", gt=0)
    length: float = setting(REQUIRED, "joint-to-joint length [m]", gt=0, le=10)
    com: float = setting(REQUIRED, "joint axis to centre of mass [m]", ge=0)
    inertia: float = setting(REQUIRED, "inertia about the COM, joint axis [kg m^2]", gt=0)

    def cross_check(self, path: str) -> None:
        if self.com > self.length:
            raise ConfigError(f"{path}.com: must be <= length ({path}.com: must be <= "
                              f"link.length = {self.length!r}), got {self.com!r}")

    def validate(self, path: str = "link") -> None:
        validate_group(self, path)


@dataclass(frozen=True)
class ActuatorSpec:
    """Motor + rigid speed reducer; the rotor angle relative to its housing is gamma*q."""

    rotor_inertia: float = setting(REQUIRED, "I_m, about the rotor axis (parallel to the "
                                   "joint axis); 0 = no rotor [kg m^2]", ge=0)
    gear_ratio: float = setting(REQUIRED, "gamma [-]", ge=1)
    friction: FrictionSpec = REQUIRED
    brake_torque: float = setting(
        0.0, "holding torque of the module's brake, joint side: a friction brake that slips "
        "above it; 0 = an ideal lock that holds any torque and stops the joint within one "
        "physics step [N m]", ge=0, le=1e6)

    def validate(self, path: str = "actuator") -> None:
        validate_group(self, path)


@dataclass(frozen=True)
class TorqueSensorSpec:
    """Joint torque sensor between gear output and link, eq. (8).

    The true coupling torque is tau_J = gain*tau_s + offset, so the sensor OUTPUT is
    tau_s = (tau_J - offset)/gain + N(0, noise_std²) (noise per sample).
    """

    gain: float = setting(1.0, "eta of eq. (8): tau_J = gain tau_s + offset [-]", gt=0)
    offset: float = setting(0.0, "mu of eq. (8) [N m]", ge=-1e4, le=1e4)
    noise_std: float = setting(0.0, "white noise on the sensor output [N m]", ge=0)

    def validate(self, path: str = "torque_sensor") -> None:
        validate_group(self, path)


@dataclass(frozen=True)
class EncoderSpec:
    """Motor-side incremental encoder and the drive's velocity estimate.

    Position reported = quantized motor angle / gamma, so the joint resolution is
    2*pi/(counts_per_rev*gamma). Velocity as a servo drive measures it: the quantized motor
    position is differenced at every physics step, divided by gamma and passed through a
    first-order low-pass with cut-off velocity_filter_hz (discretised exactly for a held input:
    y += (1 - exp(-2*pi*f_c*dt))*(raw - y)); the filter starts at the initial true velocity.
    With counts_per_rev = 0 and no filter the velocity is the exact one.
    """

    counts_per_rev: int = setting(1_048_576, "motor-side counts per turn, 0 = ideal", ge=0)
    velocity_filter_hz: float = setting(200.0, "drive's velocity low-pass, 0 = none [Hz]",
                                        ge=0)

    def validate(self, path: str = "encoder") -> None:
        validate_group(self, path)


@dataclass(frozen=True)
class ModuleHardware:
    """One module: its link (driven by its joint), actuator, torque sensor and encoder."""

    name: str = setting(REQUIRED, "module name, also its ROS namespace /mrr/<name>",
                        pattern=MODULE_NAME_PATTERN)
    link: LinkSpec = REQUIRED
    actuator: ActuatorSpec = REQUIRED
    torque_sensor: TorqueSensorSpec = field(default_factory=TorqueSensorSpec)
    encoder: EncoderSpec = field(default_factory=EncoderSpec)

    def validate(self, path: str = "module") -> None:
        validate_group(self, path)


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
