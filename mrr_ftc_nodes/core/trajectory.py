"""Desired joint trajectories q_d(t) with their first two derivatives.

* ``sines``: q_d = offset + sum_k a_k sin(omega_k t + phi_k), the general form;
* ``paper_sec5``: q_d = sin t - 0.5 sin 2t (Section V, every joint);
* ``paper_sec6``: q_d = A (sin(8t/2pi) - 0.5 sin(16t/2pi)) (Section VI, A = 0.2 rad).

All are plain functions of time so that a module node restarted mid-run rejoins the same
reference.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from mrr_ftc_nodes.core.params import ConfigError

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
