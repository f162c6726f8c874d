"""ROS-free simulated physics of a planar chain of robot modules (paper eqs 4-8).

hardware: module descriptions (dataclasses shared with the scenario file); chain: ChainPlant,
with urdf (the links for pybullet), client (private pybullet worlds), solver (the step's linear
solves, stick/brake constraints), sensors (torque sensor, encoders) and checks (arguments);
chain_model: ChainModel, the plant's rigid-body model on its own (for the baselines).
"""
from .chain import ChainPlant
from .chain_model import ChainModel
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
    "ChainModel",
    "ChainPlant",
    "EncoderSpec",
    "FrictionSpec",
    "LinkSpec",
    "ModuleHardware",
    "SensorSample",
    "TorqueSensorSpec",
]
