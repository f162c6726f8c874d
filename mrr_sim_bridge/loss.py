"""Injected message loss between the bridge and the modules: the loss test harness.

A scenario's ``message_loss`` block gives, per message kind, the probability that one message
is lost: a module's ``encoder`` or ``torque`` sample of a step, or its ``command``. Draws are
independent per step, module and kind, from a generator seeded with ``seed``, so a run with
loss is as reproducible as one without, and the offline runner and the ROS bridge lose the
same messages (both draw the three kinds for every module of the scenario, in scenario
order, once per control step, attached or not).

What a loss does, the same in both:

* encoder or torque lost: the module gets no complete measurement of step k, so it does not
  step (it pairs the two by stamp and drops an orphan when the next pair completes); its next
  step sees a period of 2 dt. The bridge does not await its command and the actuator holds
  the last command it received.
* command lost: the module stepped and believes its command was applied; the actuator holds
  the previous one. The bridge counts it (counter ``dropped``) and does not wait for it.

This models the loss of reliable-QoS messages that never arrive, without the lockstep waiting
``step_timeout`` for them, so a loss sweep runs at full speed.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

KINDS = ("encoder", "torque", "command")


@dataclass(frozen=True)
class MessageLoss:
    """Loss probability per message kind (0..1) and the seed of the draws."""

    encoder: float = 0.0
    torque: float = 0.0
    command: float = 0.0
    seed: int = 0

    @property
    def active(self) -> bool:
        return self.encoder > 0.0 or self.torque > 0.0 or self.command > 0.0


class Drops(NamedTuple):
    """What is lost of one module's messages in one step."""

    encoder: bool = False
    torque: bool = False
    command: bool = False

    @property
    def measurement(self) -> bool:
        """The module gets no complete (encoder, torque) pair this step."""
        return self.encoder or self.torque


NO_DROPS = Drops()


class LossChannel:
    """The per-step draws of a :class:`MessageLoss` for the modules ``names``."""

    def __init__(self, loss: MessageLoss, names: Sequence[str]):
        self.loss = loss
        self.names = tuple(names)
        self._p = np.array([loss.encoder, loss.torque, loss.command])
        self._rng = np.random.default_rng(loss.seed) if loss.active else None
        self._none = dict.fromkeys(self.names, NO_DROPS)

    def draw(self) -> dict[str, Drops]:
        """The drops of the next control step, per module (all False without loss)."""
        if self._rng is None:
            return self._none
        lost = self._rng.random((len(self.names), len(KINDS))) < self._p
        return {n: Drops(*map(bool, row)) for n, row in zip(self.names, lost, strict=True)}
