"""ROS-free logic of the simulation bridge: the step state machine, live-set bookkeeping,
detach policies, per-module counters and the bridge's parameter schema.

:class:`BridgeCore` owns the plant and reproduces :func:`mrr_sim_bridge.runner.run` step for
step when every module answers every step. The node (``bridge_node``) only moves messages
and calls, for each control step k:

1. :meth:`BridgeCore.begin_step` -- release modules that came back, apply the scenario
   events due at ``t_k = stamp_time(k dt)`` (the time a module reads from the stamp) exactly
   like the runner, then the queued run-time changes,
   read the sensors; returns the samples to publish (one per attached module);
2. :meth:`BridgeCore.offer_command` for each command received -- accepted only with the stamp
   of step k (key ``round(t_k 1e9)`` = ``protocol.stamp_key(protocol.to_stamp(t_k))``), the
   right name/length and a finite effort; anything else is counted and ignored;
3. :meth:`BridgeCore.finish_step` once :attr:`BridgeCore.complete` (every live module
   answered) or :meth:`BridgeCore.expired` (lockstep ``step_timeout``; realtime: the tick):
   a live module that did not answer holds its last command (a *miss*), a module whose node
   is not live gets the detach policy, then ``plant.apply_commands`` and
   ``plant.advance(substeps)``.

A module noticed live during the run is first on *probation*: its samples are published but
it is not awaited and its policy stays in force until its first well-formed command (any of
our stamps) proves that it receives them; it is released and awaited from the next step. (A
new node's reader can match the bridge's writer on the bridge side before its own side has
discovered the writer; the first samples are then repaired only at the next reliable
heartbeat, and awaiting it would stall the others by step_timeout.) Modules live before
start() are attached directly.

:class:`LiveSet` turns liveliness events and match counts into "module live" / "module lost"
notices: a lost liveliness is reported at once (the last command writer gone: at the next
count poll); a module is reported live only once its command writer is alive *and* the
bridge's encoder and torque writers have matched a new reader since it was last lost (else
the first sample after a restart may reach only the dead reader and the step would time
out), or after ``ready_fallback_s``.

Policies for a module whose node is not live (``detach_policy``):

* ``brake``  -- ``plant.set_joint_locked(i, True)`` and zero command; released on return;
* ``limp``   -- zero command, joint free;
* ``detach`` -- the module and every link distal to it (with the tip payload they carry) are
  removed: the plant is rebuilt from the truncated hardware list, carrying over q, q_dot,
  K_tau, torque-sensor offsets and brake state of the remaining joints (their encoder
  filters restart from the true velocity, the sensor-noise generator restarts from the
  scenario seed). Removed hardware is gone for the rest of the run: a node that comes back
  is logged, not attached.

Injected message loss (the scenario's ``message_loss``, :mod:`mrr_sim_bridge.loss`): the
draws of step k are made in begin_step, for every scenario module, exactly as the offline
runner makes them. A lost encoder or torque sample is not published (:class:`Sample` says
which are) and the module is not awaited; a lost command is counted ``dropped`` and its
predecessor held. Counter ``measurements_dropped`` counts the steps a module got no pair.
"""
from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass

from mrr_ftc_nodes.core import timebase
from mrr_sim_bridge.bridge_params import FAULT_PREFIX, MODES, PAYLOAD_RANGE, POLICIES
from mrr_sim_bridge.loss import LossChannel
from mrr_sim_bridge.physics.chain import ChainPlant
from mrr_sim_bridge.scenario import Scenario

STREAMS = ("encoder", "torque")
COUNTER_FIELDS = ("accepted", "late", "wrong_stamp", "invalid", "missed", "duplicate",
                  "unexpected", "dropped", "measurements_dropped")
EVENT_TOL_S = 1e-9  # an event at t is due at the first control instant t_k >= t - EVENT_TOL_S
SUSPECT_GRACE_S = 0.1  # a suspect (see BridgeCore.set_live) must answer within this [s]
# Step 0 waits at least this long: a bridge started next to running modules has matched
# their command writers before those have matched its reader, and a step-0 command reaches
# it only once they have (COMMAND_QOS keeps it for that), measured up to about 1 s here.
FIRST_STEP_TIMEOUT_S = 5.0


# ---------------------------------------------------------------------------- records
class Verdict(enum.Enum):
    """What became of an offered command."""

    ACCEPTED = "accepted"
    LATE = "late"                # stamp of an earlier step
    WRONG_STAMP = "wrong_stamp"  # a future stamp, or one off the control grid
    INVALID = "invalid"          # wrong name/length, non-finite effort
    DUPLICATE = "duplicate"      # a second command for the current step
    UNEXPECTED = "unexpected"    # module not attached (not live, detached) or not stepping
    DROPPED = "dropped"          # well-formed, for this step, lost by the injected loss


@dataclass
class ModuleCounters:
    """Per-module command counters (``missed``: a step it did not answer in time;
    ``dropped``/``measurements_dropped``: commands/steps lost by the injected loss)."""

    accepted: int = 0
    late: int = 0
    wrong_stamp: int = 0
    invalid: int = 0
    missed: int = 0
    duplicate: int = 0
    unexpected: int = 0
    dropped: int = 0
    measurements_dropped: int = 0

    def add(self, verdict: Verdict) -> None:
        setattr(self, verdict.value, getattr(self, verdict.value) + 1)

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


@dataclass
class Reconfiguration:
    """A change of the chain: a module noticed lost/live, and what the bridge did about it.

    kind: 'lost' | 'live' (notices), 'absent' (never live when the policy first applied),
    'detached' (removed as distal to a detached module).
    """

    module: str
    kind: str
    step: int                     # step in progress when noticed
    sim_t: float                  # its simulated time [s]
    wall: float                   # time.monotonic() of the notice [s]
    wall_time: float              # time.time() of the notice [s]
    notice_latency_s: float | None  # wall time from the module's last command to the notice:
    #                                 an upper bound of the detection latency [s]
    action: str = "pending"       # brake | limp | detach | release | attach | none (...)
    applied_step: int | None = None

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Sample:
    """One module's measurement of a step, published as its encoder and torque (each only
    if not lost by the injected loss)."""

    name: str
    q: float
    qdot: float
    tau_s: float
    encoder: bool = True
    torque: bool = True


@dataclass(frozen=True)
class StepSamples:
    """What begin_step hands to the node."""

    k: int
    t: float
    key: int                       # stamp key (ns) of t
    samples: tuple[Sample, ...]    # attached modules only


class Phase(enum.Enum):
    WAITING = "waiting"    # before start()
    IDLE = "idle"          # between finish_step and begin_step
    AWAITING = "awaiting"  # samples of step k out, collecting commands
    DONE = "done"


def stamp_key_of(t: float) -> int:
    """``protocol.stamp_key(protocol.to_stamp(t))`` without ROS: nanoseconds, rounded."""
    return timebase.to_ns(t)


# ---------------------------------------------------------------------------- live set
class LiveSet:
    """Which module nodes are live, from the liveliness events of the command reader and the
    match counts of the command reader and of the encoder/torque writers (polled).

    A module's node is alive while its command topic has a matched writer that is not known
    dead: liveliness says some writer is alive, or nothing yet (FastDDS asserts a remote
    writer's AUTOMATIC liveliness at the match), or the writer lives in the bridge's own DDS
    participant (``local_writers``; FastDDS reports such a writer alive only after its first
    sample and lost 200 ms after its last, so its liveliness says nothing about the node).

    A killed node's writer and readers stay matched for the DDS participant lease (about
    20 s). So a module that comes back with a *new* command writer (more writers than when
    it was lost) is reachable once each stream has more readers than then, and is reported
    live ``settle_s`` later (time for the new reader to discover the bridge's writer, or the
    first sample may be dropped); the counts it was lost with are lowered as stale endpoints
    go. A module whose liveliness comes back with no new writer is the same node (a false
    loss: its writer went silent while the lockstep stalled): live again at once.
    """

    def __init__(self, names: Iterable[str], *, ready_fallback_s: float = 1.0,
                 settle_s: float = 0.1, streams: Sequence[str] = STREAMS):
        self.names = tuple(names)
        self.streams = tuple(streams)
        self.ready_fallback_s = float(ready_fallback_s)
        self.settle_s = float(settle_s)
        self.alive = dict.fromkeys(self.names, False)    # command writer alive
        self.ready = dict.fromkeys(self.names, False)    # reported live
        self._writers = dict.fromkeys(self.names, 0)
        self._writers_lost = dict.fromkeys(self.names, 0)
        self._local = dict.fromkeys(self.names, 0)
        self._liveliness = {n: (0, 0) for n in self.names}
        self._since = dict.fromkeys(self.names, 0.0)
        self._reachable_since: dict[str, float | None] = dict.fromkeys(self.names)
        self._readers = {n: dict.fromkeys(self.streams, 0) for n in self.names}
        self._baseline = {n: dict.fromkeys(self.streams, 0) for n in self.names}
        self._changes: list[tuple[str, bool]] = []

    def writers(self, name: str) -> int:
        """Command writers of ``name`` matched at the last on_counts."""
        return self._writers[name]

    def on_counts(self, name: str, writers: int, local_writers: int,
                  readers: dict[str, int], now: float) -> None:
        """Match counts of ``name``: command writers (``local_writers`` of them in the bridge's
        own participant) and the readers of each of the bridge's streams."""
        self._writers[name], self._local[name] = int(writers), int(local_writers)
        self._writers_lost[name] = min(self._writers_lost[name], int(writers))
        base = self._baseline[name]
        for stream in self.streams:
            self._readers[name][stream] = count = int(readers[stream])
            base[stream] = min(base[stream], count)
        self._update(name, now)

    def on_liveliness(self, name: str, alive_count: int, not_alive_count: int,
                      now: float) -> None:
        """Liveliness of ``name``'s command writers changed."""
        self._liveliness[name] = (int(alive_count), int(not_alive_count))
        self._update(name, now)

    def _update(self, name: str, now: float) -> None:
        alive_count, not_alive_count = self._liveliness[name]
        alive = self._writers[name] > 0 and (
            alive_count > 0 or not_alive_count == 0 or self._local[name] > 0)
        if alive and not self.alive[name]:
            self.alive[name] = True
            self._since[name] = now
            self._reachable_since[name] = None
            if self._writers[name] <= self._writers_lost[name]:   # the same writer is back
                self._baseline[name] = dict.fromkeys(self.streams, -1)
                self._reachable_since[name] = now - self.settle_s
        if alive and self._reachable_since[name] is None and self.reachable(name):
            self._reachable_since[name] = now
        if not alive and self.alive[name]:
            self.alive[name] = False
            self._baseline[name] = dict(self._readers[name])
            self._writers_lost[name] = self._writers[name]
            if self.ready[name]:
                self.ready[name] = False
                self._changes.append((name, False))

    def reachable(self, name: str) -> bool:
        """Each stream has more readers than when the module was last lost."""
        return all(self._readers[name][s] > self._baseline[name][s] for s in self.streams)

    def poll(self, now: float) -> list[tuple[str, bool]]:
        """Changes since the last poll, as (module, live), in the order they happened."""
        for n in self.names:
            if not self.alive[n] or self.ready[n]:
                continue
            since = self._reachable_since[n]
            if (since is not None and now - since >= self.settle_s) \
                    or now - self._since[n] >= self.ready_fallback_s:
                self.ready[n] = True
                self._changes.append((n, True))
        out, self._changes = self._changes, []
        return out

    @property
    def live(self) -> set[str]:
        return {n for n in self.names if self.ready[n]}


# ---------------------------------------------------------------------------- the core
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
    plant_factory : builds the initial plant (default runner.build_plant).
    """

    def __init__(self, scenario: Scenario, *, mode: str = "lockstep", policy: str = "brake",
                 step_timeout: float = 0.5, duration: float = 0.0, record: bool = False,
                 plant_factory: Callable[[Scenario], ChainPlant] | None = None):
        if mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {mode!r}")
        if policy not in POLICIES:
            raise ValueError(f"detach_policy: must be one of {', '.join(POLICIES)}, "
                             f"got {policy!r}")
        if not (math.isfinite(step_timeout) and step_timeout > 0.0):
            raise ValueError(f"step_timeout: must be > 0 s, got {step_timeout!r}")
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ValueError(f"duration: must be >= 0 s, got {duration!r}")
        if plant_factory is None:
            from mrr_sim_bridge.runner import build_plant as plant_factory
        self.scenario = scenario
        self.mode = mode
        self.policy = policy
        self.step_timeout = float(step_timeout)
        self.names: tuple[str, ...] = scenario.names
        self.dt = scenario.control_period
        self.substeps = scenario.substeps
        self.duration = float(duration) or scenario.duration
        self.n_steps = int(round(self.duration * scenario.control_rate)) + 1   # as runner.run
        self.plant: ChainPlant | None = plant_factory(scenario)
        self.plant_names: list[str] = list(self.plant.names)
        self.detached: list[str] = []
        self.k = 0
        self.t = 0.0
        self.key = 0
        self.phase = Phase.WAITING
        self.live: set[str] = set()
        self.attached: tuple[str, ...] = ()
        self.counters = {n: ModuleCounters() for n in self.names}
        self.reconfigurations: list[Reconfiguration] = []
        self.k_true = dict.fromkeys(self.names, 1.0)
        self.sensor_offsets: dict[str, float] = {}       # changed by events (mu, eq. 8)
        self.payload_mass = float(scenario.payload_mass)
        self.wall_start: float | None = None
        self.wall_end: float | None = None
        self.step_wall = 0.0
        self.record = record
        self.history: dict[str, list] = {"t": [], "q": [], "qdot": [], "tau_s": [],
                                          "tau_c": [], "k_true": []}
        self._pending_events = list(scenario.events)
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
        self._tracking = {n: [0.0, 0.0, 0] for n in self.names}   # max |e|, sum e^2, count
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
        self.key = stamp_key_of(self.k * self.dt)
        t = self.t = timebase.ns_to_time(self.key)         # = stamp_time(k dt), as runner.run
        self.probation -= self._proven
        self._proven = set()
        self._release_returned()
        pending = self._pending_events
        while pending and pending[0].t <= t + EVENT_TOL_S:  # as runner.run
            ev = pending.pop(0)
            if ev.payload_mass is not None:
                self._set_payload(ev.payload_mass)
            elif getattr(ev, "torque_sensor_offset", None) is not None:
                self._set_sensor_offset(ev.module, ev.torque_sensor_offset)
            else:
                self._set_fault(ev.module, ev.actuator_effectiveness)
        for kind, module, value in self._requests:
            if kind == "payload":
                self._set_payload(value)
            else:
                self._set_fault(module, value)
        self._requests = []
        drops = self._loss.draw()                          # every step, as runner.run
        if self.plant is not None:
            sensors = self.plant.read_sensors()
            self._samples = tuple(
                Sample(n, s.q, s.qdot, s.tau_s, not drops[n].encoder, not drops[n].torque)
                for n, s in zip(self.plant_names, sensors, strict=True))
        else:
            self._samples = ()
        for smp in self._samples:
            err = smp.q - self._reference[smp.name](t)[0]
            track = self._tracking[smp.name]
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
            self._last_heard[name] = time.monotonic() if now is None else now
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
        if self.phase is not Phase.AWAITING or name not in self.attached:
            return Verdict.UNEXPECTED
        if key == self.key:
            return Verdict.DUPLICATE if name in self._answered else Verdict.ACCEPTED
        if key < self.key and self._on_grid(key):
            return Verdict.LATE
        return Verdict.WRONG_STAMP

    def _on_grid(self, key: int) -> bool:
        k = round(key * 1e-9 * self.scenario.control_rate)
        return k >= 0 and stamp_key_of(k * self.dt) == key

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

    def finish_step(self) -> None:
        """Count misses, apply the policy to modules not live, apply commands, advance."""
        if self.phase is not Phase.AWAITING:
            raise RuntimeError(f"finish_step in phase {self.phase.value}")
        for name in self._awaiting:
            self.counters[name].missed += 1                 # it holds its last command
        self._awaiting = set()
        self._apply_policies()
        commands: list[float] = []
        if self.plant is not None:
            live, probation = self.live, self.probation
            commands = [self._cmd[n] if n in live and n not in probation else 0.0
                        for n in self.plant_names]
            self.plant.apply_commands(commands)
            self.plant.advance(self.substeps)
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
        """The module's latest record if it is of ``kind`` and not acted upon yet."""
        for rec in reversed(self.reconfigurations):
            if rec.module == name:
                return rec if rec.kind == kind and rec.action == "pending" else None
        return None

    def _note(self, name: str, kind: str, action: str) -> None:
        rec = self._pending_record(name, "lost" if kind == "absent" else kind)
        if rec is None:
            rec = Reconfiguration(name, kind, self.k, self.t, time.monotonic(), time.time(),
                                  None)
            self.reconfigurations.append(rec)
        rec.action, rec.applied_step = action, self.k

    def _apply_policies(self) -> None:
        """Modules in the plant whose node is not live get the policy (once)."""
        if self.plant is None:
            return
        for i, name in enumerate(self.plant_names):
            if (name in self.live and name not in self.probation) \
                    or name in self._policy_applied:
                continue
            if self.policy == "detach":
                self._truncate(i)
                return
            if self.policy == "brake":
                self.plant.set_joint_locked(i, True)
            self._policy_applied[name] = self.policy
            self._note(name, "absent", self.policy)

    def _release_returned(self) -> None:
        attach = self.live - self.probation
        for name in list(self._policy_applied):
            if name in attach:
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
            self._awaiting.discard(name)
        self.detached.extend(removed)
        if index == 0:
            old.close()
            self.plant, self.plant_names = None, []
            return
        q, v, _ = old.true_state()
        new = ChainPlant(old.hardware[:index], gravity=old.gravity, physics_dt=old.physics_dt,
                         seed=self.scenario.seed, q0=q[:index], qdot0=v[:index])
        for j, name in enumerate(new.names):
            new.set_actuator_effectiveness(j, old.actuator_effectiveness[j])
            new.set_joint_locked(j, old.locked[j])
            if name in self.sensor_offsets:
                new.set_torque_sensor_offset(j, self.sensor_offsets[name])
        new.set_payload_mass(0.0)      # the payload hung on the removed links
        old.close()
        self.plant, self.plant_names = new, list(new.names)

    # ------------------------------------------------------------------ plant changes
    def _set_fault(self, module: str, value: float) -> None:
        self.k_true[module] = value
        if module in self.plant_names:
            self.plant.set_actuator_effectiveness(self.plant_names.index(module), value)

    def _set_sensor_offset(self, module: str, offset: float) -> None:
        self.sensor_offsets[module] = offset
        if module in self.plant_names:
            self.plant.set_torque_sensor_offset(self.plant_names.index(module), offset)

    def _set_payload(self, mass: float) -> None:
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
        """Steps done, steps/s (wall), counters, reconfigurations and the tracking error
        |q - q_d| of each module in the plant (over every step, braked or not), as plain
        data."""
        wall = self.wall_elapsed(now)
        return {
            "scenario": self.scenario.name,
            "mode": self.mode,
            "detach_policy": self.policy,
            "steps": self.k,
            "steps_planned": self.n_steps,
            "sim_time_s": self.k * self.dt,
            "wall_time_s": wall,
            "steps_per_s": self.k / wall if wall > 0.0 else None,
            "live": sorted(self.live),
            "probation": sorted(self.probation),
            "plant_modules": list(self.plant_names),
            "detached": list(self.detached),
            "counters": {n: c.as_dict() for n, c in self.counters.items()},
            "miss_rate": {n: c.missed / max(1, c.accepted + c.missed)
                          for n, c in self.counters.items()},
            "reconfigurations": [r.as_dict() for r in self.reconfigurations],
            "tracking": {n: {"max_abs_rad": mx, "rms_rad": math.sqrt(ss / c) if c else None,
                             "samples": c}
                         for n, (mx, ss, c) in self._tracking.items()},
        }

    def recorder(self):
        """The recorded run as a :class:`~mrr_sim_bridge.report.Recorder`: q, q_d (from the
        scenario's trajectories), tau_c applied, tau_s, k_true; residual, fault and k_hat
        belong to the modules and are NaN here."""
        from mrr_sim_bridge.report import Recorder

        h, nan = self.history, math.nan
        rec = Recorder(self.names, len(h["t"]))
        trajectories = [m.trajectory for m in self.scenario.modules]
        for k, t in enumerate(h["t"]):
            rec.add(t, {n: (h["q"][k][i], trajectories[i](t)[0], nan, nan, h["tau_c"][k][i],
                            h["tau_s"][k][i], h["k_true"][k][i], nan)
                        for i, n in enumerate(self.names)})
        return rec
