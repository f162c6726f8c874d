"""The campaign's matrix: the set-ups (Section V chain, Section VI module), fault cases,
the :class:`Matrix` with its :data:`FULL` and :data:`QUICK` presets, and the scenario variants
the jobs run (rate, thresholds, fault-free variants, drawn fault cases)."""
from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mrr_ftc_nodes.core.params import DetectorConfig
from mrr_sim_bridge import baselines, calibration
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.campaign import chains
from mrr_sim_bridge.scenario_files import resolve_config

DETECTORS = baselines.DETECTORS
CONTROLLERS = baselines.CONTROLLERS
DETECTOR_LABEL = {"ours": "ours (velocity observer)", "paper_observer": "paper observer "
                  "(sign, Euler)", "tracking_error": "tracking-error threshold",
                  "gmo": "GMO (centralised)"}
CONTROLLER_LABEL = {"ours": "ours (adaptive)", "pd": "PD (eq. 21, no adaptation)",
                    "pid": "PID", "computed_torque": "computed torque (centralised)"}


@dataclass(frozen=True)
class Setup:
    """One chain of the campaign and the ranges its random cases are drawn from."""

    scenario: str                       # name under config/scenarios or a path
    calibration_payloads: tuple[float, ...]
    payload_range: tuple[float, float]  # kg added in the payload variant
    offset_range: tuple[float, float]   # |final offset| of the drift variant [N m]
    onset_range: tuple[float, float]
    period: float = 2.0 * math.pi       # of the desired trajectory [s]
    build: Callable[[], dict] | None = None   # the scenario mapping, instead of a file
    controllers: tuple[str, ...] | None = None   # None: the matrix's
    sensor_offset_range: tuple[float, float] = (15.0, 40.0)   # |offset step| [N m]
    encoder_offset_range: tuple[float, float] = (0.002, 0.02)  # |encoder offset jump| [rad]
    noise_burst: float = 5.0            # std of a torque-sensor noise burst [N m]
    gains_for_rate: Callable[[float], dict] | None = None   # controller settings by rate


def _chain(n: int) -> Setup:
    return Setup(f"chain{n}", (1.0, 2.0), (0.5, 3.0), (1.0, 4.0), (3.0, 12.0), chains.PERIOD,
                 lambda: chains.chain_raw(n), ("ours",), gains_for_rate=chains.gains_for_rate)


SETUPS = {
    "sec5": Setup("paper_sec5", (1.0, 2.0), (0.5, 3.0), (1.0, 4.0), (3.0, 12.0)),
    "sec6": Setup("paper_sec6", (0.5, 1.0), (0.25, 1.5), (0.05, 0.3), (2.0, 8.0),
                  4.0 * math.pi ** 2 / 8.0, sensor_offset_range=(0.5, 2.0), noise_burst=0.5),
    **{f"chain{n}": _chain(n) for n in (2, 4, 6)},
}
TITLES = {"sec5": "Section V chain (3 modules)", "sec6": "Section VI module",
          **{f"chain{n}": f"reconfigured chain of {n} modules (never calibrated)"
             for n in (2, 4, 6)}}


def auto_shift(setup: Setup) -> float:
    """How much later a case's onset (and a fault-free run's events) come in the runs of
    ``threshold: auto``: the smallest whole number of trajectory periods that covers the
    arming delay and the commissioning window, so the fault meets the same phase of the
    motion as in the calibrated runs (a paired comparison)."""
    d = DetectorConfig()
    window = d.arm_delay + d.commissioning_time
    return setup.period * math.ceil(window / setup.period - 1e-9)

# sensor-fault rows of the campaign: (label, scenario event key, true class)
SENSOR_KINDS = {
    "torque_sensor_stuck": ("torque_sensor_stuck", "torque_sensor"),
    "torque_sensor_offset": ("torque_sensor_offset", "torque_sensor"),
    "torque_sensor_gain": ("torque_sensor_gain", "torque_sensor"),
    "torque_sensor_noise": ("torque_sensor_noise", "torque_sensor"),
    "encoder_stuck": ("encoder_stuck", "encoder"),
    "encoder_offset": ("encoder_offset", "encoder"),
}
GAIN_FACTORS = (1.25, 0.8)          # torque_sensor_gain cases: the sensor's gain times these


@dataclass(frozen=True)
class FaultCase:
    setup: str
    module: str
    severity: float
    onset: float


@dataclass(frozen=True)
class SensorCase:
    """One sensor-fault run: ``kind`` of :data:`SENSOR_KINDS` with its event ``value``."""

    setup: str
    module: str
    kind: str
    value: float | bool
    onset: float

    @property
    def true_class(self) -> str:
        return SENSOR_KINDS[self.kind][1]

    def event(self) -> dict:
        return {"t": self.onset, "module": self.module, SENSOR_KINDS[self.kind][0]: self.value}


@dataclass(frozen=True)
class Matrix:
    """The campaign's matrix; :data:`FULL` and :data:`QUICK` are the two presets."""

    setups: tuple[str, ...] = ("sec5", "sec6")
    rates: tuple[float, ...] = (1000.0, 200.0)
    controllers: tuple[str, ...] = CONTROLLERS
    severities: tuple[float, ...] = (0.8, 0.6, 0.4, 0.2)
    repeats: dict = field(default_factory=lambda: {"sec5": 3, "sec6": 5})
    after_onset: float = 8.0
    fault_free: tuple[str, ...] = ("payload", "offset_drift", "noise")
    fault_free_repeats: int = 3
    fault_free_duration: float = 30.0
    calibration_duration: float = 30.0
    calibration_seeds: int = 2
    calibration_payloads: int = 2       # how many of the set-up's calibration payloads
    margin: float = calibration.DEFAULT_MARGIN
    onset_range: tuple[float, float] | None = None   # None: the set-up's
    cases: tuple[FaultCase, ...] | None = None       # explicit fault cases instead of drawn
    seed: int = 0
    sensor_kinds: tuple[str, ...] = tuple(SENSOR_KINDS)
    # sensor-fault rows of the paper's set-ups only (the reconfigured chains: actuator faults)
    sensor_repeats: dict = field(default_factory=lambda: {"sec5": 2, "sec6": 4})
    auto: bool = True       # also run our controller with every module on threshold: auto
    envelope: bool = True   # also run it with the calibrated envelope (mrr calibrate's)


FULL = Matrix(setups=("sec5", "sec6", "chain2", "chain4", "chain6"),
              repeats={"sec5": 3, "sec6": 5, "chain2": 1, "chain4": 1, "chain6": 1})
QUICK = Matrix(setups=("sec5", "sec6", "chain4"), severities=(0.8, 0.4),
               repeats={"sec5": 1, "sec6": 1, "chain4": 1}, after_onset=5.0,
               fault_free_repeats=1, fault_free_duration=10.0, calibration_duration=8.0,
               calibration_seeds=1, calibration_payloads=1, onset_range=(2.0, 4.0),
               sensor_repeats={"sec5": 1, "sec6": 1})


def base_raw(setup: Setup) -> dict:
    """The set-up's scenario file without its faults and threshold file."""
    raw = (setup.build() if setup.build is not None
           else scenario_mod.load_raw(resolve_config(setup.scenario)))
    raw = calibration.fault_free(raw)
    raw.pop("evaluation", None)
    return raw


def with_rate(raw: dict, rate: float, duration: float,
              gains_for_rate: Callable[[float], dict] | None = None) -> dict:
    """The scenario at this control rate and duration; with ``gains_for_rate``, every
    module's controller settings chosen for the rate (:attr:`Setup.gains_for_rate`)."""
    out = copy.deepcopy(raw)
    out["control_rate"] = float(rate)
    out["duration"] = float(duration)
    if gains_for_rate is not None:
        for m in out["modules"]:
            m.setdefault("controller", {}).update(gains_for_rate(float(rate)))
    return out


def with_auto(raw: dict, shift: float) -> dict:
    """Every module on ``threshold: auto``, every event ``shift`` seconds later and the run
    as much longer."""
    out = copy.deepcopy(raw)
    for m in out["modules"]:
        m.setdefault("detector", {})["threshold"] = "auto"
    out["events"] = [{**ev, "t": round(ev["t"] + shift, 4)} for ev in out.get("events", [])]
    out["duration"] = float(out["duration"]) + shift
    return out


def with_thresholds(raw: dict, thresholds: dict[str, float]) -> dict:
    """Every module on the paper's test with its single calibrated threshold (the other
    channels of the envelope off: their defaults)."""
    out = copy.deepcopy(raw)
    for m in out["modules"]:
        m.setdefault("detector", {})["threshold"] = float(thresholds[m["name"]])
    return out


def with_envelopes(raw: dict, envelopes: dict[str, dict[str, float]]) -> dict:
    """Every module on ``method: envelope`` with its calibrated envelope settings (what
    ``mrr calibrate`` writes under ``envelopes``)."""
    out = copy.deepcopy(raw)
    for m in out["modules"]:
        m.setdefault("detector", {}).update(method="envelope", **envelopes[m["name"]])
    return out


def fault_free_variant(raw: dict, kind: str, setup: Setup, rng: np.random.Generator,
                       seed: int) -> dict:
    """One fault-free evaluation run of ``kind`` (payload / offset_drift / noise)."""
    out = copy.deepcopy(raw)
    out["seed"] = int(seed)
    duration = float(out["duration"])
    events = list(out.get("events", []))
    if kind == "payload":
        m0 = float(out.get("payload_mass", 0.0))
        added = float(rng.uniform(*setup.payload_range))
        t_on = float(rng.uniform(0.2, 0.5)) * duration
        t_off = float(rng.uniform(0.65, 0.9)) * duration
        events += [{"t": round(t_on, 3), "payload_mass": m0 + added},
                   {"t": round(t_off, 3), "payload_mass": m0}]
    elif kind == "offset_drift":
        start = float(rng.uniform(0.1, 0.3)) * duration
        ramp = float(rng.uniform(0.3, 0.5)) * duration
        for m in out["modules"]:
            mu0 = float(m.get("torque_sensor", {}).get("offset", 0.0))
            final = float(rng.uniform(*setup.offset_range)) * float(rng.choice([-1.0, 1.0]))
            steps = max(1, int(ramp / 0.05))
            events += [{"t": round(start + k * ramp / steps, 4), "module": m["name"],
                        "torque_sensor_offset": mu0 + final * k / steps, "drift": True}
                       for k in range(1, steps + 1)]
    elif kind == "noise":
        for m in out["modules"]:
            sensor = m.setdefault("torque_sensor", {})
            std = float(sensor.get("noise_std", 0.0))
            sensor["noise_std"] = 5.0 * std if std > 0.0 else 0.1
            enc = m.setdefault("encoder", {})
            cpr = int(enc.get("counts_per_rev", 1_048_576))
            if cpr:
                enc["counts_per_rev"] = max(1, cpr // 2)
    else:
        raise ValueError(f"fault-free variant: unknown kind {kind!r}")
    out["events"] = sorted(events, key=lambda e: e["t"])
    return out


def drawn_cases(matrix: Matrix, setup_key: str, raw: dict, rng: np.random.Generator
                 ) -> list[FaultCase]:
    setup = SETUPS[setup_key]
    lo, hi = matrix.onset_range or setup.onset_range
    cases = []
    for m in raw["modules"]:
        for sev in matrix.severities:
            for _ in range(matrix.repeats.get(setup_key, 1)):
                cases.append(FaultCase(setup_key, m["name"], float(sev),
                                       round(float(rng.uniform(lo, hi)), 3)))
    return cases


def drawn_sensor_cases(matrix: Matrix, setup_key: str, raw: dict, rng: np.random.Generator
                       ) -> list[SensorCase]:
    """Every module x sensor kind x ``sensor_repeats``, onsets and sizes drawn from ``rng``
    (a generator of its own, so the actuator cases stay those of before)."""
    setup = SETUPS[setup_key]
    lo, hi = matrix.onset_range or setup.onset_range
    cases = []
    for m in raw["modules"]:
        sensor = m.get("torque_sensor", {})
        for kind in matrix.sensor_kinds:
            for r in range(matrix.sensor_repeats.get(setup_key, 0)):
                sign = float(rng.choice([-1.0, 1.0]))
                if kind.endswith("_stuck"):
                    value: float | bool = True
                elif kind == "torque_sensor_offset":
                    value = float(sensor.get("offset", 0.0)) + sign * round(
                        float(rng.uniform(*setup.sensor_offset_range)), 3)
                elif kind == "torque_sensor_gain":
                    value = float(sensor.get("gain", 1.0)) * GAIN_FACTORS[r % len(GAIN_FACTORS)]
                elif kind == "torque_sensor_noise":
                    value = setup.noise_burst
                else:
                    value = sign * round(float(rng.uniform(*setup.encoder_offset_range)), 5)
                cases.append(SensorCase(setup_key, m["name"], kind, value,
                                        round(float(rng.uniform(lo, hi)), 3)))
    return cases
