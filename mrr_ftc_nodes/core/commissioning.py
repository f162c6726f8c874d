r"""Self-commissioning of the fault test: a module learns its own thresholds from its own
signals (``detector.threshold: auto``).

What is learned, for each channel :math:`x` (the observer residual :math:`e` of eq. 34 and
the tracking error :math:`q_e = q - q_d` of eq. 20), is an envelope in the stick indicator
:math:`z \in [0, 1]` of :mod:`mrr_ftc_nodes.core.detector`:

.. math::

    \varepsilon_x(z) = c_0 + c_1 z,\qquad
    c_0 = m \max_{z_k \le z_{cut}} |x_k|,\qquad
    c_1 = \min\{c : c_0 + c z \ge m(z_k) |x_k|\ \text{for every stuck sample } k\},\qquad
    m(z) = m + (m_s - m)\frac{z - z_{cut}}{1 - z_{cut}}

over the commissioning samples, with the margins :math:`m` (``commissioning_margin`` for the
residual, ``commissioning_tracking_margin`` for the tracking error) and :math:`m_s`
(``commissioning_stick_margin``): every sample seen while commissioning lies at or below
:math:`\varepsilon_x(z)/m`, a stuck one at or below :math:`\varepsilon_x(z)/m_s`, one
between (the joint slowing down or breaking away) at or below :math:`\varepsilon_x(z)/m(z)`.
The margin grows with :math:`z` because the larger spread belongs to the stick: with
:math:`m_s` at every :math:`z > z_{cut}`, a sample just past the cut that was nearly as large
as the moving maximum asked for a steep line (:math:`(m_s a - c_0)/z_{cut}`, twenty times
its excess), and a Section V distal module's envelope at :math:`z = 1` stood an order of
magnitude above its moving level: a fault that shows only at the reversals had to reach it.
The tracking error's margin is the larger one: a full campaign with 1.6 for every channel
gave one false alarm, a base module's tracking error 3 s after a payload step that
commissioning had not seen, and none from the residual or the K_tau channel.
The stick margin is larger because the residual while stuck depends on how far the command
swings while the joint is held, which differs from one stick to the next. The fault-free
residual away from stick is dominated by the friction-model mismatch and noise, near stick
by stiction holding the joint while the nominal model of eq. (35) has no friction at
:math:`\dot q = 0`; the two terms take both from the module's own data.

:math:`c_1` may be negative: the tightest line over what was seen. The observer residual
grows while the joint is held (a rising line), but the tracking error of a well-tuned joint
is *smaller* while it is stuck at a reversal than while it moves (the desired trajectory is
flat there); a line that could only rise kept the moving level :math:`c_0` at a reversal, and
a fault that landed while the joint stayed stuck was seen only once the tracking error
reached it. The line falls only toward a stick level that was seen: it needs samples in the
top bin (:math:`z \ge 0.95`, the joint held); without them :math:`c_1` is clamped at 0, and
with no stuck sample at all it is 0. Nor does it fall below :math:`c_0/m_s`: how small the
error of a stick is depends on where the joint stuck against the reversal of the desired
trajectory, which differs from one reversal to the next more than the margin covers, and a
commissioning window holds only a few reversals. (Seen without that floor: a Section VI run
with five times the sensor noise learned a stuck level of 0.04 mrad against 0.32 mrad moving,
and a stick 30 s later read 0.14 mrad, a false alarm.)

The third channel is the K_tau estimate of :mod:`mrr_ftc_nodes.core.health`: its threshold is
:math:`K_{thr} = \min(\min(1, K_{low}) - \Delta_K,\ 1 - m(1 - K_{low}))`,
:math:`K_{low} = \min_k \hat K_{\tau,k}` over the second half of the window (the estimate's
start transient excluded), :math:`\Delta_K` ``commissioning_k_step``. The step is taken below
the lowest healthy estimate, not below 1: the estimate of a healthy distal module reads a few
percent low, the rotor coupling of eq. (7) (:math:`I_m \sum_{j<i} \ddot q_j`) that it cannot
see and that its fit absorbs, and that bias changes when the neighbours' motion changes: a
Section V base braked to rest (a lost module) moved both distal estimates by about their own
bias, and with the step taken below 1 both were flagged (README, Limits;
``test/unit/test_bridge_core.py``). It moves with payload and sensor drift too, by less.

**Calibrated settings** (``mrr calibrate``, ``mrr_sim_bridge/calibration.py``) are the same
residual and tracking-error fits over fault-free offline runs of the assembly (several
seeds, sensor noise and payload steps, each far longer than a commissioning window), the
residual envelope capped at the paper's calibrated single threshold
(``threshold_ceiling``, :attr:`Envelope.ceiling`: margin x the largest residual of those
runs, stick included), so that the envelope test flags whatever that threshold flags. A
self-commissioned module has no ceiling: its window holds only a few reversals, which say
less about the next one than runs of the whole trajectory do.

Constants: :math:`z_{cut} = 0.05` (``Z_CUT``: samples with a stick indicator below it count
as "moving"); the samples with :math:`z > z_{cut}` are kept as the largest :math:`|x|` per
bin of :math:`z` (``BINS`` bins, so memory stays bounded); a bin's largest :math:`|x|` is
covered over the whole bin (at its lower edge by a rising line, at its upper edge by a falling
one), so the envelope can only come out higher than the samples ask. ``FLOOR`` keeps a
learned threshold positive on a signal that was exactly zero.

The window is ``commissioning_time`` seconds of motion (armed samples with
:math:`|\dot q| \ge` ``motion_speed``), at most 10 s; :meth:`EnvelopeLearner.add` returns
True once it is complete.
"""
from __future__ import annotations

import math
from typing import NamedTuple

Z_CUT = 0.05
BINS = 19
FLOOR = 1e-9


class Envelope(NamedTuple):
    """Thresholds of one channel: ``c0 + c1 z``, never above ``ceiling``."""

    c0: float
    c1: float
    ceiling: float = math.inf

    def at(self, z: float) -> float:
        line = self.c0 + self.c1 * z
        return line if line < self.ceiling else self.ceiling


class ChannelFit:
    """Largest |x| away from stick and per stick-indicator bin, for one channel."""

    def __init__(self):
        self.moving = 0.0
        self.stick = [0.0] * BINS

    def add(self, x: float, z: float) -> None:
        a = abs(x)
        if z <= Z_CUT:
            if a > self.moving:
                self.moving = a
            return
        i = min(BINS - 1, int((z - Z_CUT) / (1.0 - Z_CUT) * BINS))
        if a > self.stick[i]:
            self.stick[i] = a

    def merged(self, other: ChannelFit) -> ChannelFit:
        """The fit of both sample sets: the larger value away from stick and per bin."""
        fit = ChannelFit()
        fit.moving = max(self.moving, other.moving)
        fit.stick = [max(a, b) for a, b in zip(self.stick, other.stick, strict=True)]
        return fit

    def envelope(self, margin: float, stick_margin: float) -> Envelope:
        c0 = max(FLOOR, margin * self.moving)
        width = (1.0 - Z_CUT) / BINS
        c1 = None
        for i, a in enumerate(self.stick):
            if a <= 0.0:
                continue            # never seen: no constraint
            z_low = Z_CUT + i * width
            # the bin's largest |x| covered over the whole bin: at its lower edge for a
            # rising line, at its upper edge for a falling one; with the margin of its
            # upper edge, the larger one where the margin rises toward the stick's
            need = (margin + (stick_margin - margin) * (i + 1) / BINS) * a - c0
            slope = max(need / z_low, need / (z_low + width))
            c1 = slope if c1 is None else max(c1, slope)
        if c1 is None or (c1 < 0.0 and self.stick[-1] <= 0.0):
            c1 = 0.0                # falling only toward a stick level seen (top bin)
        elif c1 < 0.0:              # and at most to c0 / stick_margin
            c1 = max(c1, c0 / stick_margin - c0)
        return Envelope(c0, c1)


class EnvelopeLearner:
    """The commissioning window of one module: residual and tracking-error envelopes."""

    def __init__(self, duration: float, margin: float, stick_margin: float, k_step: float,
                 motion_speed: float, tracking_margin: float | None = None):
        self.duration = duration
        self.margin = margin
        self.tracking_margin = margin if tracking_margin is None else tracking_margin
        self.stick_margin = stick_margin
        self.k_step = k_step
        self.motion_speed = motion_speed
        self.restart()

    def restart(self) -> None:
        """Drop what was learned (a fault during commissioning) and start the window anew."""
        self.motion_time = 0.0
        self.residual = ChannelFit()
        self.tracking = ChannelFit()
        self.k_low = 1.0

    @property
    def done(self) -> bool:
        return self.motion_time >= self.duration

    @property
    def second_half(self) -> bool:
        """In the window's second half: the K_tau threshold is learned from here on (the
        estimate's start transient is over), and the estimator re-centred (core/module.py)."""
        return self.motion_time >= 0.5 * self.duration

    def add(self, dt: float, residual: float, q_e: float, qdot: float, z: float,
            k_hat: float) -> bool:
        """One armed sample; True when the window is complete."""
        self.residual.add(residual, z)
        self.tracking.add(q_e, z)
        if self.second_half and k_hat < self.k_low:
            self.k_low = k_hat
        if abs(qdot) >= self.motion_speed:
            self.motion_time += dt
        return self.done

    def envelopes(self) -> tuple[Envelope, Envelope]:
        """(residual, tracking-error) envelopes learned so far."""
        return (self.residual.envelope(self.margin, self.stick_margin),
                self.tracking.envelope(self.tracking_margin, self.stick_margin))

    def k_threshold(self) -> float:
        """K_tau threshold learned so far."""
        return min(min(1.0, self.k_low) - self.k_step, 1.0 - self.margin * (1.0 - self.k_low))
