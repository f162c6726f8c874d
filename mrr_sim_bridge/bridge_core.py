"""ROS-free stepper of the simulation bridge: the lockstep/realtime step state machine over
the shared closed loop (:mod:`mrr_sim_bridge.closed_loop`).

:class:`BridgeCore` owns the plant and drives the closed loop's pieces (step grid, event
queue, :func:`~mrr_sim_bridge.closed_loop.actuate`) from message callbacks, so it reproduces
:func:`mrr_sim_bridge.runner.run` step for step when every module answers every step. The
node (``bridge_node``) only moves messages and calls, for each control step k:

1. :meth:`BridgeCore.begin_step` -- release modules that came back, apply the scenario
   events due at ``t_k`` (``StepGrid.time``), then the queued run-time changes, read the
   sensors; returns the samples to publish (one per attached module);
   Each sample carries the module's command applied over the period it ends
   (``Sample.applied``, the encoder's ``effort[0]``): 0 while its policy holds the joint
   (brake, limp, detach pending) and through a probation, so that the module does not run
   its hand-over on across commands that were not applied
   (:class:`mrr_ftc_nodes.core.module.JointModuleCore`);
2. :meth:`BridgeCore.offer_command` for each command received -- accepted only with the stamp
   of step k (key ``round(t_k 1e9)`` = ``protocol.stamp_key(protocol.to_stamp(t_k))``), the
   right name/length and a finite effort; anything else is counted and ignored;
3. :meth:`BridgeCore.finish_step` once :attr:`BridgeCore.complete` (every live module
   answered) or :meth:`BridgeCore.expired` (lockstep ``step_timeout``; realtime: the tick):
   a live module that did not answer holds its last command (a *miss*), a module whose node
   is not live gets the detach policy (:mod:`mrr_sim_bridge.detach_policy`), then the
   commands are applied over one control period.

A module noticed live during the run is first on *probation*: its samples are published but
it is not awaited and its policy stays in force until its first well-formed command (any of
our stamps) proves that it receives them; it is released and awaited from the next step. (A
new node's reader can match the bridge's writer on the bridge side before its own side has
discovered the writer; the first samples are then repaired only at the next reliable
heartbeat, and awaiting it would stall the others by step_timeout.) Modules live before
start() are attached directly.

Which nodes are live comes from :class:`~mrr_sim_bridge.live_set.LiveSet` (in the node) as
:meth:`BridgeCore.set_live` notices; what is recorded is in :mod:`mrr_sim_bridge.bridge_records`
and :mod:`mrr_sim_bridge.bridge_summary`.

Injected message loss (the scenario's ``message_loss``, :mod:`mrr_sim_bridge.loss`): the
draws of step k are made in begin_step, for every scenario module, exactly as the offline
runner makes them. A lost encoder or torque sample is not published (:class:`Sample` says
which are) and the module is not awaited; a lost command is counted ``dropped`` and its
predecessor held. Counter ``measurements_dropped`` counts the steps a module got no pair.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

from mrr_ftc_nodes.core.names import MODES, POLICIES
from mrr_sim_bridge import bridge_summary
from mrr_sim_bridge.bridge_params import FAULT_PREFIX, PAYLOAD_RANGE
from mrr_sim_bridge.bridge_records import (
    ModuleCounters,
    Phase,
    Reconfiguration,
    ResponseTimes,
    Sample,
    StepSamples,
    Verdict,
)
from mrr_sim_bridge.closed_loop import (
    EventQueue,
    StepGrid,
    actuate,
    apply_event,
    build_plant,
)
from mrr_sim_bridge.detach_policy import DETACH_GRACE_S, DETACH_PENDING, truncated_plant
from mrr_sim_bridge.loss import LossChannel
from mrr_sim_bridge.physics import ChainPlant
from mrr_sim_bridge.physics.sensors import check_sensor_fault
from mrr_sim_bridge.report import Recorder
from mrr_sim_bridge.scenario import Scenario

SUSPECT_GRACE_S = 0.1  # a suspect (see BridgeCore.set_live) must answer within this [s]
# Step 0 waits at least this long: a bridge started next to running modules has matched
# their command writers before those have matched its reader, and a step-0 command reaches
# it only once they have (COMMAND_QOS keeps it for that), measured up to about 1 s here.
FIRST_STEP_TIMEOUT_S = 5.0


class BridgeCore:
    """The plant and the lockstep/realtime step state machine (see the module docstring).

    Parameters
    ----------
    scenario : the scenario: hardware list, rates, gravity, seed, payload and events.
    mode : 'lockstep' or 'realtime'. In realtime a late command (stamp of an earlier step,
        newer than the one held) becomes the held command; in lockstep it is dropped.
    policy : 'brake' | 'limp' | 'detach', for modules whose node is not live.
    step_timeout : lockstep wait for a live module's command [s, wall clock].
    duration : simulated seconds, 0 = scenario.duration; steps k = 0 .. round(d rate)
        as in runner.run.
    record : keep per-step samples and applied commands (:attr:`history`, :meth:`recorder`).
    plant_factory : builds the initial plant (default closed_loop.build_plant).
    detach_grace : policy 'detach': how long a lost module stays braked before it is removed,
        unless its node left the graph first (:meth:`set_gone`) [s, wall clock]; 0 = at once.
    """

    def __init__(self, scenario: Scenario, *, mode: str = "lockstep", policy: str = "brake",
                 step_timeout: float = 0.5, duration: float = 0.0, record: bool = False,
                 plant_factory: Callable[[Scenario], ChainPlant] | None = None,
                 detach_grace: float = DETACH_GRACE_S):
        if mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {mode!r}")
        if policy not in POLICIES:
            raise ValueError(f"detach_policy: must be one of {', '.join(POLICIES)}, "
                             f"got {policy!r}")
        if not (math.isfinite(step_timeout) and step_timeout > 0.0):
            raise ValueError(f"step_timeout: must be > 0 s, got {step_timeout!r}")
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f"duration: must be >= 0 s, got {duration!r}")
        if not (math.isfinite(detach_grace) and detach_grace >= 0.0):
            raise ValueError(f"detach_grace: must be >= 0 s, got {detach_grace!r}")
        self.detach_grace = float(detach_grace)
        self.gone: set[str] = set()                      # nodes known to have left the graph
        self._detach_due: dict[str, float] = {}          # detach: removed at this wall time
        self.scenario = scenario
        self.mode = mode
        self.policy = policy
        self.step_timeout = float(step_timeout)
        self.names: tuple[str, ...] = scenario.names
        self.grid = grid = StepGrid(scenario, duration)
        self.dt = grid.dt
        self.substeps = grid.substeps
        self.duration = grid.duration
        self.n_steps = grid.n_steps
        self.plant: ChainPlant | None = (plant_factory or build_plant)(scenario)
        self.plant_names: list[str] = list(self.plant.names)
        self.detached: list[str] = []
        self.k = 0
        self.t = 0.0
        self.key = 0
        self.phase = Phase.WAITING
        self.live: set[str] = set()
        self.attached: tuple[str, ...] = ()
        self.counters = {n: ModuleCounters() for n in self.names}
        self.response = {n: ResponseTimes() for n in self.names}
        self.reconfigurations: list[Reconfiguration] = []
        self.k_true = dict.fromkeys(self.names, 1.0)
        self.sensor_faults: dict[str, dict[str, float | bool]] = {}   # by events, requests
        self.payload_mass = float(scenario.payload_mass)
        self.wall_start: float | None = None
        self.wall_end: float | None = None
        self.step_wall = 0.0
        self.record = record
        self.history: dict[str, list] = {"t": [], "q": [], "qdot": [], "tau_s": [],
                                          "tau_c": [], "k_true": []}
        self._events = EventQueue(scenario.events)
        self._requests: list[tuple[str, str | None, float]] = []
        self._cmd = dict.fromkeys(self.names, 0.0)       # command held per module
        self._cmd_key = dict.fromkeys(self.names, -1)    # stamp key of the held command
        self._last_heard: dict[str, float] = {}
        self._policy_applied: dict[str, str] = {}        # module -> policy in force
        self._awaiting: set[str] = set()
        self._answered: set[str] = set()
        self.probation: set[str] = set()                # live, samples out, not awaited yet
        self._proven: set[str] = set()
        self._suspects: dict[str, list] = {}            # name -> [notice, wall_time, since]
        self._seen: dict[str, tuple[float, float]] = {}  # live before start: noticed when
        self._samples: tuple[Sample, ...] = ()
        self._loss = LossChannel(scenario.message_loss, self.names)
        self._reference = {m.hardware.name: m.trajectory for m in scenario.modules}
        self.tracking = {n: [0.0, 0.0, 0] for n in self.names}   # max |e|, sum e^2, count
        self._applied = dict.fromkeys(self.names, 0.0)  # command applied over the last period
        self._command_lost: set[str] = set()

    # ------------------------------------------------------------------ live set
    def set_live(self, name: str, live: bool, now: float | None = None,
                 wall_time: float | None = None) -> Reconfiguration | None:
        """Module ``name``'s node noticed live (True) or lost (False); returns the record
        (None if nothing changed, or the loss is only suspected).

        A loss takes effect at once for the step in progress (the module is no longer
        awaited); the policy is applied at that step's finish_step. A module noticed live
        during the run is on probation (module docstring); before start() only the live set
        changes (no record). A loss noticed while the module
        has already answered the current step (so it had nothing to write, e.g. while the
        lockstep waits for another module) may be a false alarm of the liveliness lease:
        the module is then a *suspect*, awaited at the next step as usual; it is lost (with
        this notice's times) only if it does not answer within SUSPECT_GRACE_S
        (:meth:`check_suspects`), and cleared when it answers or is noticed live."""
        if name not in self.counters:
            raise ValueError(f"module: must be one of {', '.join(self.names)}, got {name!r}")
        now = time.monotonic() if now is None else now
        wall_time = time.time() if wall_time is None else wall_time
        if live and name in self._suspects:
            del self._suspects[name]
            return None
        if live == (name in self.live):
            return None
        if self.phase is Phase.WAITING:          # not a reconfiguration yet: see start()
            if live:
                self.live.add(name)
                self._seen[name] = (now, wall_time)
            else:
                self.live.discard(name)
                self._seen.pop(name, None)
            return None
        if not live and self.phase is Phase.AWAITING and name in self._answered:
            self._suspects[name] = [now, wall_time, None]
            return None
        heard = self._last_heard.get(name)
        rec = Reconfiguration(module=name, kind="live" if live else "lost", step=self.k,
                              sim_t=self.t, wall=now, wall_time=wall_time,
                              notice_latency_s=None if heard is None else now - heard)
        self.reconfigurations.append(rec)
        if name in self.detached:
            rec.action = "none (hardware detached)"
        if live:
            self.live.add(name)
            if name not in self.detached:
                self.probation.add(name)
        else:
            self.live.discard(name)
            self.probation.discard(name)
            self._proven.discard(name)
            self._suspects.pop(name, None)
            self._awaiting.discard(name)
            if self.policy == "detach" and name in self.plant_names:   # going with it
                self._awaiting -= set(self.plant_names[self.plant_names.index(name):])
            self._cmd[name] = 0.0
            self._cmd_key[name] = -1
        return rec

    def set_gone(self, name: str, gone: bool) -> None:
        """Module ``name``'s node has left the ROS graph (True) or is in it (False): a lost
        module whose node is gone is detached without waiting for the grace."""
        (self.gone.add if gone else self.gone.discard)(name)

    @property
    def detach_pending(self) -> frozenset[str]:
        """Lost modules braked while their detach grace runs."""
        return frozenset(self._detach_due)

    @property
    def suspects(self) -> frozenset[str]:
        return frozenset(self._suspects)

    def check_suspects(self, now: float) -> list[Reconfiguration]:
        """Suspects that did not answer within SUSPECT_GRACE_S of their step: lost."""
        out = []
        for name, (noticed, wall_time, since) in list(self._suspects.items()):
            if since is not None and now - since >= SUSPECT_GRACE_S \
                    and name in self._awaiting:
                del self._suspects[name]
                rec = self.set_live(name, False, noticed, wall_time)
                if rec is not None:
                    out.append(rec)
        return out

    # ------------------------------------------------------------------ run-time changes
    def check_fault(self, module: str, value: object) -> str:
        """'' if K_tau ``value`` for ``module`` is acceptable, else the reason."""
        if module not in self.counters:
            return f"{FAULT_PREFIX}{module}: no module {module!r} in the scenario"
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0.0 <= value <= 1.0:
            return f"{FAULT_PREFIX}{module}: K_tau must be in [0, 1], got {value!r}"
        return ""

    def check_payload(self, value: object) -> str:
        lo, hi = PAYLOAD_RANGE
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not lo <= value <= hi:
            return f"payload_mass: must be in [{lo:g}, {hi:g}] kg, got {value!r}"
        return ""

    def request_fault(self, module: str, value: float) -> None:
        """K_tau of ``module`` from the next begin_step on (after that step's events)."""
        reason = self.check_fault(module, value)
        if reason:
            raise ValueError(reason)
        self._requests.append(("fault", module, float(value)))

    def check_sensor_fault(self, key: str, module: str, value: object) -> str:
        """'' if sensor fault ``key`` = ``value`` for ``module`` is acceptable, else the
        reason (naming the parameter ``<key>.<module>``)."""
        name = f"{key}.{module}"
        if module not in self.counters:
            return f"{name}: no module {module!r} in the scenario"
        try:
            check_sensor_fault(key, value, name)
        except ValueError as exc:
            return str(exc)
        return ""

    def request_sensor_fault(self, key: str, module: str, value: float | bool) -> None:
        """Sensor fault ``key`` of ``module`` from the next begin_step on (after that step's
        events), as the scenario event of that key."""
        reason = self.check_sensor_fault(key, module, value)
        if reason:
            raise ValueError(reason)
        self._requests.append((key, module, value))

    def request_payload(self, mass: float) -> None:
        """Tip payload from the next begin_step on (after that step's events)."""
        reason = self.check_payload(mass)
        if reason:
            raise ValueError(reason)
        self._requests.append(("payload", None, float(mass)))

    # ------------------------------------------------------------------ stepping
    def start(self, now: float | None = None) -> None:
        """Leave WAITING: the modules live now are attached (one 'live' record each, with the
        time they were noticed); the wall clock of the summary starts here."""
        if self.phase is Phase.WAITING:
            self.wall_start = time.monotonic() if now is None else now
            for name in self.names:
                if name in self.live:
                    seen, wall_time = self._seen[name]
                    self.reconfigurations.append(Reconfiguration(
                        name, "live", 0, 0.0, seen, wall_time, None, "attach", 0))
            self.phase = Phase.IDLE

    def begin_step(self, now: float | None = None) -> StepSamples | None:
        """Start step k (see the module docstring); None, and phase DONE, after the last."""
        if self.phase is not Phase.IDLE:
            raise RuntimeError(f"begin_step in phase {self.phase.value}")
        now = time.monotonic() if now is None else now
        if self.k >= self.n_steps:
            self.phase = Phase.DONE
            self.wall_end = now
            return None
        self.key = self.grid.key(self.k)
        t = self.t = self.grid.time(self.k)
        self.probation -= self._proven
        self._proven = set()
        self._release_returned()
        for ev in self._events.due(t):
            apply_event(ev, self)
        for kind, module, value in self._requests:
            if kind == "payload":
                self.set_payload_mass(value)
            elif kind == "fault":
                self.set_actuator_effectiveness(module, value)
            else:
                self.set_sensor_fault(module, kind, value)
        self._requests = []
        drops = self._loss.draw()                          # every step, as runner.run
        if self.plant is not None:
            sensors = self.plant.read_sensors()
            applied = self._applied
            self._samples = tuple(
                Sample(n, s.q, s.qdot, s.tau_s, not drops[n].encoder, not drops[n].torque,
                       applied[n])
                for n, s in zip(self.plant_names, sensors, strict=True))
        else:
            self._samples = ()
        for smp in self._samples:
            err = smp.q - self._reference[smp.name](t)[0]
            track = self.tracking[smp.name]
            track[0] = max(track[0], abs(err))
            track[1] += err * err
            track[2] += 1
        live = self.live
        self.attached = tuple(n for n in self.plant_names if n in live)
        unpaired = {n for n in self.attached if drops[n].measurement}
        for name in unpaired:
            self.counters[name].measurements_dropped += 1
        self._command_lost = {n for n in self.attached if drops[n].command}
        self._awaiting = set(self.attached) - self.probation - unpaired
        self._answered = set()
        for entry in self._suspects.values():
            if entry[2] is None:
                entry[2] = now                           # the grace runs from here
        self.step_wall = now
        self.phase = Phase.AWAITING
        return StepSamples(self.k, t, self.key,
                           tuple(s for s in self._samples if s.name in live))

    def samples_out(self, now: float) -> None:
        """The current step's samples went out at ``now`` (realtime: begun early, published
        at the tick): the response times and the suspects' grace run from here."""
        self.step_wall = now
        for entry in self._suspects.values():
            if entry[2] is not None:
                entry[2] = max(entry[2], now)

    def offer_command(self, name: str, key: int, names: Sequence[str],
                      effort: Sequence[float], now: float | None = None) -> Verdict:
        """A command from module ``name``'s topic: stamp key, JointState name and effort."""
        counters = self.counters.get(name)
        if counters is None:
            return Verdict.UNEXPECTED
        verdict = self._judge(name, key, names, effort)
        if verdict is Verdict.ACCEPTED and name in self._command_lost:
            verdict = Verdict.DROPPED
        counters.add(verdict)
        if verdict is not Verdict.INVALID:
            now = time.monotonic() if now is None else now
            self._last_heard[name] = now
            if verdict is Verdict.ACCEPTED:
                self.response[name].add(now - self.step_wall)
        if name in self.probation:
            if verdict in (Verdict.ACCEPTED, Verdict.LATE, Verdict.DUPLICATE,
                           Verdict.DROPPED):
                self._proven.add(name)       # it gets our samples: awaited from next step
            return verdict
        if verdict is not Verdict.INVALID:
            self._suspects.pop(name, None)               # it writes: alive
        if verdict is Verdict.ACCEPTED:
            self._cmd[name] = float(effort[0])
            self._cmd_key[name] = key
        if verdict in (Verdict.ACCEPTED, Verdict.DROPPED):
            self._answered.add(name)
            self._awaiting.discard(name)
        elif (verdict is Verdict.LATE and self.mode == "realtime"
              and key > self._cmd_key[name]):
            self._cmd[name] = float(effort[0])             # the latest information
            self._cmd_key[name] = key
        return verdict

    def _judge(self, name: str, key: int, names: Sequence[str],
               effort: Sequence[float]) -> Verdict:
        if len(names) != 1 or names[0] != name or len(effort) != 1:
            return Verdict.INVALID
        try:
            value = float(effort[0])
        except (TypeError, ValueError):
            return Verdict.INVALID
        if not math.isfinite(value):
            return Verdict.INVALID
        if name not in self.attached:
            return Verdict.UNEXPECTED
        if self.phase is not Phase.AWAITING:
            # between steps: an answer to a step already finished is late, not unexpected
            # (it is what proves a module on probation when lockstep, with nothing else to
            # await, finishes its steps at once)
            if self.phase is Phase.IDLE and key <= self.key and self.grid.on_grid(key):
                return Verdict.LATE
            return Verdict.UNEXPECTED
        if key == self.key:
            return Verdict.DUPLICATE if name in self._answered else Verdict.ACCEPTED
        if key < self.key and self.grid.on_grid(key):
            return Verdict.LATE
        return Verdict.WRONG_STAMP

    @property
    def awaiting(self) -> frozenset[str]:
        """Live attached modules that have not answered the current step yet."""
        return frozenset(self._awaiting)

    @property
    def complete(self) -> bool:
        """Every live attached module answered the current step."""
        return self.phase is Phase.AWAITING and not self._awaiting

    def expired(self, now: float) -> bool:
        """The current step has waited step_timeout (lockstep; step 0: at least
        FIRST_STEP_TIMEOUT_S)."""
        timeout = self.step_timeout if self.k else max(self.step_timeout, FIRST_STEP_TIMEOUT_S)
        return self.phase is Phase.AWAITING and now - self.step_wall >= timeout

    def finish_step(self, now: float | None = None) -> None:
        """Count misses, apply the policy to modules not live, apply commands, advance."""
        if self.phase is not Phase.AWAITING:
            raise RuntimeError(f"finish_step in phase {self.phase.value}")
        for name in self._awaiting:
            self.counters[name].missed += 1                 # it holds its last command
        self._awaiting = set()
        self._apply_policies(time.monotonic() if now is None else now)
        commands: list[float] = []
        if self.plant is not None:
            live, probation = self.live, self.probation
            commands = [self._cmd[n] if n in live and n not in probation else 0.0
                        for n in self.plant_names]
            actuate(self.plant, commands, self.substeps)
            self._applied.update(zip(self.plant_names, commands, strict=True))
        if self.record:
            self._record(commands)
        self.k += 1
        self.phase = Phase.IDLE

    def _record(self, commands: list[float]) -> None:
        h, nan = self.history, math.nan
        by_name = {s.name: s for s in self._samples}
        cmd = dict(zip(self.plant_names, commands, strict=True))
        rows = [by_name.get(n) for n in self.names]
        h["t"].append(self.t)
        h["q"].append([s.q if s else nan for s in rows])
        h["qdot"].append([s.qdot if s else nan for s in rows])
        h["tau_s"].append([s.tau_s if s else nan for s in rows])
        h["tau_c"].append([cmd.get(n, nan) for n in self.names])
        h["k_true"].append([self.k_true[n] for n in self.names])

    # ------------------------------------------------------------------ policies
    def _pending_record(self, name: str, kind: str) -> Reconfiguration | None:
        """The module's latest record if it is of ``kind`` and not acted upon yet (or only
        braked while a detach is pending)."""
        for rec in reversed(self.reconfigurations):
            if rec.module == name:
                return rec if rec.kind == kind and rec.action in ("pending", DETACH_PENDING) \
                    else None
        return None

    def _note(self, name: str, kind: str, action: str) -> None:
        rec = self._pending_record(name, "lost" if kind == "absent" else kind)
        if rec is None:
            rec = Reconfiguration(name, kind, self.k, self.t, time.monotonic(), time.time(),
                                  None)
            self.reconfigurations.append(rec)
        rec.action, rec.applied_step = action, self.k

    def _apply_policies(self, now: float) -> None:
        """Modules in the plant whose node is not live get the policy (once; 'detach': braked
        first, removed after the grace or once the node left the graph)."""
        if self.plant is None:
            return
        for i, name in enumerate(self.plant_names):
            if name in self.live and name not in self.probation:
                continue
            if self.policy == "detach":
                due = self._detach_due.get(name)
                if due is None and self.detach_grace > 0.0 and name not in self.gone:
                    self._detach_due[name] = now + self.detach_grace
                    self.plant.set_joint_locked(i, True)
                    self._policy_applied[name] = "brake"
                    self._note(name, "absent", DETACH_PENDING)
                elif due is None or now >= due or name in self.gone:
                    self._truncate(i)
                    return
                continue
            if name in self._policy_applied:
                continue
            if self.policy == "brake":
                self.plant.set_joint_locked(i, True)
            self._policy_applied[name] = self.policy
            self._note(name, "absent", self.policy)

    def _release_returned(self) -> None:
        attach = self.live - self.probation
        for name in list(self._policy_applied):
            if name in attach:
                self._detach_due.pop(name, None)
                if self._policy_applied.pop(name) == "brake":
                    self.plant.set_joint_locked(self.plant_names.index(name), False)
                self._note(name, "live", "release")
        for name in attach:                     # lost and back within one step
            rec = self._pending_record(name, "live")
            if rec is not None:
                rec.action, rec.applied_step = "attach", self.k

    def _truncate(self, index: int) -> None:
        """Remove module ``index`` and every distal module (policy 'detach')."""
        old = self.plant
        removed = self.plant_names[index:]
        for name in removed:
            action = "detach" if name == removed[0] else f"detach (distal to {removed[0]})"
            if self._pending_record(name, "lost") is not None:
                self._note(name, "lost", action)
            else:
                self._note(name, "detached" if name != removed[0] else "absent", action)
            self._policy_applied.pop(name, None)
            self._detach_due.pop(name, None)
            self._awaiting.discard(name)
        self.detached.extend(removed)
        if index == 0:
            old.close()
            self.plant, self.plant_names = None, []
            return
        new = truncated_plant(old, index, self.scenario.seed, self.sensor_faults)
        self.plant, self.plant_names = new, list(new.names)

    # ------------------------------------------------------------------ plant changes
    # closed_loop.PlantChanges, by module name: scenario events and run-time requests
    def set_actuator_effectiveness(self, module: str, value: float) -> None:
        self.k_true[module] = value
        if module in self.plant_names:
            self.plant.set_actuator_effectiveness(self.plant_names.index(module), value)

    def set_sensor_fault(self, module: str, key: str, value: float | bool) -> None:
        self.sensor_faults.setdefault(module, {})[key] = value
        if module in self.plant_names:
            self.plant.set_sensor_fault(self.plant_names.index(module), key, value)

    def set_payload_mass(self, mass: float) -> None:
        self.payload_mass = mass
        if self.plant is not None:
            self.plant.set_payload_mass(mass)

    # ------------------------------------------------------------------ outputs
    @property
    def locked(self) -> dict[str, bool]:
        """Brake state per module in the plant."""
        if self.plant is None:
            return {}
        return dict(zip(self.plant_names, self.plant.locked, strict=True))

    def wall_elapsed(self, now: float | None = None) -> float:
        """Wall time since start() (until DONE) [s]."""
        if self.wall_start is None:
            return 0.0
        end = self.wall_end if self.wall_end is not None else (
            time.monotonic() if now is None else now)
        return end - self.wall_start

    def summary(self, now: float | None = None) -> dict:
        """The end-of-run summary (:func:`mrr_sim_bridge.bridge_summary.summary`)."""
        return bridge_summary.summary(self, now)

    def recorder(self) -> Recorder:
        """The recorded run (:func:`mrr_sim_bridge.bridge_summary.recorded_run`)."""
        return bridge_summary.recorded_run(self)
