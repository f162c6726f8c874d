"""ROS 2 simulation bridge node ``/mrr/sim_bridge``: the chain physics behind the module topics.

Publishes ``/clock`` and, per attached module ``m``, ``/mrr/<m>/encoder`` (with the command
applied over the last period as its effort, 0 while the joint is held) and
``/mrr/<m>/torque`` stamped with t_k = k dt; for RViz and robot_state_publisher also
``/joint_states`` (every joint's true position, velocity and tau_J, with each ``/clock``) and
``/robot_description`` (the chain's URDF, transient local); subscribes ``/mrr/<m>/command``
(``protocol.COMMAND_QOS``, liveliness-changed events) and steps the plant of
:class:`~mrr_sim_bridge.bridge_core.BridgeCore`, which holds all the logic (lockstep /
realtime step state machine, counters, detach policies). The shell here only moves messages:

* lockstep: the command callback that completes step k finishes it and publishes step k+1
  at once; a steady-clock timer (100 Hz) starts the run, expires steps after
  ``step_timeout`` and polls the live set; a guard condition continues stepping when no
  module has to be awaited, so no callback ever blocks or loops for long;
* realtime: a steady-clock timer at control_rate * realtime_factor finishes and begins a
  step per tick.

The per-step entities (command subscriptions taken as CDR bytes, their liveliness events,
the realtime timer, the stepping guard condition) are in a
:class:`~mrr_ftc_nodes.lean_loop.LeanGroup`, served by a
:class:`~mrr_ftc_nodes.lean_loop.LeanLoop` from ``main()``; samples and /clock are published
as CDR bytes (:mod:`mrr_ftc_nodes.cdr`), ordinary messages on the wire. Parameter services
and the housekeeping timer stay with the executor.

A module is noticed lost through the liveliness of its command writer (lease
``protocol.LIVELINESS_LEASE_S``) and live once that writer is alive and the bridge's encoder
and torque writers matched its readers (:class:`~mrr_sim_bridge.bridge_core.LiveSet`).

Parameters: declared from :mod:`~mrr_sim_bridge.bridge_params` (the schema) through
:mod:`mrr_ftc_nodes.ros_params`. Run-time changes: ``fault.<module>`` (K_tau, 0..1) and
``payload_mass`` (kg), the sensor faults ``<key>.<module>`` (the scenario event keys, e.g.
``torque_sensor_stuck.m2``), e.g. through the SetParameters service of ``/mrr/sim_bridge``; applied
at the next step. Health: one status on ``/diagnostics`` (through
:mod:`mrr_ftc_nodes.diagnostics`), and one WARN status for a marginal scenario.

    python -m mrr_sim_bridge.bridge_node --ros-args -p scenario:=config/scenarios/paper_sec5.yaml
"""
from __future__ import annotations

import datetime
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from mrr_ftc_nodes import cdr, node_main, protocol, ros_params
from mrr_ftc_nodes.core import status as st
from mrr_ftc_nodes.core.latency import Pacer
from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.core.schema import build_group, unflatten
from mrr_ftc_nodes.core.timebase import NS_PER_S
from mrr_ftc_nodes.diagnostics import diagnostic_array
from mrr_ftc_nodes.lean_loop import LeanGroup
from mrr_ftc_nodes.state_store import write_state
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.bridge_core import BridgeCore
from mrr_sim_bridge.bridge_params import (
    FAULT_PREFIX,
    PARAMETERS,
    BridgeConfig,
    runtime_parameters,
    sensor_fault_of,
)
from mrr_sim_bridge.bridge_records import Phase, StepSamples
from mrr_sim_bridge.closed_loop import EVENT_TOL_S
from mrr_sim_bridge.live_set import LiveSet
from mrr_sim_bridge.physics.urdf import build_urdf, joint_name
from mrr_sim_bridge.scenario_files import resolve_config

NODE_NAME = "sim_bridge"
NAMESPACE = protocol.NAMESPACE_ROOT
CLOCK_TOPIC = "/clock"
CLOCK_QOS = QoSProfile(depth=1)
# For robot_state_publisher and RViz: the simulated truth of every joint, published with
# /clock (not every step), and the chain's URDF, latched for late subscribers.
JOINT_STATES_TOPIC = "/joint_states"
ROBOT_DESCRIPTION_TOPIC = "/robot_description"
DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
TICK_S = 0.01            # housekeeping timer: start, step_timeout, live-set polling
DIAG_PERIOD_S = 1.0
# the summary's words for a reconfiguration's action (bridge_records.Reconfiguration.action)
ACTION_TEXT = {"brake": "joint braked", "limp": "joint limp (zero torque)",
               "release": "brake released", "attach": "attached", "detach": "detached"}
BATCH_STEPS = 64         # steps one callback may take when nothing has to be awaited


def _wall_str(wall_time: float) -> str:
    return datetime.datetime.fromtimestamp(wall_time).strftime("%H:%M:%S.%f")[:-3]


class BridgeNode(Node):
    """The simulation bridge; ``core`` (BridgeCore), ``summary`` and ``done`` for tests.

    ``scenario``: a Scenario object to use instead of the ``scenario`` parameter (in-process
    use and tests); ``record``: keep the per-step history in ``core.history``.
    """

    def __init__(self, *, scenario: scenario_mod.Scenario | None = None, record: bool = False,
                 **kwargs):
        super().__init__(NODE_NAME, namespace=NAMESPACE, **kwargs)
        self.scenario, self.config = self._declare_parameters(scenario)
        cfg = self.config
        try:
            self.core = BridgeCore(self.scenario, mode=cfg.mode, policy=cfg.detach_policy,
                                   step_timeout=cfg.step_timeout, duration=cfg.duration,
                                   record=record, detach_grace=cfg.detach_grace)
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc
        # The stepping thread at SCHED_FIFO in realtime, and in lockstep with lockstep_fifo
        # (a lockstep run is CPU-bound by design: the Pacer then leaves lockstep_yield of the
        # machine to the other processes); otherwise only the DDS threads, which block, and at
        # FIFO take in the modules' commands and liveliness on time (see core/latency.py).
        self.latency = cfg.latency
        paced = cfg.mode == "lockstep" and cfg.lockstep_fifo
        self.latency_main_thread = cfg.mode == "realtime" or paced
        self.pacer = Pacer(cfg.lockstep_yield if paced else 0.0)
        self.wait_for = cfg.wait_for_modules
        self.start_timeout = cfg.start_timeout
        self.realtime_factor = cfg.realtime_factor
        self.exit_on_done = cfg.exit_on_done
        self.summary_file = cfg.summary_file
        self.clock_period = cfg.clock_period
        self._progress_mark = (0, time.monotonic())
        self._clock_t: float | None = None
        self.done = False
        self.summary: dict | None = None
        self.live_set = LiveSet(self.scenario.names)
        self._prefix: bytes | None = None
        self._local = dict.fromkeys(self.scenario.names, 0)
        self._created = time.monotonic()
        self._diag_mark = (0, self._created)
        self._steps_per_s = 0.0

        # Every QoS event handler is re-added to the wait set at each spin (measured: it was
        # the largest cost per step), so only the liveliness events are subscribed; match
        # counts are polled by the housekeeping tick.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        self._clock_pub = self.create_publisher(ClockMsg, CLOCK_TOPIC, CLOCK_QOS,
                                                event_callbacks=quiet)
        self._diag_pub = self.create_publisher(DiagnosticArray, protocol.DIAGNOSTICS, 10,
                                               event_callbacks=quiet)
        self._joints_pub = self.create_publisher(JointState, JOINT_STATES_TOPIC, 10,
                                                 event_callbacks=quiet)
        self._joints_bytes: cdr.JointStateTemplate | None = None
        self._description_pub = self.create_publisher(String, ROBOT_DESCRIPTION_TOPIC,
                                                      DESCRIPTION_QOS, event_callbacks=quiet)
        self._description_pub.publish(String(data=build_urdf(
            [m.hardware for m in self.scenario.modules], self.scenario.payload_mass,
            visual=True)))
        self.lean_group = LeanGroup()
        self._enc_pub, self._tq_pub, self._cmd_sub = {}, {}, {}
        self._enc_bytes, self._tq_bytes = {}, {}
        for m in self.scenario.names:
            self._enc_pub[m] = self.create_publisher(
                JointState, protocol.topic(m, protocol.ENCODER), protocol.STREAM_QOS,
                event_callbacks=quiet)
            self._tq_pub[m] = self.create_publisher(
                WrenchStamped, protocol.topic(m, protocol.TORQUE), protocol.STREAM_QOS,
                event_callbacks=quiet)
            self._enc_bytes[m] = cdr.JointStateTemplate(m, [m], 1, 1, 1)   # + applied
            self._tq_bytes[m] = cdr.WrenchStampedTemplate(m)
            self._cmd_sub[m] = self.create_subscription(
                JointState, protocol.topic(m, protocol.COMMAND), self._command_cb(m),
                protocol.COMMAND_QOS, callback_group=self.lean_group, raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=self._liveliness_cb(m), use_default_callbacks=False))
        ros_params.add_on_set_check(self, (*PARAMETERS, *runtime_parameters(self.scenario)),
                                    self._apply_changes)

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._kick = self.create_guard_condition(self._on_kick, self.lean_group)
        self._tick_timer = self.create_timer(TICK_S, self._on_tick, clock=steady)
        self._diag_timer = self.create_timer(DIAG_PERIOD_S, self._publish_diagnostics,
                                             clock=steady)
        if cfg.progress_period > 0.0:
            self.create_timer(cfg.progress_period, self._log_progress, clock=steady)
        self._rt_timer = None
        self._prepared: StepSamples | None = None   # realtime: next samples, for the tick
        if self.core.mode == "realtime":
            period = 1.0 / (self.scenario.control_rate * self.realtime_factor)
            self._rt_timer = self.create_timer(period, self._on_realtime_tick, clock=steady,
                                               autostart=False, callback_group=self.lean_group)
        self.get_logger().info(
            f"scenario '{self.scenario.name}': {len(self.scenario.names)} modules "
            f"({', '.join(self.scenario.names)}), {self.scenario.control_rate:g} Hz control, "
            f"{self.scenario.physics_rate:g} Hz physics, {self.core.n_steps} steps, mode "
            f"{self.core.mode}, detach_policy {self.core.policy}; waiting for "
            f"{', '.join(self.wait_for)}")
        for warning in self.scenario.warnings:
            self.get_logger().warn(f"scenario: {warning}")

    def destroy_node(self) -> None:
        core = getattr(self, "core", None)
        if core is not None and core.plant is not None:
            core.plant.close()
        super().destroy_node()

    # ------------------------------------------------------------------ parameters
    def _declare_parameters(self, scenario) -> tuple[scenario_mod.Scenario, BridgeConfig]:
        """Declare every parameter from the schema and read back the config; the scenario
        (given, or loaded from the parameter) names the runtime parameters and gives the
        default of wait_for_modules."""
        wait = "wait_for_modules"
        values = ros_params.declare(self, [s for s in PARAMETERS if s.name != wait],
                                    describe_allowed=False)
        if scenario is None and not values["scenario"]:
            raise ConfigError("scenario: parameter required (path of a scenario YAML or a name "
                              "under config/scenarios), e.g. --ros-args -p scenario:=paper_sec5")
        if scenario is None:         # a path, or a name under config/scenarios as mrr bridge
            scenario = scenario_mod.load(resolve_config(values["scenario"]))
        ros_params.declare(self, runtime_parameters(scenario), describe_allowed=False)
        values |= ros_params.declare(self, [s for s in PARAMETERS if s.name == wait],
                                     describe_allowed=False, defaults={wait: scenario.names})
        ros_params.refuse_undeclared(self)
        config = build_group(BridgeConfig, unflatten(values), "")
        config.check_modules(scenario.names)
        return scenario, config

    def _apply_changes(self, changed: dict) -> str:
        """On-set, after the schema check: the core's own checks, then every change at once
        (applied at the next step)."""
        core = self.core
        actions = []
        for name, value in changed.items():
            reason = ""
            if name.startswith(FAULT_PREFIX):
                module = name[len(FAULT_PREFIX):]
                reason = core.check_fault(module, value)
                actions.append(lambda m=module, v=value: core.request_fault(m, v))
            elif name == "payload_mass":
                reason = core.check_payload(value)
                actions.append(lambda v=value: core.request_payload(v))
            elif sensor_fault_of(name):
                key, module = sensor_fault_of(name)
                reason = core.check_sensor_fault(key, module, value)
                actions.append(lambda k=key, m=module, v=value:
                               core.request_sensor_fault(k, m, v))
            elif name == "step_timeout":
                actions.append(lambda v=value: setattr(core, "step_timeout", v))
            if reason:
                return reason
        for action in actions:
            action()
        for name, value in changed.items():
            if name.startswith(FAULT_PREFIX) or name == "payload_mass" \
                    or sensor_fault_of(name):
                self.get_logger().info(f"{name} := {value} from step {core.k + 1} "
                                       f"(t_sim {core.t + core.dt:.3f} s)")
        return ""

    # ------------------------------------------------------------------ callbacks
    def _liveliness_cb(self, module: str):
        def cb(info) -> None:
            now = time.monotonic()
            self._poll_counts_of(module, now)   # a new writer is counted before it is judged
            self.live_set.on_liveliness(module, info.alive_count, info.not_alive_count, now)
            self._poll_live(now)
        return cb

    def _poll_counts(self, now: float) -> None:
        """Match counts of every module's command reader and stream writers -> live set."""
        for m in self.scenario.names:
            self._poll_counts_of(m, now)

    def _poll_counts_of(self, m: str, now: float) -> None:
        if self.done:                       # the sample writers are gone
            return
        writers = self._cmd_sub[m].get_publisher_count()
        if writers != self.live_set.writers(m):
            prefix = self._participant_prefix()
            topic = protocol.topic(m, protocol.COMMAND)
            self._local[m] = sum(1 for i in self.get_publishers_info_by_topic(topic)
                                 if bytes(i.endpoint_gid)[:12] == prefix)
        self.live_set.on_counts(m, writers, self._local[m],
                                {"encoder": self._enc_pub[m].get_subscription_count(),
                                 "torque": self._tq_pub[m].get_subscription_count()}, now)

    def _participant_prefix(self) -> bytes:
        """GUID prefix (12 bytes) of this node's DDS participant, from its own writer."""
        if self._prefix is None:
            topic = protocol.topic(self.scenario.names[0], protocol.ENCODER)
            for i in self.get_publishers_info_by_topic(topic):
                if i.node_name == NODE_NAME and i.node_namespace == NAMESPACE:
                    self._prefix = bytes(i.endpoint_gid)[:12]
        return self._prefix or b""

    def _command_cb(self, module: str):
        core = self.core
        layout = cdr.JointStateDecoder(module, [module], n_effort=1)

        def cb(data: bytes) -> None:
            try:
                cmd = layout.decode(data)
            except cdr.CdrError:
                core.offer_command(module, -1, (), (), time.monotonic())   # counted invalid
                return
            core.offer_command(module, cmd.sec * NS_PER_S + cmd.nanosec, cmd.names,
                               cmd.effort, time.monotonic())
            if core.complete:
                if core.mode == "lockstep":
                    self._advance()
                elif self._prepared is None and not self.done:
                    self._prepare()
        return cb

    def _poll_live(self, now: float) -> None:
        core, log = self.core, self.get_logger()
        records = []
        for module, live in self.live_set.poll(now):
            if self.done:          # the modules going away after the run: not a change
                continue
            if core.phase is Phase.WAITING:
                core.set_live(module, live, now, time.time())
                log.info(f"module {module} {'live' if live else 'gone again'} (waiting)")
                continue
            rec = core.set_live(module, live, now, time.time())
            if rec is None and not live and module in core.suspects:
                log.info(f"module {module}: liveliness lost after it answered step {core.k}; "
                         "lost unless it answers the next step", throttle_duration_sec=1.0)
            if rec is not None:
                records.append(rec)
        records += core.check_suspects(now)
        for rec in records:
            module, live = rec.module, rec.kind == "live"
            when = (f"t_sim {rec.sim_t:.3f} s (step {rec.step}), wall {_wall_str(rec.wall_time)}")
            if live:
                log.info(f"module {module} live at {when}; attached once it answers a sample"
                         + (" -- not attached: its hardware was detached"
                            if module in core.detached else ""))
            else:
                silent = ("" if rec.notice_latency_s is None
                          else f", {1e3 * rec.notice_latency_s:.0f} ms after its last command")
                log.warn(f"module {module} lost at {when}{silent}; detach_policy "
                         f"{core.policy}")
        if core.mode == "lockstep" and core.complete:
            self._advance()

    def _on_tick(self) -> None:
        now = time.monotonic()
        self._poll_counts(now)
        self._poll_live(now)
        core = self.core
        if core.detach_pending:               # their nodes still in the graph?
            present = {ns for name, ns in self.get_node_names_and_namespaces()
                       if name == protocol.MODULE_NODE}
            for module in core.detach_pending:
                core.set_gone(module, protocol.namespace(module) not in present)
        if core.phase is Phase.WAITING:
            missing = [m for m in self.wait_for if m not in core.live]
            waited = now - self._created
            if not missing or (self.start_timeout > 0.0 and waited >= self.start_timeout):
                if missing:
                    self.get_logger().warn(
                        f"start_timeout ({self.start_timeout:g} s): starting without "
                        f"{', '.join(missing)} (detach_policy {core.policy})")
                self._start(now)
            else:
                self.get_logger().info(f"waiting for {', '.join(missing)}",
                                       throttle_duration_sec=5.0)
        elif core.mode == "lockstep" and core.phase is Phase.AWAITING and core.expired(now):
            self.get_logger().warn(
                f"step {core.k} (t_sim {core.t:.3f} s): no command from "
                f"{', '.join(sorted(core.awaiting))} within {core.step_timeout:g} s; holding "
                "the last command", throttle_duration_sec=1.0)
            self._advance(force=True)

    def _start(self, now: float) -> None:
        core = self.core
        core.start(now)
        self.get_logger().info(f"starting with live modules {', '.join(sorted(core.live))}")
        if self._rt_timer is not None:
            self._begin()
            self._rt_timer.reset()
        else:
            self._advance_from_idle()

    # ------------------------------------------------------------------ stepping
    def in_slack(self) -> bool:
        """Whether a housekeeping now delays no deadline (see LeanLoop): always in
        lockstep (only throughput counts); in realtime once the next step is prepared, or
        while not stepping."""
        if self.core.mode == "lockstep":
            return True
        return self._prepared is not None or self.core.phase is not Phase.AWAITING

    def _begin(self) -> StepSamples | None:
        """begin_step and publish its samples and /clock; None when the run is over."""
        step = self.core.begin_step(time.monotonic())
        if step is None:
            self._on_done()
            return None
        self._publish_samples(step)
        return step

    def _publish_samples(self, step: StepSamples) -> None:
        """The step's samples first (the modules wait for them), then /clock when due."""
        t = step.t
        sec, nanosec = divmod(step.key, NS_PER_S)
        for s in step.samples:
            if s.encoder:
                self._enc_pub[s.name].publish(self._enc_bytes[s.name].pack(
                    sec, nanosec, (s.q,), (s.qdot,), (s.applied,)))
            if s.torque:
                self._tq_pub[s.name].publish(self._tq_bytes[s.name].pack(sec, nanosec,
                                                                         tz=s.tau_s))
        if self._clock_t is None or t < self._clock_t \
                or t - self._clock_t >= self.clock_period - EVENT_TOL_S:
            self._clock_pub.publish(cdr.encode_clock(sec, nanosec))
            self._clock_t = t
            self._publish_joint_states(sec, nanosec)

    def _prepare(self) -> None:
        """Realtime, every command of the step in before the tick: integrate the step and
        read the next samples now, in the slack, so that the tick only publishes them (the
        physics is off the modules' deadline). The same computation as at the tick: the
        commands are those of this step either way."""
        core = self.core
        core.finish_step()
        tick = time.monotonic() + max(0, self._rt_timer.time_until_next_call() or 0) * 1e-9
        step = core.begin_step(tick)
        if step is None:
            self._on_done()
        else:
            self._prepared = step

    def _publish_joint_states(self, sec: int, nanosec: int) -> None:
        """/joint_states: position, velocity and joint torque tau_J of every joint still in
        the plant (URDF joint names), the truth rather than the sensors."""
        plant = self.core.plant
        if plant is None:
            return
        q, qdot, tau_j = plant.true_state()
        layout = self._joints_bytes
        if layout is None or len(layout.names) != len(q):     # a new plant after a detach
            n = len(q)
            layout = self._joints_bytes = cdr.JointStateTemplate(
                "", [joint_name(k) for k in range(n)], n, n, n)
        self._joints_pub.publish(layout.pack(sec, nanosec, q, qdot, tau_j))

    def _advance(self, force: bool = False) -> None:
        """Lockstep: finish the current step if complete (or forced by the timeout) and begin
        the next; continue (a bounded number of steps) while steps complete at once."""
        core = self.core
        if core.mode != "lockstep" or core.phase is not Phase.AWAITING:
            return
        if not (core.complete or force):
            return
        core.finish_step()
        self._advance_from_idle()

    def _advance_from_idle(self) -> None:
        core = self.core
        self.pacer.pace()        # every module has answered: a pause here delays nobody
        for _ in range(BATCH_STEPS):
            if self._begin() is None or not core.complete:
                return
            core.finish_step()                  # nothing to await (no live module)
        self._kick.trigger()                    # continue from the executor, later

    def _on_kick(self) -> None:
        if self.core.phase is Phase.IDLE:
            self._advance_from_idle()

    def _on_realtime_tick(self) -> None:
        core = self.core
        if self._prepared is not None:
            step, self._prepared = self._prepared, None
            core.samples_out(time.monotonic())
            self._publish_samples(step)
            return
        if core.phase is Phase.AWAITING:
            core.finish_step()                  # who did not answer holds: a miss
        if core.phase is Phase.IDLE:
            self._begin()

    def _log_progress(self) -> None:
        """One line every progress_period while stepping: a sign of life between events."""
        core, now = self.core, time.monotonic()
        k0, w0 = self._progress_mark
        self._progress_mark = (core.k, now)
        if core.phase is Phase.WAITING or self.done:
            return
        rate = (core.k - k0) / (now - w0) if now > w0 else 0.0
        self.get_logger().info(
            f"t_sim {core.t:.3f} of {core.n_steps * core.dt:.3f} s, {rate:.0f} steps/s, live "
            f"{', '.join(sorted(core.live)) or 'none'}")

    def _on_done(self) -> None:
        if self.done:
            return
        self.done = True
        if self._rt_timer is not None:
            self._rt_timer.cancel()
        # no more samples: the modules' readers see their writer leave, and take the end of
        # their measurements for the end of the run rather than a stalled bridge
        for pub in (*self._enc_pub.values(), *self._tq_pub.values()):
            self.destroy_publisher(pub)
        self._enc_pub.clear()
        self._tq_pub.clear()
        self.summary = self.core.summary()
        self._log_summary(self.summary)
        if self.summary_file:
            try:
                write_state(self.summary_file, self.summary)
            except OSError as exc:
                self.get_logger().error(f"summary_file: cannot write {self.summary_file} "
                                        f"({exc})")
        self._publish_diagnostics()

    def _log_summary(self, s: dict) -> None:
        lines = [f"done: {s['steps']} steps ({s['sim_time_s']:.3f} s simulated) in "
                 f"{s['wall_time_s']:.2f} s wall = {s['steps_per_s'] or 0.0:.0f} steps/s, "
                 f"mode {s['mode']}, detach_policy {s['detach_policy']}; "
                 + ("exiting (exit_on_done)" if self.exit_on_done else
                    "staying up with the stepping stopped (exit_on_done false): Ctrl-C ends")]
        for m, c in s["counters"].items():
            lines.append(f"  {m}: " + ", ".join(f"{k} {v}" for k, v in c.items()))
        for r in s["reconfigurations"]:
            latency = r["notice_latency_s"]
            if latency is None:
                silent = ""
            elif r["kind"] == "live":          # back: how long it had been silent
                silent = f", back after {1e3 * latency:.0f} ms without a command"
            else:
                silent = f", noticed {1e3 * latency:.0f} ms after its last command"
            action = ACTION_TEXT.get(r["action"], r["action"])
            lines.append(f"  {r['module']} {r['kind']} at t_sim {r['sim_t']:.3f} s "
                         f"(wall {_wall_str(r['wall_time'])}){silent}: {action}")
        self.get_logger().info("\n".join(lines))

    # ------------------------------------------------------------------ diagnostics
    def _foreign_publishers(self) -> list[str]:
        """Our sample topics with a publisher other than us: another bridge on this
        ROS_DOMAIN_ID, which breaks the lockstep silently, so it is reported."""
        return [topic for topic in (protocol.topic(m, protocol.ENCODER)
                                    for m in self.scenario.names)
                if self.count_publishers(topic) > 1]

    def _publish_diagnostics(self) -> None:
        core = self.core
        foreign = self._foreign_publishers()
        if foreign:
            self.get_logger().error(f"another publisher on {', '.join(foreign)}: is another "
                                    "sim_bridge running on this ROS_DOMAIN_ID?",
                                    throttle_duration_sec=10.0)
        now = time.monotonic()
        k0, w0 = self._diag_mark
        if now > w0 and core.phase is not Phase.WAITING:
            self._steps_per_s = (core.k - k0) / (now - w0)
        self._diag_mark = (core.k, now)
        self._diag_pub.publish(diagnostic_array(self.statuses(foreign),
                                                self.get_clock().now().to_msg()))

    def statuses(self, foreign: list[str]) -> list[st.Status]:
        """The bridge's status (and its scenario's warnings, if any) for /diagnostics."""
        core = self.core
        missing = [m for m in core.plant_names if m not in core.live]
        counters = {m: c.as_dict() for m, c in core.counters.items()}
        level = st.OK
        message = core.phase.value
        if missing or core.detached:
            level = st.WARN
            message += f"; not live: {', '.join(missing + core.detached)}"
        if foreign:
            level = st.ERROR
            message += f"; another publisher on {', '.join(foreign)}"
        values = {"step": core.k, "sim_time_s": f"{core.t:.6f}",
                  "steps_per_s": f"{self._steps_per_s:.1f}",
                  "mode": core.mode, "detach_policy": core.policy,
                  "live": ",".join(sorted(core.live)),
                  "attached": ",".join(core.attached),
                  "probation": ",".join(sorted(core.probation)),
                  "locked": ",".join(m for m, v in core.locked.items() if v),
                  "detached": ",".join(core.detached),
                  "reconfigurations": len(core.reconfigurations),
                  "payload_mass_kg": core.payload_mass}
        values |= {f"{m}.k_tau": core.k_true[m] for m in core.names}
        values |= {f"{m}.{k}": v for m, c in counters.items() for k, v in c.items()}
        hardware_id = f"sim:{self.scenario.name}"
        out = [st.Status(level, message, values).named(NODE_NAME, hardware_id)]
        if self.scenario.warnings:
            out.insert(0, st.Status(st.WARN, "; ".join(self.scenario.warnings)).named(
                f"{NODE_NAME}/scenario", hardware_id))
        return out


def main(args=None) -> int:
    """``python -m mrr_sim_bridge.bridge_node --ros-args -p scenario:=FILE``."""
    return node_main.run(NODE_NAME, BridgeNode, args, fqn=lambda: f"{NAMESPACE}/{NODE_NAME}",
                         done=lambda node: node.done and node.exit_on_done)


if __name__ == "__main__":
    sys.exit(main())
