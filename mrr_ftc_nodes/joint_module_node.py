"""joint_module: the ROS 2 shell around one module's :class:`JointModuleCore`.

Started once per module, in the namespace ``/mrr/<module>``::

    ros2 run mrr_ftc joint_module --ros-args -p module:=m2 \
        --params-file config/params/paper_sec5.yaml
    mrr module m2 --params-file config/params/paper_sec5.yaml      # project venv

It subscribes only to its own ``encoder`` and ``torque`` (and ``/clock``), and publishes
``command`` (stamped with the measurement it answers), ``fault`` (latched, on change and as a
heartbeat), ``residual`` and ``/diagnostics``. Every controller, observer, detector, health and
trajectory setting is a ROS parameter declared from the single schema in
:mod:`mrr_ftc_nodes.core.params`, with its description and range; a value the schema refuses
stops the node at start-up with the parameter's name and allowed range, and is refused when
set at run time. Parameters set at run time rebuild the core's configuration (estimates and
detector state start afresh).
"""
from __future__ import annotations

import math
import re
import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core import params
from mrr_ftc_nodes.core.module import OK, JointModuleCore
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.core.trajectory import TRAJECTORY_TYPES, from_spec
from mrr_ftc_nodes.share import configure_dds
from mrr_ftc_nodes.state_store import EventLog, read_state, write_state

MODULE_NAME = re.compile(r"^[a-z][a-z0-9_]{0,31}$")
HEARTBEAT_PERIOD_S = 1.0
_BIG = 1e300

# Node-level settings that are not part of the core's ModuleConfig.
NODE_PARAMS = {
    "control_rate": (1000.0, "module control rate, sets the adaptation step [Hz]",
                     {"gt": 0.0, "le": 100000.0}),
    "trajectory.type": ("paper_sec5", "desired trajectory: " + ", ".join(TRAJECTORY_TYPES),
                        {"choices": TRAJECTORY_TYPES}),
    "trajectory.amplitudes": ((1.0, -0.5), "sines: amplitudes a_k [rad]", {}),
    "trajectory.omegas": ((1.0, 2.0), "sines: angular frequencies omega_k [rad/s]",
                          {"ge": 0.0}),
    "trajectory.phases": ((), "sines: phases phi_k [rad], empty = all zero", {}),
    "trajectory.offset": (0.0, "sines: constant offset [rad]", {}),
    "trajectory.amplitude": (0.2, "paper_sec6: amplitude A [rad]", {}),
    "state_file": ("", "JSON snapshot of the learned and detected state, resumed at start "
                   "('' = off)", {}),
    "state_period": (1.0, "how often the snapshot is written, and at every flag change [s]",
                     {"gt": 0.0}),
    "event_log": ("", "JSON-lines log of every fault-flag change ('' = off)", {}),
}


def _descriptor(name: str, default, meta) -> ParameterDescriptor:
    rng = params.range_text(meta, default)
    desc = ParameterDescriptor(name=name, description=f"{meta.get('description', '')} "
                                                      f"(allowed: {rng})")
    lo = meta.get("ge", meta.get("gt"))
    hi = meta.get("le", meta.get("lt"))
    if isinstance(default, bool) or isinstance(default, str | tuple):
        return desc
    if lo is None and hi is None:
        return desc
    if isinstance(default, int):
        desc.integer_range = [IntegerRange(from_value=int(lo if lo is not None else -2**62),
                                           to_value=int(hi if hi is not None else 2**62),
                                           step=0)]
    else:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(lo if lo is not None else -_BIG),
            to_value=float(hi if hi is not None else _BIG), step=0.0)]
    return desc


def _ros_value(default):
    """A declare_parameter default; empty arrays need an explicit type."""
    if isinstance(default, tuple):
        return Parameter.Type.DOUBLE_ARRAY if not default else [float(v) for v in default]
    return default


class JointModuleNode(Node):
    """One joint module: measurement in, core step, command and reports out."""

    def __init__(self, module: str, **node_kwargs):
        if not MODULE_NAME.match(module or ""):
            raise ConfigError(f"module: must match {MODULE_NAME.pattern} (a ROS name), got "
                              f"{module!r}")
        super().__init__("joint_module", namespace=protocol.namespace(module), **node_kwargs)
        self.module = module
        self.resumed = False
        self._declare_parameters()
        self.core = self._build_core()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        self._state_file = self.get_parameter("state_file").value
        self._event_log = (EventLog(self.get_parameter("event_log").value)
                           if self.get_parameter("event_log").value else None)
        self._resume()
        self._pending: dict[int, list] = {}     # stamp key -> [encoder msg, torque msg]
        self.stale = False
        self._last_sample_wall = None
        self._fault_published: bool | None = None
        self._last = None
        self.samples = 0
        self.rejected = 0
        self._last_reason = ""
        self._cmd_pub = self.create_publisher(JointState, protocol.COMMAND,
                                              protocol.COMMAND_QOS)
        self._fault_pub = self.create_publisher(Bool, protocol.FAULT, protocol.LATCHED_QOS)
        self._residual_pub = self.create_publisher(JointState, protocol.RESIDUAL,
                                                   protocol.RECORD_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, protocol.DIAGNOSTICS, 10)
        self.create_subscription(JointState, protocol.ENCODER, self._on_encoder,
                                 protocol.STREAM_QOS)
        self.create_subscription(WrenchStamped, protocol.TORQUE, self._on_torque,
                                 protocol.STREAM_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._steady = steady
        self.create_timer(HEARTBEAT_PERIOD_S, self._heartbeat, clock=steady)
        self.create_timer(protocol.LIVELINESS_ASSERT_S, self._cmd_pub.assert_liveliness,
                          clock=steady)
        self.create_timer(self.core.control_period, self._check_stale, clock=steady)
        if self._state_file:
            self.create_timer(self.get_parameter("state_period").value, self._save_state,
                              clock=steady)
        self._publish_fault(force=True)
        self.get_logger().info(f"module {module}: ready, threshold "
                               f"{self.core.detector.threshold:g} rad/s")

    # --- parameters -------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        self.declare_parameter("module", self.module, ParameterDescriptor(
            name="module", description="module name; the node runs in /mrr/<module>",
            read_only=True))
        self._core_names = []
        for name, default, meta in params.parameter_specs():
            self._declare(name, default, meta)
            self._core_names.append(name)
        for name, (default, text, meta) in NODE_PARAMS.items():
            self._declare(name, default, {"description": text, **meta})

    def _declare(self, name: str, default, meta) -> None:
        try:
            self.declare_parameter(name, _ros_value(default), _descriptor(name, default, meta))
        except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
            given = self._parameter_overrides.get(name)
            value = given.value if given is not None else "?"
            raise ConfigError(f"{name}: must be {params.range_text(meta, default)}, got {value!r}"
                              ) from exc

    def _value(self, name: str):
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:
            return ()          # an array left at its empty default

    def _values(self, overrides: dict | None = None) -> dict:
        values = {name: self._value(name) for name in (*self._core_names, *NODE_PARAMS)}
        values.update(overrides or {})
        return {k: (tuple(v) if isinstance(v, list | tuple) or hasattr(v, "tolist") else v)
                for k, v in values.items()}

    @staticmethod
    def _trajectory_spec(values: dict) -> dict:
        kind = values["trajectory.type"]
        if kind == "paper_sec6":
            return {"type": kind, "amplitude": values["trajectory.amplitude"]}
        if kind == "sines":
            amps, omegas = values["trajectory.amplitudes"], values["trajectory.omegas"]
            phases = values["trajectory.phases"] or (0.0,) * len(amps)
            if not len(amps) == len(omegas) == len(phases):
                raise ConfigError("trajectory.amplitudes, trajectory.omegas, trajectory.phases:"
                                  f" need equal lengths, got {len(amps)}, {len(omegas)}, "
                                  f"{len(phases)}")
            return {"type": kind, "terms": [list(t) for t in zip(amps, omegas, phases,
                                                                   strict=True)],
                    "offset": values["trajectory.offset"]}
        return {"type": kind}

    def _core_from(self, values: dict) -> JointModuleCore:
        config = params.build_module_config(
            params.unflatten({k: values[k] for k in self._core_names}), "")
        trajectory = from_spec(self._trajectory_spec(values), "trajectory")
        rate = values["control_rate"]
        if not (isinstance(rate, int | float) and math.isfinite(rate) and rate > 0):
            raise ConfigError(f"control_rate: must be > 0 Hz, got {rate!r}")
        return JointModuleCore(config, trajectory, 1.0 / rate)

    def _build_core(self) -> JointModuleCore:
        return self._core_from(self._values())

    def _on_set_parameters(self, changed: list[Parameter]) -> SetParametersResult:
        try:
            self._core_from(self._values({p.name: p.value for p in changed}))
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, changed: list[Parameter]) -> None:
        self.core = self._core_from(self._values())
        self.get_logger().info("parameters changed (" + ", ".join(p.name for p in changed)
                               + "): core rebuilt")
        self._publish_fault(force=True)

    # --- data path --------------------------------------------------------------------
    def _on_encoder(self, msg: JointState) -> None:
        self._collect(protocol.stamp_key(msg.header.stamp), 0, msg)

    def _on_torque(self, msg: WrenchStamped) -> None:
        self._collect(protocol.stamp_key(msg.header.stamp), 1, msg)

    def _collect(self, key: int, slot: int, msg) -> None:
        entry = self._pending.setdefault(key, [None, None])
        entry[slot] = msg
        if entry[0] is not None and entry[1] is not None:
            del self._pending[key]
            for old in [k for k in self._pending if k < key]:
                del self._pending[old]       # a partner that never came: drop it
            self._step(entry[0], entry[1])

    def _step(self, enc: JointState, torque: WrenchStamped) -> None:
        stamp = enc.header.stamp
        self._last_sample_wall = time.monotonic()
        if self.stale:
            self.stale = False
            t_new = protocol.from_stamp(stamp)
            if self.core.last_time is not None and t_new <= self.core.last_time:
                # the simulation (or the drive) restarted its clock while we were stale
                self.core.resync()
                self.get_logger().warn(f"measurements are back with time {t_new:.3f} s "
                                       "before the last one: new time base, estimates kept")
            else:
                self.get_logger().info("measurements are back: leaving the stale state")
        reason = ""
        if list(enc.name) != [self.module] or len(enc.position) != 1 or len(enc.velocity) != 1:
            reason = (f"encoder: expected name [{self.module}] with one position and one "
                      f"velocity, got name {list(enc.name)}")
        if reason:
            out = None
            self.core.step(math.nan, math.nan, math.nan, math.nan)
        else:
            out = self.core.step(protocol.from_stamp(stamp), enc.position[0], enc.velocity[0],
                                 torque.wrench.torque.z)
            reason = out.reason
        self.samples += 1
        tau = out.tau_c if out is not None else 0.0
        self._cmd_pub.publish(protocol.command_msg(self.module, stamp, tau))
        if out is not None and out.state == OK:
            self._residual_pub.publish(protocol.residual_msg(
                self.module, stamp, residual=out.residual,
                threshold=self.core.detector.threshold, k_hat=out.k_hat, q_d=out.q_d,
                q=enc.position[0], tau_c=out.tau_c, tau_s=torque.wrench.torque.z,
                fault=float(out.fault)))
        changed_state = bool(reason) != bool(self._last_reason)
        if reason:
            self.rejected += 1
            self.get_logger().error(f"sample rejected: {reason}", throttle_duration_sec=1.0)
        self._last_reason = reason
        self._last = out
        if out is not None and out.fault_rising:
            self.get_logger().warn(f"FAULT detected at t = {protocol.from_stamp(stamp):.3f} s,"
                                   f" |e| = {abs(out.residual):.4g} rad/s > "
                                   f"{self.core.detector.threshold:g}")
        if self.core.detector.fault != self._fault_published:
            # on disk first, then announced: a kill right after the announcement keeps it
            self._log_event(protocol.from_stamp(stamp), out)
            self._save_state()
            self._publish_fault()
            self._publish_diagnostics()
        elif changed_state:
            self._publish_diagnostics()

    # --- robustness -------------------------------------------------------------------
    def _check_stale(self) -> None:
        """Safe state when measurements stop: zero command, diagnostics STALE."""
        if self._last_sample_wall is None or self.stale:
            return
        if time.monotonic() - self._last_sample_wall > self.core.config.input.timeout:
            self.stale = True
            self.core.observer.v = None          # restart from the measured velocity
            self._cmd_pub.publish(protocol.command_msg(self.module,
                                                       self.get_clock().now().to_msg(), 0.0))
            self.get_logger().error(f"no measurement for {self.core.config.input.timeout:g} s:"
                                    " zero command (stale)")
            self._publish_diagnostics()

    def _resume(self) -> None:
        if not self._state_file:
            return
        try:
            state = read_state(self._state_file)
            if state is None:
                self.get_logger().info(f"no saved state at {self._state_file}: fresh start")
                return
            if state.get("module") != self.module:
                raise ValueError(f"it belongs to module {state.get('module')!r}")
            self.core.restore(state)
        except (ValueError, KeyError, TypeError) as exc:
            self.get_logger().error(f"saved state {self._state_file} not used ({exc}): fresh "
                                    "start")
            return
        self.resumed = True
        self.get_logger().info(f"resumed from {self._state_file}: fault latched = "
                               f"{self.core.detector.fault}, K_hat = "
                               f"{self.core.health.k_hat:.3f}")

    def _save_state(self) -> None:
        if self._state_file:
            write_state(self._state_file, {"module": self.module, **self.core.snapshot()})

    def _log_event(self, t: float, out) -> None:
        if self._event_log is None:
            return
        core = self.core
        self._event_log.append({
            "module": self.module, "event": "fault_raised" if core.detector.fault
            else "fault_cleared", "t": t, "wall_time": time.time(),
            "residual": out.residual if out is not None else None,
            "threshold": core.detector.threshold, "k_hat": core.health.k_hat})

    # --- reports ----------------------------------------------------------------------
    def _publish_fault(self, force: bool = False) -> bool:
        fault = self.core.detector.fault
        if force or fault != self._fault_published:
            self._fault_pub.publish(Bool(data=fault))
            self._fault_published = fault
            return True
        return False

    def _heartbeat(self) -> None:
        self._publish_fault(force=True)
        self._publish_diagnostics()

    def diagnostic_status(self) -> DiagnosticStatus:
        core = self.core
        if self.stale:
            level, state = DiagnosticStatus.STALE, "stale"
            message = f"no measurement for more than {core.config.input.timeout:g} s"
        elif self._last_reason:
            level, message, state = DiagnosticStatus.ERROR, self._last_reason, "invalid_input"
        elif core.detector.fault:
            level, state = DiagnosticStatus.WARN, "fault"
            message = f"actuator fault latched at t = {core.detector.first_detection:.3f} s"
        elif self.samples == 0:
            level, message, state = DiagnosticStatus.OK, "waiting for measurements", "waiting"
        else:
            level, message, state = DiagnosticStatus.OK, "tracking", "ok"
        residual = self._last.residual if self._last is not None else 0.0
        values = {"residual": f"{residual:.6g}", "threshold": f"{core.detector.threshold:.6g}",
                  "k_hat": f"{core.health.k_hat:.4f}", "state": state,
                  "samples": str(self.samples), "rejected": str(self.rejected)}
        return DiagnosticStatus(level=level, name=f"mrr/{self.module}", message=message,
                                hardware_id=self.module,
                                values=[KeyValue(key=k, value=v) for k, v in values.items()])

    def _publish_diagnostics(self) -> None:
        msg = DiagnosticArray()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.status = [self.diagnostic_status()]
        self._diag_pub.publish(msg)


def _module_from_args(context) -> str:
    """The ``module`` parameter given on the command line (needed for the namespace)."""
    probe = Node("joint_module_args", context=context, start_parameter_services=False,
                 enable_rosout=False)
    try:
        return probe.declare_parameter("module", "").value
    finally:
        probe.destroy_node()


def main(args: list[str] | None = None) -> int:
    configure_dds()
    rclpy.init(args=args)
    node = None
    try:
        module = _module_from_args(rclpy.get_default_context())
        node = JointModuleNode(module)
        rclpy.spin(node)
    except (ConfigError, ParameterException) as exc:
        print(f"joint_module: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
