"""Which baseline a run uses: the controller that closes the loop and the detector whose
residual and flag are reported (a scenario's ``evaluation`` block)."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge.scenario import EVALUATION_CONTROLLERS, EVALUATION_DETECTORS, Scenario

CONTROLLERS = EVALUATION_CONTROLLERS
DETECTORS = EVALUATION_DETECTORS
DEFAULT_GMO_GAIN = 50.0
UNITS = {"ours": "rad/s", "paper_observer": "rad/s", "tracking_error": "rad", "gmo": "N m"}


@dataclass(frozen=True)
class Method:
    """Which controller closes the loop, which detector's residual and flag are reported."""

    controller: str = "ours"
    detector: str = "ours"
    thresholds: Mapping[str, float] | None = None   # per module, for a detector other than ours
    pid_integral_gain: float | None = None           # one K_I for all modules; None: the rule
    gmo_gain: float = DEFAULT_GMO_GAIN
    computed_torque_bandwidth: float | str | None = None  # k [1/s], "matched"; None: lambda

    def __post_init__(self):
        if self.controller not in CONTROLLERS:
            raise ConfigError(f"evaluation.controller: must be one of {', '.join(CONTROLLERS)}"
                              f", got {self.controller!r}")
        if self.detector not in DETECTORS:
            raise ConfigError(f"evaluation.detector: must be one of {', '.join(DETECTORS)}, "
                              f"got {self.detector!r}")

    @classmethod
    def of(cls, scenario: Scenario) -> Method:
        ev = dict(scenario.evaluation or {})
        return cls(controller=ev.get("controller", "ours"), detector=ev.get("detector", "ours"),
                   thresholds=ev.get("thresholds"),
                   pid_integral_gain=ev.get("pid_integral_gain"),
                   gmo_gain=float(ev.get("momentum_observer_gain", DEFAULT_GMO_GAIN)),
                   computed_torque_bandwidth=ev.get("computed_torque_bandwidth"))
