"""What the bridge's stepper records and hands out: the verdict on each offered command, the
per-module counters, reconfiguration records, the samples of a step and the step phase."""
from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass, field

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


RESPONSE_BIN_S = 25e-6     # resolution of the response-time histogram [s]
RESPONSE_BINS = 400        # 0 .. 10 ms; slower answers share the last bin


@dataclass
class ResponseTimes:
    """Wall time from a step's samples going out to a module's accepted command for that
    step, as a fixed histogram: a 60 s run at 1 kHz costs no memory and the percentiles
    show the tail that makes commands late in realtime mode."""

    counts: list[int] = field(default_factory=lambda: [0] * RESPONSE_BINS)
    n: int = 0
    max_s: float = 0.0

    def add(self, seconds: float) -> None:
        if not math.isfinite(seconds) or seconds < 0.0:
            return
        self.counts[min(RESPONSE_BINS - 1, int(seconds / RESPONSE_BIN_S))] += 1
        self.n += 1
        self.max_s = max(self.max_s, seconds)

    def percentile(self, p: float) -> float | None:
        """Upper edge of the bin holding the p-th percentile [s] (None without data)."""
        if self.n == 0:
            return None
        rank, seen = p / 100.0 * self.n, 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank and c:
                return min((i + 1) * RESPONSE_BIN_S, self.max_s)
        return self.max_s

    def as_dict(self) -> dict[str, float | int | None]:
        ms = {f"p{p:g}_ms".replace(".", "_"): (None if (v := self.percentile(p)) is None
                                               else 1e3 * v)
              for p in (50, 99, 99.9)}
        return {"n": self.n, **ms, "max_ms": 1e3 * self.max_s if self.n else None}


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
    if not lost by the injected loss); ``applied``: its command applied over the period
    this sample ends (0 while held, and before the first step), the encoder's effort."""

    name: str
    q: float
    qdot: float
    tau_s: float
    encoder: bool = True
    torque: bool = True
    applied: float = 0.0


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
