"""What the bridge's stepper records and hands out: the verdict on each offered command, the
per-module counters, reconfiguration records, the samples of a step and the step phase."""
from __future__ import annotations

import enum
from dataclasses import asdict, dataclass

COUNTER_FIELDS = ("accepted", "late", "wrong_stamp", "invalid", "missed", "duplicate",
                  "unexpected", "dropped", "measurements_dropped")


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
