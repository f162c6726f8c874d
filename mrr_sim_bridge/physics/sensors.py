"""Sensor models of the modules: joint torque sensor (eq. 8) and motor-side encoder.

* Torque sensor, eq. (8): tau_s = (tau_J - mu) / g + noise, gain g, offset mu, white Gaussian
  noise of standard deviation noise_std (one draw per joint and reading, only if any joint has
  noise), from the coupling torque tau_J of the latest physics step.
* Encoder on the motor shaft: the motor angle gamma q relative to the housing quantised to
  2 pi / counts_per_rev (counts_per_rev = 0: ideal); the drive's velocity is the difference of
  quantised angles per physics step (ideal encoder: the step's mean velocity (q+ - q)/h)
  through a first-order low-pass at velocity_filter_hz (0: none). A joint with an ideal
  encoder and no filter reads the true q_dot.

Sensor faults (:data:`SENSOR_FAULTS`, set through :func:`set_sensor_fault`; the scenario
event keys and the bridge's run-time parameters ``<key>.<module>`` are these names):

* ``torque_sensor_gain`` g: the sensor's gain eta of eq. (8) becomes g (output tau_J/g);
* ``torque_sensor_offset`` mu [N m]: its offset becomes mu (output (tau_J - mu)/g);
* ``torque_sensor_stuck`` true: the output holds the last value read before it (false: live
  again);
* ``torque_sensor_noise`` sigma [N m]: a noise burst, extra white noise of that standard
  deviation on every reading until set back to 0;
* ``encoder_stuck`` true: position and drive velocity hold the last values read (a hung
  encoder interface); false: live again;
* ``encoder_offset`` [rad]: added to the reported joint position from now on (a count slip
  or homing error of the absolute position); the drive velocity, differenced inside the
  drive, does not see it.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .hardware import ModuleHardware, SensorSample

__all__ = ["SENSOR_FAULTS", "Encoders", "SensorFault", "TorqueSensors", "check_sensor_fault",
           "read_sensors", "set_sensor_fault"]

_TWO_PI = 2.0 * math.pi


class SensorFault(NamedTuple):
    """One kind of sensor fault: its value's description and rule (the one place)."""

    description: str
    kind: type                        # float or bool
    low: float | None = None          # float: allowed range
    high: float | None = None
    low_open: bool = False            # low excluded


SENSOR_FAULTS: dict[str, SensorFault] = {
    "torque_sensor_gain": SensorFault("new gain eta of the module's torque sensor, eq. (8): "
                                      "it reads tau_J/eta [-]", float, 0.0, 1e4, True),
    "torque_sensor_offset": SensorFault("new offset mu of the module's torque sensor, eq. (8) "
                                        "[N m]", float, -1e4, 1e4),
    "torque_sensor_stuck": SensorFault("true: the torque sensor holds its last output; false: "
                                       "live again [-]", bool),
    "torque_sensor_noise": SensorFault("noise burst: extra white noise on the torque sensor, "
                                       "standard deviation (0 ends it) [N m]", float, 0.0, 1e4),
    "encoder_stuck": SensorFault("true: the encoder (position and drive velocity) holds its "
                                 "last output; false: live again [-]", bool),
    "encoder_offset": SensorFault("offset added to the reported joint position (a count slip) "
                                  "[rad]", float, -100.0, 100.0),
}


def check_sensor_fault(key: str, value: object, path: str) -> float | bool:
    """``value`` of sensor fault ``key`` checked (float or bool), or ValueError naming
    ``path`` and the allowed range."""
    fault = SENSOR_FAULTS.get(key)
    if fault is None:
        raise ValueError(f"{path}: unknown sensor fault {key!r} (one of "
                         f"{', '.join(SENSOR_FAULTS)})")
    if fault.kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{path}: must be true or false, got {value!r}")
        return value
    ok = (not isinstance(value, bool) and isinstance(value, (int, float))
          and math.isfinite(value)
          and (value > fault.low if fault.low_open else value >= fault.low)
          and value <= fault.high)
    if not ok:
        lo = "(" if fault.low_open else "["
        raise ValueError(f"{path}: must be in {lo}{fault.low:g}, {fault.high:g}], "
                         f"got {value!r}")
    return float(value)


class TorqueSensors:
    """The chain's joint torque sensors, eq. (8); ``offset`` may be changed (a drift).

    stuck: joints whose output is held at ``held``; burst_std: extra noise (a noise burst).
    """

    def __init__(self, modules: Sequence[ModuleHardware], seed: int):
        n = len(modules)
        self.gain = [float(m.torque_sensor.gain) for m in modules]
        self.offset = [float(m.torque_sensor.offset) for m in modules]
        self.noise_std = [float(m.torque_sensor.noise_std) for m in modules]
        self.stuck = [False] * n
        self.held = [math.nan] * n
        self._any_noise = any(s > 0.0 for s in self.noise_std)
        self._rng = np.random.default_rng(seed)
        self._zeros = [0.0] * n

    def set_burst(self, i: int, extra_std: float, base_std: float) -> None:
        """Noise of joint i becomes base_std (+) extra_std (independent draws: the variances
        add)."""
        self.noise_std[i] = math.hypot(base_std, extra_std)
        self._any_noise = any(s > 0.0 for s in self.noise_std)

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
        self.stuck = [False] * n
        self.held: list[tuple[float, float] | None] = [None] * n    # (q, qdot) while stuck
        self.offset = [0.0] * n                                      # encoder_offset [rad]

    def _motor_angle(self, i: int, q: float) -> float:
        """Quantised motor angle (relative to the housing) of joint i at joint angle q."""
        res = self.res[i]
        theta = self.gamma[i] * q
        return math.floor(theta / res + 0.5) * res if res > 0.0 else theta


def set_sensor_fault(i: int, key: str, value: float | bool, encoders: Encoders,
                     torque_sensors: TorqueSensors, base_noise_std: float,
                     last: SensorSample | None) -> None:
    """Apply sensor fault ``key`` (:data:`SENSOR_FAULTS`, value already checked) to joint i;
    ``last``: the joint's latest reading (what a stuck sensor holds; None: the next one)."""
    ts, enc = torque_sensors, encoders
    if key == "torque_sensor_gain":
        ts.gain[i] = float(value)
    elif key == "torque_sensor_offset":
        ts.offset[i] = float(value)
    elif key == "torque_sensor_noise":
        ts.set_burst(i, float(value), base_noise_std)
    elif key == "torque_sensor_stuck":
        ts.stuck[i] = bool(value)
        ts.held[i] = last.tau_s if (value and last is not None) else math.nan
    elif key == "encoder_stuck":
        enc.stuck[i] = bool(value)
        enc.held[i] = (last.q, last.qdot) if (value and last is not None) else None
    elif key == "encoder_offset":
        enc.offset[i] = float(value)
    else:
        raise ValueError(f"unknown sensor fault {key!r}")


def _faulty(out: list[SensorSample], encoders: Encoders, ts: TorqueSensors) -> None:
    """Overwrite the readings of joints with a stuck sensor or an encoder offset (in place;
    a stuck sensor without a held value takes this reading)."""
    for i, s in enumerate(out):
        q, qdot, tau_s = s.q + encoders.offset[i], s.qdot, s.tau_s
        if encoders.stuck[i]:
            if encoders.held[i] is None:
                encoders.held[i] = (q, qdot)
            q, qdot = encoders.held[i]
        if ts.stuck[i]:
            if math.isnan(ts.held[i]):
                ts.held[i] = tau_s
            tau_s = ts.held[i]
        out[i] = SensorSample(s.t, q, qdot, tau_s)


def any_fault(encoders: Encoders, torque_sensors: TorqueSensors) -> bool:
    """Some joint's reading is overwritten by a stuck sensor or an encoder offset."""
    return (any(encoders.stuck) or any(torque_sensors.stuck)
            or any(x != 0.0 for x in encoders.offset))


def read_sensors(t: float, q: Sequence[float], v: Sequence[float], tau_j: Sequence[float],
                 encoders: Encoders, torque_sensors: TorqueSensors,
                 faults: bool = False) -> list[SensorSample]:
    """Encoder position, drive velocity and torque-sensor output (eq. 8) per module at the
    true q, q_dot and coupling torque tau_J (one loop: this runs every control step);
    ``faults``: some sensor is stuck or offset (:func:`any_fault`)."""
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
    if faults:
        _faulty(out, encoders, torque_sensors)
    return out
