"""Residual threshold test and fault-flag policy (Section IV).

A fault is declared when ``|e| > threshold`` for ``confirm_samples`` consecutive samples
(1 = the paper's test). Flag policy, stated because the paper leaves it open:

The test is armed ``arm_delay`` after the first sample (the observer starts from the measured
velocity and needs a few 1/K_1 to settle; the controller's estimates start at nominal values).

* ``latch = True`` (default): once raised, the flag stays raised until :meth:`acknowledge`
  (a maintenance acknowledgement: ``~/reset_fault`` of the node, ``mrr reset``). The adaptive
  controller keeps the joint tracking, so a self-clearing flag would hide a degraded actuator.
  An acknowledgement is refused while the last residual is above the threshold (the fault is
  still there: the flag would rise again at once) and before any residual was evaluated since
  the (re)start (nothing is known yet); ``resets`` keeps the time of each accepted one.
* ``latch = False``: the flag clears after the residual stayed at or below the threshold for
  ``clear_after`` seconds.

``detections`` keeps the time of every rising edge; ``first_detection`` the first one.
"""
from __future__ import annotations

import math

from mrr_ftc_nodes.core.params import DetectorConfig


class FaultDetector:
    """Threshold detector with a latch/clear policy, one per module."""

    def __init__(self, config: DetectorConfig):
        self.config = config
        self.threshold = config.threshold
        self.fault = False
        self.detections: list[float] = []
        self.resets: list[float | None] = []     # times of accepted acknowledgements
        self.residual: float | None = None       # the last residual evaluated
        self._above = 0
        self._below_since: float | None = None
        self._armed_at: float | None = None
        self._last_t = -math.inf

    @property
    def armed(self) -> bool:
        return self._armed_at is not None and self._last_t >= self._armed_at

    def reset(self) -> None:
        """Acknowledge: clear the flag (it rises again if the residual is still high)."""
        self.fault = False
        self._above = 0
        self._below_since = None

    def acknowledge(self, t: float | None) -> str:
        """Clear a latched flag at time ``t`` (of the last sample), unless the rule refuses:
        '' when cleared (or nothing was latched), else the reason it was refused."""
        if not self.fault:
            return ""
        if self.residual is None:
            return ("no residual evaluated since the start yet: the fault is not known to be "
                    "gone (reset once measurements come)")
        if abs(self.residual) > self.threshold:
            return (f"the residual |e| = {abs(self.residual):.4g} rad/s is still above the "
                    f"threshold {self.threshold:g} rad/s: the fault is still there")
        self.reset()
        self.resets.append(t)
        return ""

    def rearm(self) -> None:
        """Wait ``arm_delay`` again from the next sample (after a restart of the time base)."""
        self._armed_at = None
        self._above = 0

    def state(self) -> dict:
        return {"fault": self.fault, "detections": list(self.detections),
                "resets": list(self.resets)}

    def load_state(self, state: dict) -> None:
        """Resume a latched flag and the detection history (re-armed as after a start)."""
        detections = [float(t) for t in state.get("detections", [])]
        fault = state.get("fault", False)
        if not isinstance(fault, bool):
            raise ValueError("detector state: 'fault' must be true or false")
        resets = [None if t is None else float(t) for t in state.get("resets", [])]
        self.fault = fault and self.config.latch
        self.detections = detections
        self.resets = resets

    @property
    def first_detection(self) -> float | None:
        return self.detections[0] if self.detections else None

    def update(self, t: float, residual: float) -> bool:
        """Feed one residual sample; return True on a rising edge of the flag."""
        cfg = self.config
        if self._armed_at is None:
            self._armed_at = t + cfg.arm_delay
        self._last_t = t
        self.residual = residual
        if t < self._armed_at:
            return False
        if abs(residual) > self.threshold:
            self._above += 1
            self._below_since = None
            if not self.fault and self._above >= cfg.confirm_samples:
                self.fault = True
                self.detections.append(t)
                return True
            return False
        self._above = 0
        if self.fault and not cfg.latch:
            if self._below_since is None:
                self._below_since = t
            if t - self._below_since >= cfg.clear_after:
                self.fault = False
                self._below_since = None
        return False
