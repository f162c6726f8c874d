"""Sensor models of the modules: joint torque sensor (eq. 8) and motor-side encoder.

* Torque sensor, eq. (8): tau_s = (tau_J - mu) / g + noise, gain g, offset mu, white Gaussian
  noise of standard deviation noise_std (one draw per joint and reading, only if any joint has
  noise), from the coupling torque tau_J of the latest physics step.
* Encoder on the motor shaft: the motor angle gamma q relative to the housing quantised to
  2 pi / counts_per_rev (counts_per_rev = 0: ideal); the drive's velocity is the difference of
  quantised angles per physics step (ideal encoder: the step's mean velocity (q+ - q)/h)
  through a first-order low-pass at velocity_filter_hz (0: none). A joint with an ideal
  encoder and no filter reads the true q_dot.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .hardware import ModuleHardware, SensorSample

__all__ = ["Encoders", "TorqueSensors", "read_sensors"]

_TWO_PI = 2.0 * math.pi


class TorqueSensors:
    """The chain's joint torque sensors, eq. (8); ``offset`` may be changed (a drift)."""

    def __init__(self, modules: Sequence[ModuleHardware], seed: int):
        self.gain = [float(m.torque_sensor.gain) for m in modules]
        self.offset = [float(m.torque_sensor.offset) for m in modules]
        self.noise_std = [float(m.torque_sensor.noise_std) for m in modules]
        self._any_noise = any(s > 0.0 for s in self.noise_std)
        self._rng = np.random.default_rng(seed)
        self._zeros = [0.0] * len(modules)

    def noise(self) -> list[float]:
        """Standard normal draws of one reading, one per joint (zeros: no joint is noisy)."""
        return (self._rng.standard_normal(len(self._zeros)).tolist() if self._any_noise
                else self._zeros)


class Encoders:
    """State and constants of the chain's motor-side encoders and drive velocity filters.

    res: angle resolution [rad] per joint (0: ideal); alpha: low-pass gain per physics step
    (1: none); theta: quantised motor angles of the latest step; vel: the drive velocities.
    joints: the joints with a quantised or filtered encoder (``on``); the others read the true
    q_dot. ChainPlant.advance updates theta and vel every physics step inline (a call per
    step would cost ~5 % of the step).
    """

    def __init__(self, modules: Sequence[ModuleHardware], gear_ratios: list[float], h: float,
                 q0: Sequence[float], qdot0: Sequence[float]):
        n = len(modules)
        self.gamma = gear_ratios
        self.res = [(_TWO_PI / m.encoder.counts_per_rev) if m.encoder.counts_per_rev
                    else 0.0 for m in modules]
        self.alpha = [1.0 - math.exp(-_TWO_PI * m.encoder.velocity_filter_hz * h)
                      if m.encoder.velocity_filter_hz > 0.0 else 1.0 for m in modules]
        self.joints = [i for i in range(n) if self.res[i] > 0.0 or self.alpha[i] < 1.0]
        self.on = [i in self.joints for i in range(n)]
        self.theta = [self._motor_angle(i, q0[i]) for i in range(n)]  # quantised
        self.vel = list(qdot0)

    def _motor_angle(self, i: int, q: float) -> float:
        """Quantised motor angle (relative to the housing) of joint i at joint angle q."""
        res = self.res[i]
        theta = self.gamma[i] * q
        return math.floor(theta / res + 0.5) * res if res > 0.0 else theta


def read_sensors(t: float, q: Sequence[float], v: Sequence[float], tau_j: Sequence[float],
                 encoders: Encoders, torque_sensors: TorqueSensors) -> list[SensorSample]:
    """Encoder position, drive velocity and torque-sensor output (eq. 8) per module at the
    true q, q_dot and coupling torque tau_J (one loop: this runs every control step)."""
    noise = torque_sensors.noise()
    res_, gam, on, vel = encoders.res, encoders.gamma, encoders.on, encoders.vel
    offset, gain, std = torque_sensors.offset, torque_sensors.gain, torque_sensors.noise_std
    floor = math.floor
    out = []
    for i in range(len(q)):
        res = res_[i]
        qi = q[i]
        if res > 0.0:
            g = gam[i]
            qi = floor(g * qi / res + 0.5) * res / g
        qdot = vel[i] if on[i] else v[i]
        tau_s = (tau_j[i] - offset[i]) / gain[i] + std[i] * noise[i]   # eq. (8)
        out.append(SensorSample(t, qi, qdot, tau_s))
    return out
