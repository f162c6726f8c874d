"""joint_module: the ROS 2 shell around one module's :class:`JointModuleCore`.

Started once per module, in the namespace ``/mrr/<module>``::

    ros2 run mrr_ftc joint_module --ros-args -p module:=m2 \
        --params-file config/params/paper_sec5.yaml
    mrr module m2 --params-file config/params/paper_sec5.yaml      # project venv

It subscribes only to its own ``encoder`` and ``torque`` (and ``/clock``), and publishes
``command`` (stamped with the measurement it answers), ``fault`` (latched, on change and as a
heartbeat), ``residual`` (every ``record_period``) and ``/diagnostics``. Its service
``~/reset_fault`` (``std_srvs/Trigger``, ``mrr reset <m>``) acknowledges a latched fault as
the core's rule allows (refused, with the reason, while the residual is above the threshold);
an accepted reset goes to the event log and the state file before the cleared flag is
published.

The per-step path takes and publishes CDR bytes (:mod:`mrr_ftc_nodes.cdr`; on the wire they
are ordinary ``sensor_msgs/JointState`` and ``geometry_msgs/WrenchStamped``) in a
:class:`~mrr_ftc_nodes.lean_loop.LeanGroup`: ``main()`` serves it from a
:class:`~mrr_ftc_nodes.lean_loop.LeanLoop`, any executor serves it otherwise (in-process
use). A buffer that does not decode is refused like any invalid sample (counted, ERROR on
``/diagnostics``) and not answered. Every controller, observer, detector, health and
trajectory setting is a ROS parameter declared (:mod:`mrr_ftc_nodes.ros_params`) from the
single schema of :mod:`mrr_ftc_nodes.core.params` and :mod:`mrr_ftc_nodes.core.node_config`,
with its description and range; a value the schema or one of its rules (e.g. the stability
limit of lambda dt) refuses stops the node at start-up with the parameter's name and the
rule, and is refused when set at run time. A marginal configuration is logged and reported
WARN on ``/diagnostics``. Parameters set at run time rebuild the core's configuration
(estimates and detector state start afresh; the counters of the report go on).

The encoder's ``effort[0]``, where the bridge puts the command it applied over the period
the sample ends (a drive's torque report), tells the core when the joint is held (zero
while our last command was not: brake, limp, probation; :mod:`mrr_ftc_nodes.core.module`):
logged, WARN "held" on ``/diagnostics``. An encoder without effort says nothing.

Measurements that stop for ``input.timeout`` put the module in the safe state (zero command,
STALE); that is logged as an ERROR while the sample publisher is still there (a stalled
bridge), as INFO once it left (the bridge drops its sample writers at the end of its run).

The node holds no control or health logic: the core steps, rejects, goes stale and reports
its status; the node moves messages and publishes.
"""
from __future__ import annotations

import sys
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from mrr_ftc_nodes import cdr, node_main, protocol, ros_params
from mrr_ftc_nodes.core import params
from mrr_ftc_nodes.core import status as st
from mrr_ftc_nodes.core.module import OK, JointModuleCore
from mrr_ftc_nodes.core.names import MODULE_NAME, MODULE_NAME_PATTERN
from mrr_ftc_nodes.core.node_config import NODE_PARAMS, NODE_SPECS, NodeSetup, build_node_setup
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.core.schema import spec
from mrr_ftc_nodes.core.timebase import NS_PER_S, ns_to_time
from mrr_ftc_nodes.diagnostics import diagnostic_array
from mrr_ftc_nodes.lean_loop import LeanGroup
from mrr_ftc_nodes.state_store import DurableWriter, read_state

HEARTBEAT_PERIOD_S = 1.0
RECORD_TOL_S = 1e-9      # a record due at t is published at the first step t_k >= t - this
# A wall-clock silence between two of our samples longer than this (0.75 of the liveliness
# lease) may have got this module reported lost (and its joint braked): the bridge's and our
# clocks of the silence differ by the DDS timers' and the scheduler's latency [s].
HELD_SILENCE_S = 0.75 * protocol.LIVELINESS_LEASE_S
# After such a silence, the samples within which a gap of missed steps is read as the
# bridge's hold: those already queued when the bridge noticed the loss (at most the stream
# depth) come first, with no step missed.
HELD_WATCH_SAMPLES = protocol.STREAM_QOS.depth + 1
# The shortest gap read as a hold [control periods]: shorter ones are message loss (5 samples
# lost in a row at 5 % loss: 3e-7), and a joint braked for so few steps was hardly moved.
HELD_MIN_PERIODS = 5
# The stale check runs every this fraction of input.timeout (at least every control period)
# and compares the wall time since the last sample: STALE within (1 + this) x the timeout.
# Not a timer reset by each sample: that costs a call per step, and in a lockstep run
# slower than real time a timer of one control period fires (and wakes the loop) between
# every two steps.
STALE_CHECK_FRACTION = 0.05
MODULE_SPEC = spec("module", "", "module name; the node runs in /mrr/<module>", read_only=True,
                   pattern=MODULE_NAME_PATTERN)
SPECS = (*params.parameter_specs(), *NODE_SPECS)     # every setting but the module name

__all__ = ["NODE_PARAMS", "JointModuleNode", "main"]


class JointModuleNode(Node):
    """One joint module: measurement in, core step, command and reports out."""

    def __init__(self, module: str, **node_kwargs):
        if not MODULE_NAME.match(module or ""):
            raise ConfigError(f"module: must match {MODULE_NAME.pattern} (a ROS name), got "
                              f"{module!r}")
        super().__init__(protocol.MODULE_NODE, namespace=protocol.namespace(module),
                         **node_kwargs)
        self.module = module
        self.resumed = False
        ros_params.declare(self, [MODULE_SPEC], describe_allowed=False,
                           defaults={"module": module})
        values = ros_params.declare(self, SPECS)
        ros_params.refuse_undeclared(self)       # a typo must not leave a default in place
        self.setup = build_node_setup(values)
        self.core = self._core_of(self.setup)
        self._config_warned = False
        self._log_warnings()
        ros_params.add_on_set_check(self, SPECS, self._check_change)
        self.add_post_set_parameters_callback(self._after_set_parameters)

        node = self.setup.node
        self.latency = node.latency            # applied by main() (node_main)
        self._state_file = node.state_file
        self._resume()
        self._durable = (DurableWriter(node.state_file or None, node.event_log or None)
                         if node.state_file or node.event_log else None)
        self._pending: dict[int, list] = {}     # stamp key -> [encoder, torque] (decoded)
        self._last_sample_wall = None
        self._held_watch = 0    # samples left in which missed steps are a hold
        self._accepting = True            # the last sample was accepted (or none came yet)
        # the flag: last value handed to the disk, last on disk (set by the writer thread),
        # last published on `fault` (see _hand_over_flag)
        self._fault_handed: bool | None = None
        self._fault_on_disk: bool | None = None
        self._fault_published: bool | None = None
        self._record_t: float | None = None      # sim time of the last residual record
        self._encoder_layout = cdr.JointStateDecoder(module, [module], 1, 1, 1)  # the bridge's
        self._torque_layout = cdr.WrenchStampedDecoder(module)
        self._command_bytes = cdr.JointStateTemplate(module, [module], n_effort=1)
        self._record_bytes = cdr.JointStateTemplate(module, protocol.RESIDUAL_FIELDS,
                                                    len(protocol.RESIDUAL_FIELDS))
        self._cmd_pub = self.create_publisher(JointState, protocol.COMMAND,
                                              protocol.COMMAND_QOS)
        self._fault_pub = self.create_publisher(Bool, protocol.FAULT, protocol.LATCHED_QOS)
        self._residual_pub = self.create_publisher(JointState, protocol.RESIDUAL,
                                                   protocol.RECORD_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, protocol.DIAGNOSTICS, 10)
        self.lean_group = LeanGroup()
        self._sample_subs = [
            self.create_subscription(msg_type, stream, self._sample_handler(slot, layout, stream),
                                     protocol.STREAM_QOS, callback_group=self.lean_group,
                                     raw=True)
            for slot, (msg_type, stream, layout) in enumerate((
                (JointState, protocol.ENCODER, self._encoder_layout),
                (WrenchStamped, protocol.TORQUE, self._torque_layout)))]
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._steady = steady
        self.create_timer(HEARTBEAT_PERIOD_S, self._heartbeat, clock=steady)
        self.create_timer(protocol.LIVELINESS_ASSERT_S, self._cmd_pub.assert_liveliness,
                          clock=steady)
        # from the per-step wait set; cancelled while no samples are expected (before the
        # first, once stale), started by the sample that ends that
        self._stale_timer = self.create_timer(self._stale_check_period(), self._check_stale,
                                              clock=steady, callback_group=self.lean_group,
                                              autostart=False)
        self._stale_watch = False        # whether the stale timer runs
        if self._state_file:
            self.create_timer(node.state_period, self._submit_state, clock=steady)
        # the writer thread's "flag on disk": announced from the per-step loop
        self._flag_on_disk = self.create_guard_condition(self._announce_flag_on_disk,
                                                         callback_group=self.lean_group)
        self.create_service(Trigger, "~/reset_fault", self._on_reset_fault)   # executor-served
        self._publish_fault()
        self.get_logger().info(f"module {module}: ready, threshold "
                               f"{self.core.detector.threshold:g} rad/s")

    # the core's report, for tests and tools
    @property
    def stale(self) -> bool:
        return self.core.stale

    @property
    def samples(self) -> int:
        return self.core.samples

    @property
    def rejected(self) -> int:
        return self.core.rejected

    def in_slack(self) -> bool:
        """Between steps: no sample waits for its partner (the lean loop's housekeeping
        goes here, after the command is out)."""
        return not self._pending

    # --- parameters -------------------------------------------------------------------
    def _stale_check_period(self) -> float:
        return max(self.core.control_period,
                   STALE_CHECK_FRACTION * self.core.config.input.timeout)

    @staticmethod
    def _core_of(setup: NodeSetup) -> JointModuleCore:
        return JointModuleCore(setup.module, setup.trajectory, setup.control_period)

    def _values(self) -> dict:
        return ros_params.current(self, [s.name for s in SPECS])

    def _check_change(self, changed: dict) -> str:
        """On-set: the complete configuration with the changes must pass every rule."""
        build_node_setup({**self._values(), **changed})
        return ""

    def _after_set_parameters(self, changed: list[Parameter]) -> None:
        self.setup = build_node_setup(self._values())
        previous, self.core = self.core, self._core_of(self.setup)
        try:        # latched until reset, not until the next parameter change
            self.core.restore(previous.snapshot())
            kept = "estimates, latched flag and detections kept"
        except ValueError as exc:
            kept = f"learned state not carried over ({exc})"
        self.core.continue_status(previous)
        self._stale_timer.timer_period_ns = int(self._stale_check_period() * 1e9)
        self.get_logger().info("parameters changed (" + ", ".join(p.name for p in changed)
                               + f"): core rebuilt, {kept}")
        self._log_warnings()
        self._publish_fault()

    def _log_warnings(self) -> None:
        for warning in self.setup.warnings:
            self.get_logger().warn(f"configuration: {warning}")
        self._config_warned = self._config_warned or bool(self.setup.warnings)

    # --- data path --------------------------------------------------------------------
    def _sample_handler(self, slot: int, layout, stream: str):
        """The raw callback of one measurement stream: decode, then pair by stamp."""
        def on_sample(data: bytes) -> None:
            try:
                msg = layout.decode(data)
            except cdr.CdrError as exc:
                self._refuse(f"{stream}: malformed message ({exc})")
                return
            self._collect(msg.sec * NS_PER_S + msg.nanosec, slot, msg)
        return on_sample

    def _refuse(self, reason: str) -> None:
        """A buffer that is no message of its type: no stamp to answer, counted and
        reported like any refused sample."""
        self.core.reject(reason)
        self.get_logger().error(f"sample rejected: {reason}", throttle_duration_sec=1.0)
        if self._accepting:
            self._accepting = False
            self._publish_diagnostics()

    def _collect(self, key: int, slot: int, msg) -> None:
        entry = self._pending.setdefault(key, [None, None])
        entry[slot] = msg
        if entry[0] is not None and entry[1] is not None:
            del self._pending[key]
            for old in [k for k in self._pending if k < key]:
                del self._pending[old]       # a partner that never came: drop it
            self._step(entry[0], entry[1])

    def _step(self, enc: cdr.JointStateData, torque: cdr.WrenchStampedData) -> None:
        sec, nanosec = enc.sec, enc.nanosec
        t = ns_to_time(sec * NS_PER_S + nanosec)     # as protocol.from_stamp reads it
        now, last_wall, last_t = time.monotonic(), self._last_sample_wall, self.core.last_time
        self._last_sample_wall = now
        if not self._stale_watch:
            self._stale_watch = True
            self._stale_timer.reset()
        if last_wall is not None and now - last_wall > HELD_SILENCE_S:
            self._held_watch = HELD_WATCH_SAMPLES
        if (self._held_watch and last_t is not None and not self.core.stale
                and t - last_t > HELD_MIN_PERIODS * self.core.control_period):
            # Steps missed after a silence of about the liveliness lease: the bridge has
            # noticed this module lost and held its joint (braked) meanwhile, whatever the
            # simulated length of the gap (a slow lockstep run covers little of it, less
            # than input.max_gap): a hand-over, not one long control period. The gap may
            # come a few samples after the silence: a module that stalled itself first
            # answers the samples queued meanwhile, and the bridge stops sending it samples
            # only once it noticed the loss.
            self.core.resync()
            self.core.gaps += 1
            self._held_watch = 0
        elif self._held_watch:
            self._held_watch -= 1
        if self.core.stale:
            t_new = t
            if self.core.last_time is not None and t_new <= self.core.last_time:
                # the simulation (or the drive) restarted its clock while we were stale
                self.core.resync()
                self.get_logger().warn(f"measurements are back with time {t_new:.3f} s "
                                       "before the last one: new time base, estimates kept")
            else:
                self.get_logger().info("measurements are back: leaving the stale state")
        if enc.names != (self.module,) or len(enc.position) != 1 or len(enc.velocity) != 1 \
                or len(enc.effort) > 1:
            out = self.core.reject(f"encoder: expected name [{self.module}] with one position, "
                                   "one velocity and at most one effort, got name "
                                   f"{list(enc.names)}")
        else:
            held = self.core.held
            out = self.core.step(t, enc.position[0], enc.velocity[0], torque.tz,
                                 enc.effort[0] if enc.effort else None)
            if self.core.held != held:
                self._log_hold(t)
        self._cmd_pub.publish(self._command_bytes.pack(sec, nanosec, effort=(out.tau_c,)))
        self._last = out                    # the last step's output, for tests and tools
        accepted = out.state == OK
        if accepted:
            self._publish_record(t, sec, nanosec, out, enc.position[0], torque.tz)
        else:
            self.get_logger().error(f"sample rejected: {out.reason}", throttle_duration_sec=1.0)
        changed_state, self._accepting = accepted != self._accepting, accepted
        if out.fault_rising:
            self.get_logger().warn(f"FAULT ({out.fault_class}) detected at t = {t:.3f} s,"
                                   f" |e| = {abs(out.residual):.4g} rad/s, threshold "
                                   f"{self.core.detector.threshold:g}: "
                                   f"{self.core.isolation.evidence}")
        if self.core.fault != self._fault_handed:
            self._hand_over_flag("fault_raised" if self.core.fault else "fault_cleared", t,
                                 out.residual)
        elif changed_state:
            self._publish_diagnostics()

    def _publish_record(self, t: float, sec: int, nanosec: int, out, q: float,
                        tau_s: float) -> None:
        """The residual record of this step, every ``record_period`` of simulated time,
        while a reader is matched (the stream is volatile: one that matches later gets
        only what follows anyway, and building a record for nobody costs a step tens of
        µs)."""
        if not self._residual_pub.get_subscription_count():
            return
        period = self.setup.node.record_period
        if period > 0.0 and self._record_t is not None and self._record_t <= t \
                and t - self._record_t < period - RECORD_TOL_S:
            return
        self._record_t = t
        values = {"residual": out.residual, "threshold": self.core.detector.residual_threshold,
                  "k_hat": out.k_hat, "q_d": out.q_d, "q": q, "tau_c": out.tau_c,
                  "tau_s": tau_s, "fault": float(out.fault)}
        self._residual_pub.publish(self._record_bytes.pack(
            sec, nanosec, [values[k] for k in protocol.RESIDUAL_FIELDS]))

    # --- robustness -------------------------------------------------------------------
    def _log_hold(self, t: float) -> None:
        if self.core.held:
            self.get_logger().warn(f"t = {t:.3f} s: the drive applies none of our commands "
                                   "(the joint is held): hand-over at every sample")
        else:
            self.get_logger().info(f"t = {t:.3f} s: the drive applies our commands again")
        self._publish_diagnostics()

    def _check_stale(self) -> None:
        """Safe state when measurements stop: zero command, diagnostics STALE."""
        if self._last_sample_wall is None or self.core.stale:
            self._stale_timer.cancel()
            self._stale_watch = False
            return
        timeout = self.core.config.input.timeout
        if time.monotonic() - self._last_sample_wall > timeout:
            self.core.mark_stale()
            self._cmd_pub.publish(protocol.command_msg(self.module,
                                                       self.get_clock().now().to_msg(), 0.0))
            if any(sub.get_publisher_count() for sub in self._sample_subs):
                self.get_logger().error(f"no measurement for {timeout:g} s while the sample "
                                        "publisher is still there: zero command (stale)")
            else:      # the bridge finished its run, or was stopped: an end, not a failure
                self.get_logger().info(f"measurements ended (no sample publisher for "
                                       f"{timeout:g} s: the run is over or the bridge "
                                       "stopped): zero command (stale)")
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
                               f"{self.core.fault}, K_hat = "
                               f"{self.core.health.k_hat:.3f}")

    def _state(self) -> dict:
        return {"module": self.module, **self.core.snapshot()}

    def _submit_state(self) -> None:
        """The periodic snapshot, written by the writer thread (no disk wait here)."""
        self._durable.submit(state=self._state())
        if self._durable.error:
            self.get_logger().error(self._durable.error, throttle_duration_sec=5.0)

    def _hand_over_flag(self, event: str, t: float | None, residual: float | None) -> None:
        """A flag change (``event``): its event line and snapshot go to the disk first, the
        flag is announced once they are there (:meth:`_announce_flag_on_disk`), so a kill
        right after the announcement keeps it; the control loop does not wait meanwhile."""
        fault = self._fault_handed = self.core.fault
        if self._durable is None:
            self._announce_flag(fault)
            return

        def on_disk():                     # in the writer thread
            self._fault_on_disk = fault
            self._flag_on_disk.trigger()

        self._durable.submit(state=self._state() if self._state_file else None,
                             event=self._event_record(event, t, residual), then=on_disk)

    def _announce_flag_on_disk(self) -> None:
        if self._fault_on_disk is not None:
            self._announce_flag(self._fault_on_disk)

    def _announce_flag(self, fault: bool) -> None:
        if fault != self._fault_published:
            self._fault_published = fault
            self._fault_pub.publish(Bool(data=fault))
            self._publish_diagnostics()

    def destroy_node(self) -> None:
        if self._durable is not None and not self._durable.close():
            self.get_logger().error("state file / event log: the last writes did not finish "
                                    "within 5 s")
        super().destroy_node()

    def _event_record(self, event: str, t: float | None, residual: float | None) -> dict:
        core = self.core
        return {
            "module": self.module, "event": event, "t": t, "wall_time": time.time(),
            "residual": residual,
            "threshold": core.detector.threshold, "k_hat": core.health.k_hat,
            "class": core.fault_class, "evidence": core.isolation.evidence,
            "k_hat_valid": not core.sensor_suspect}

    def _on_reset_fault(self, _request: Trigger.Request,
                        response: Trigger.Response) -> Trigger.Response:
        """``~/reset_fault``: acknowledge a latched fault, as the core's rule allows; an
        accepted reset is logged and saved before the cleared flag is announced."""
        was_latched = self.core.fault
        response.success, response.message = self.core.reset_fault()
        if response.success and was_latched:
            self.get_logger().warn(f"reset_fault: {response.message}")
            self._hand_over_flag("fault_reset", self.core.last_time,
                                 self.core.detector.residual)
        else:
            self.get_logger().info(f"reset_fault: {response.message}")
        return response

    # --- reports ----------------------------------------------------------------------
    def _publish_fault(self) -> None:
        """The announced flag again (heartbeat, start, parameter change); at start the flag
        of the resumed (or fresh) state, which is on disk already."""
        if self._fault_published is None:
            self._fault_published = self._fault_handed = self.core.fault
        self._fault_pub.publish(Bool(data=self._fault_published))

    def _heartbeat(self) -> None:
        self._publish_fault()
        self._publish_diagnostics()

    def statuses(self) -> list[st.Status]:
        """What the node reports on /diagnostics: the core's status and, once a configuration
        was marginal, the configuration's (WARN while it is, OK after), listed first."""
        out = [self.core.status().named(f"mrr/{self.module}", self.module)]
        if self._durable is not None and self._durable.error:
            out.append(st.Status(st.WARN, self._durable.error).named(
                f"mrr/{self.module}/state_file", self.module))
        warnings = self.setup.warnings
        if self._config_warned:
            message = "; ".join(warnings) if warnings else "within the known limits"
            out.insert(0, st.Status(st.WARN if warnings else st.OK, message).named(
                f"mrr/{self.module}/configuration", self.module))
        return out

    def _publish_diagnostics(self) -> None:
        self._diag_pub.publish(diagnostic_array(self.statuses(),
                                                self.get_clock().now().to_msg()))


def _module_from_args(context) -> str:
    """The ``module`` parameter given on the command line (needed for the namespace)."""
    probe = Node("joint_module_args", context=context, start_parameter_services=False,
                 enable_rosout=False)
    try:
        return probe.declare_parameter("module", "").value
    finally:
        probe.destroy_node()


def main(args: list[str] | None = None) -> int:
    def module() -> str:
        return _module_from_args(rclpy.get_default_context())

    return node_main.run(protocol.MODULE_NODE, lambda: JointModuleNode(module()), args,
                         fqn=lambda: f"{protocol.namespace(module())}/{protocol.MODULE_NODE}")


if __name__ == "__main__":
    sys.exit(main())
