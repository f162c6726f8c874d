"""Desired joint trajectories q_d(t) with their first two derivatives.

* ``sines``: q_d = offset + sum_k a_k sin(omega_k t + phi_k), the general form;
* ``paper_sec5``: q_d = sin t - 0.5 sin 2t (Section V, every joint);
* ``paper_sec6``: q_d = A (sin(8t/2pi) - 0.5 sin(16t/2pi)) (Section VI, A = 0.2 rad).

All are plain functions of time so that a module node restarted mid-run rejoins the same
reference. A scenario writes a trajectory as a spec ``{type: ..., terms: ...}``
(:func:`from_spec`); a module node takes it as flat parameters ``trajectory.*``, the settings
of :class:`TrajectoryConfig`; :func:`spec_parameters` and :meth:`TrajectoryConfig.spec`
convert between the two.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from mrr_ftc_nodes.core.schema import ConfigError, setting

TRAJECTORY_TYPES = ("sines", "paper_sec5", "paper_sec6")


@dataclass(frozen=True)
class SineTrajectory:
    """q_d(t) = offset + sum a sin(omega t + phase); terms are (a [rad], omega [rad/s], phase)."""

    terms: tuple[tuple[float, float, float], ...]
    offset: float = 0.0

    def __call__(self, t: float) -> tuple[float, float, float]:
        q = self.offset
        qd = 0.0
        qdd = 0.0
        for a, w, phase in self.terms:
            s = math.sin(w * t + phase)
            c = math.cos(w * t + phase)
            q += a * s
            qd += a * w * c
            qdd -= a * w * w * s
        return q, qd, qdd


def paper_sec5() -> SineTrajectory:
    """Section V: sin t - 0.5 sin 2t."""
    return SineTrajectory(((1.0, 1.0, 0.0), (-0.5, 2.0, 0.0)))


def paper_sec6(amplitude: float = 0.2) -> SineTrajectory:
    """Section VI: A (sin(8t/2pi) - 0.5 sin(16t/2pi))."""
    w = 8.0 / (2.0 * math.pi)
    return SineTrajectory(((amplitude, w, 0.0), (-0.5 * amplitude, 2.0 * w, 0.0)))


def _finite(path: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{path}: expected a finite number, got {value!r}")
    return float(value)


def _terms(path: str, raw: Sequence[Any]) -> tuple[tuple[float, float, float], ...]:
    if isinstance(raw, str) or not isinstance(raw, Sequence) or not raw:
        raise ConfigError(f"{path}: expected a non-empty list of [amplitude, omega(, phase)]")
    terms = []
    for i, term in enumerate(raw):
        if isinstance(term, str) or not isinstance(term, Sequence) or len(term) not in (2, 3):
            raise ConfigError(f"{path}[{i}]: expected [amplitude, omega] or "
                              f"[amplitude, omega, phase], got {term!r}")
        a, w, *rest = (_finite(f"{path}[{i}][{j}]", v) for j, v in enumerate(term))
        if w < 0.0:
            raise ConfigError(f"{path}[{i}][1]: omega must be >= 0 rad/s, got {w!r}")
        terms.append((a, w, rest[0] if rest else 0.0))
    return tuple(terms)


def from_spec(spec: Mapping[str, Any] | None, path: str = "trajectory") -> SineTrajectory:
    """Build a trajectory from its scenario / parameter form ``{type: ..., ...}``."""
    spec = dict(spec or {"type": "paper_sec5"})
    kind = spec.pop("type", None)
    allowed = {"sines": {"terms", "offset"}, "paper_sec5": set(), "paper_sec6": {"amplitude"}}
    if kind not in allowed:
        raise ConfigError(f"{path}.type: must be one of {', '.join(TRAJECTORY_TYPES)}, "
                          f"got {kind!r}")
    extra = sorted(set(spec) - allowed[kind])
    if extra:
        raise ConfigError(f"{path}.{extra[0]}: not a setting of type {kind} (allowed: "
                          f"{', '.join(sorted(allowed[kind])) or 'none'})")
    if kind == "paper_sec5":
        return paper_sec5()
    if kind == "paper_sec6":
        return paper_sec6(_finite(f"{path}.amplitude", spec.get("amplitude", 0.2)))
    if "terms" not in spec:
        raise ConfigError(f"{path}.terms: required for type sines")
    return SineTrajectory(_terms(f"{path}.terms", spec["terms"]),
                          _finite(f"{path}.offset", spec.get("offset", 0.0)))


@dataclass(frozen=True)
class TrajectoryConfig:
    """The trajectory as a module node's parameters ``trajectory.<setting>``."""

    type: str = setting("paper_sec5", "desired trajectory: " + ", ".join(TRAJECTORY_TYPES),
                        choices=TRAJECTORY_TYPES)
    amplitudes: tuple = setting((1.0, -0.5), "sines: amplitudes a_k [rad]")
    omegas: tuple = setting((1.0, 2.0), "sines: angular frequencies omega_k [rad/s]", ge=0.0)
    phases: tuple = setting((), "sines: phases phi_k [rad], empty = all zero")
    offset: float = setting(0.0, "sines: constant offset [rad]")
    amplitude: float = setting(0.2, "paper_sec6: amplitude A [rad]")

    def cross_check(self, path: str) -> None:
        if self.type == "sines":
            amps, omegas = self.amplitudes, self.omegas
            phases = self.phases or (0.0,) * len(amps)
            if not len(amps) == len(omegas) == len(phases):
                raise ConfigError(f"{path}.amplitudes, {path}.omegas, {path}.phases: need "
                                  f"equal lengths, got {len(amps)}, {len(omegas)}, "
                                  f"{len(phases)}")

    def spec(self) -> dict[str, Any]:
        """The scenario form of this trajectory (input of :func:`from_spec`)."""
        if self.type == "paper_sec6":
            return {"type": self.type, "amplitude": self.amplitude}
        if self.type == "sines":
            phases = self.phases or (0.0,) * len(self.amplitudes)
            return {"type": self.type, "offset": self.offset,
                    "terms": [list(t) for t in zip(self.amplitudes, self.omegas, phases,
                                                   strict=True)]}
        return {"type": self.type}

    def build(self, path: str = "trajectory") -> SineTrajectory:
        return from_spec(self.spec(), path)


def spec_parameters(spec: Mapping[str, Any]) -> dict[str, Any]:
    """A scenario trajectory spec -> the ``trajectory.*`` parameters of a module node that
    give it (the inverse of :meth:`TrajectoryConfig.spec`)."""
    kind = spec.get("type", "paper_sec5")
    if kind == "paper_sec6":
        return {"type": kind, "amplitude": float(spec.get("amplitude", 0.2))}
    if kind == "sines":
        terms = [list(t) + [0.0] * (3 - len(t)) for t in spec["terms"]]
        return {"type": kind, "amplitudes": [float(t[0]) for t in terms],
                "omegas": [float(t[1]) for t in terms], "phases": [float(t[2]) for t in terms],
                "offset": float(spec.get("offset", 0.0))}
    return {"type": kind}
