"""ROS-free simulated physics of a planar chain of robot modules (paper eqs 4-8).

hardware: module descriptions (dataclasses shared with the scenario file); chain: ChainPlant,
with urdf (the links for pybullet), client (private pybullet worlds), solver (the step's linear
solves, stick/brake constraints), sensors (torque sensor, encoders) and checks (arguments).
"""
from .chain import ChainPlant
from .hardware import (
    ActuatorSpec,
    EncoderSpec,
    FrictionSpec,
    LinkSpec,
    ModuleHardware,
    SensorSample,
    TorqueSensorSpec,
)

__all__ = [
    "ActuatorSpec",
    "ChainPlant",
    "EncoderSpec",
    "FrictionSpec",
    "LinkSpec",
    "ModuleHardware",
    "SensorSample",
    "TorqueSensorSpec",
]
