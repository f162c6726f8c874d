r"""Fault isolation: which part of the module failed, from the module's own signals only.

Every detection of a module is named ``actuator``, ``torque_sensor``, ``encoder`` or
``unknown`` (the signals cannot separate the candidates). Two kinds of evidence are used.

**The sensors' own signatures** (checked every sample, :meth:`FaultIsolator.observe`; they
raise the module's flag by themselves, because the velocity observer does not see some of
them at all):

* *frozen torque sensor*: :math:`\tau_s` bit-identical for ``frozen_samples`` consecutive
  samples while the joint moves (:math:`|\dot q_d|` or :math:`|\dot q|` above
  ``moving_velocity``). A live sensor on a moving joint never repeats a float exactly (load
  and noise change every sample);
* *frozen encoder*: position and drive velocity both bit-identical for ``frozen_samples``
  samples while the joint is commanded to move; a joint that really sticks reads a decaying
  drive velocity, not a repeated one;
* *encoder jump*: the position step of one control period differs from the trapezoidal
  integral of the drive velocity by more than ``encoder_jump``: the velocity is differenced
  inside the drive and does not see a count slip. It is caught at the sample it happens, so
  the module's policy (zero command) applies before the controller acts on the wrong
  position. A reading repeated whole while the velocity says the joint moved more than
  ``encoder_jump`` fails the same test: a frozen encoder at speed is caught at its first
  sample, not after ``frozen_samples`` (at 200 Hz the controller drove the joint into
  saturation against the frozen position meanwhile, and the jolt flagged its neighbours);
* *torque-sensor step*: a one-sample jump :math:`J` of :math:`\tau_s` (against the previous
  increment) of at least 6 standard deviations of that increment's noise (its robust
  estimate, learned as the noise-burst test's below at every rate: the stiction transients
  of the velocity reversals, which the test never judges, swelled a plain EWMA; Section V's
  m1 at 1 kHz: 9.6 N m against a 10 N m offset's jump of 8.8), and whose share
  of the torque balance, :math:`\eta J/\gamma`, is at least 6 standard deviations of the
  test's statistic below (the change of the mean of ``d`` across the window, its noise
  learned from its own fault-free values: robustly, as the increment noise, where the step
  window holds at least ``NOISE_MIN_SAMPLES`` samples and the jump is one sample's; the
  plain average, tails included, at lower rates, where a real change of the link torque
  reaches the sensor within one sample, and for a fitted level step below), that
  starts the change (the increment before it within ``STEP_ISOLATION`` :math:`|J|` of the
  ones before that: a physical torque change reaches the sensor through the link's
  compliance over several samples, and a neighbour braking or its braked joint coming to
  rest moves ``d`` through the rotor coupling much like a sensor step would), followed
  over ``step_window`` by a change of the torque balance :math:`\Delta d \approx -\eta J/\gamma`
  (ratio within ``sensor_ratio`` .. ``2 - sensor_ratio``), the same in the first and the
  second half of that window (within ``1 - sensor_ratio``, plus the halves' noise): a gain
  or offset step. A real
  load step (a payload) moves :math:`\tau_s` and the acceleration together and leaves ``d``
  unchanged; an actuator step moves ``d`` by :math:`1/\rho` times the sensor's jump. A
  neighbour braking jolts the link torque faster than the drive's differenced velocity
  follows, so ``d`` moves for a few samples and comes back: the halves disagree (without
  that test, a braked neighbour at the Section V start was named a torque-sensor step).
  A step below that one-sample floor is looked for as a *level step*: a line with a step at
  the candidate sample, fitted across the window by least squares (:class:`LineStepFit`),
  whose step is at least ``FIT_SIGMAS`` = 8 of its standard deviations (0.4 of the
  reading's noise std at 50 ms and 1 kHz, against 2.4 for a second difference). It stands
  for :math:`J` in the tests above only if the reading is that line and step within
  ``FIT_RESIDUAL`` noise std and the candidate's increment and the next carry at least
  ``FIT_SHARE`` of it (an onset inside a control period spreads the step over two
  samples); a curve the line does not follow (the break-free transient after a reversal
  at the window's start) is no step. The statistic's acceleration comes from the
  velocity's moving average over the whole samples of ``VELOCITY_MEAN_S`` (none at 200 Hz):
  a window's mean of ``d`` telescopes to the velocities at its ends, whose
  sample-to-sample noise was most of the statistic's.
  Section VI's smallest offsets (0.5 N m: 0.006 of the reading, 0.005 N m of ``d``) need
  both at 1 kHz; at 200 Hz the 10-sample window leaves ``d``'s change below its 6 sigma.

* *torque-sensor noise burst*: at least half (``NOISE_SHARE``) of the second differences
  :math:`J_k` of :math:`\tau_s` over ``noise_window`` beyond ``NOISE_SIGMAS`` = 6 standard
  deviations of their learned noise. That noise is an EWMA of :math:`J_k^2` over 1 s (a
  running mean over its first ``MIN_CHANGES`` samples) in which a sample beyond counts
  capped at the bound and at a tenth of the weight (``NOISE_LARGE_WEIGHT``): a burst cannot
  teach the estimate its own level within the window that judges it, while the motion's own
  content is still followed. For white noise at the learned level a sample is beyond 6 σ
  with probability 2e-9; half of them are beyond once the increment noise has risen about 9×
  (6/0.674): a smaller rise stays a noisier sensor, which the observer filters. The learned
  level is the joint's whole torque content, not only the sensor's noise, so the smallest
  burst named is relative to that. Judged, like the step test, only over
  ``step_window``-long stretches of one-way motion: at a velocity reversal stiction releases
  the link with a torque transient of several large second differences. The test needs
  ``NOISE_MIN_SAMPLES`` = 40 samples in its window and is off below that (below 800 Hz at
  the default 50 ms): at 200 Hz a real vibration of the chain reads the same (the README has
  the cases), and the torque balance does not tell the two apart at that rate either: the
  measured acceleration is a period's mean, the reading a sample.

* *K_tau estimate above one*: :math:`\hat K_\tau` of :mod:`~mrr_ftc_nodes.core.health`
  above ``k_above`` once the module has been armed for ``K_SETTLE_S`` (the estimate's start
  transient). An actuator delivers at most the torque it is commanded (:math:`K_\tau \le 1`
  in the model of eq. 6), so a fit that needs more explains a link torque the sensor reads
  *high*: its gain :math:`\eta` fell (eq. 8: it outputs :math:`\tau_J/\eta`). That is the
  gain fault the step test misses, a gain change while the link torque is small (its onset
  jump below the step test's floor: Section V's tip carries a tenth of the base's link
  torque) or on a joint whose load is proportional to its acceleration, where the sensor
  and the actuator terms are collinear and the estimate moves instead. The other direction
  is not separable that way: a gain that rose reads low, :math:`\hat K_\tau < 1`, as an
  actuator loss does (see the last paragraph). The rule is
  only applied while the module's flag is down: an estimate restarted by a detection is no
  evidence.

No signature is judged while the module's detector is not armed (its start and every
hand-over, ``detector.arm_delay``): the same window the residual test waits.

**The onset of a residual detection** (:meth:`FaultIsolator.classify`, at the rising edge of
the detector of :mod:`~mrr_ftc_nodes.core.detector`). A detection at a sample whose encoder
reading repeats the last one whole while the joint is commanded to move is named ``encoder``:
it is the frozen test's first sample (at a slow joint, below ``encoder_jump`` per period, that
test needs ``frozen_samples`` and the residual can rise first), and the torque balance below,
whose acceleration comes from that encoder, is no evidence then. Otherwise write the motor
equation (6), (8) with the nominal model as the torque-balance mismatch

.. math::

    d = \tau_c - M\ddot q - B\dot q - (F_c + F_s e^{-F_\tau\dot q^2})\,\mathrm{sat}(\dot q)
        - \frac{\eta\tau_s + \mu}{\gamma}

(motor side, :math:`\ddot q` the mean acceleration of the period). Before a fault ``d`` is the
model error, smooth in time. An actuator change :math:`K_\tau: 1 \to K` adds
:math:`\Delta d = (1-K)\tau_c`, and the link feels only its share of the lost torque: the
sensor jumps by :math:`\eta\Delta\tau_s/\gamma = -\rho\,\Delta d` with
:math:`\rho = I_L/(I_m\gamma^2 + I_L) < 1` (link inertia against the whole). A torque-sensor
gain or offset step moves the sensor alone: :math:`\Delta d = -\eta\Delta\tau_s/\gamma`, the
ratio is exactly 1. So the ratio :math:`r = |\eta\Delta\tau_s/\gamma| / |\Delta d|` of the
largest one-sample sensor jump in the ``window`` before the detection to the change of ``d``
across it names the torque sensor at ``r >= sensor_ratio``, the actuator at
``r <= actuator_ratio``, and ``unknown`` between. A jump where the joint comes to rest,
breaks free or reverses (its speed halves, doubles or changes sign in one sample, from a
tenth of ``moving_velocity`` up) is not taken when another is there: stiction jolts the link
torque then. Seen in Section VI: a fault landing as the joint slowed into a stick dipped the
sensor by the link's share of the lost torque, and the sensor jumped back as the joint came
to rest; the return, the larger jump, read as a sensor step (ratio 1.1-1.3). A window in
which the joint moves both ways (a velocity reversal, beyond a tenth of ``moving_velocity``
each way) is looked at only before its first sample slower than ``moving_velocity``, and
named ``actuator`` when no one-way motion is left before it: the link swings through the
stuck joint's reversal and breaks away over several samples, each speeding the joint up by
less than half. Seen in Section V, whose joints reverse together: a mild actuator fault
flagged there (at its onset, or 0.6-1.6 s after it, the reversal's transient raising the
residual) read the swing as a sensor step (ratio 0.82-1.25). A sensor step inside a
reversal's slow band is then not told from the actuator's by its onset.
A largest jump below 6 standard deviations of the sensor's increment noise names the
actuator: the sensor did not step, and a detection
later than the window after an actuator onset (``threshold: auto`` at 37 and 70 ms in
Section V) finds only noise there, whose ratio to the little change of ``d`` left read as the
sensor's.

**What is not locally separable, said plainly.** The test above needs a *step*: a slow gain
drift and a slow actuator degradation give the same ``d`` when the load is proportional to
the acceleration (:math:`\tau_J \propto \ddot q`, so :math:`\tau_s` and :math:`\tau_c` are
collinear, see :mod:`~mrr_ftc_nodes.core.health`). The step test also fails when the link
dominates the inertia (:math:`\rho \to 1`, a direct drive or a heavy payload): the actuator's
jump ratio then approaches the sensor's and the detection is reported ``unknown``. A gain
error of a sensor whose load is *not* proportional to the acceleration (gravity, another
joint's coupling) becomes separable with a longer fit (``d`` regressed on :math:`\tau_c` and
:math:`\tau_s`); that is not done here.
"""
from __future__ import annotations

import math
from collections import deque
from itertools import islice
from operator import mul

from mrr_ftc_nodes.core.params import IsolationConfig, NominalModel

ACTUATOR, TORQUE_SENSOR, ENCODER, UNKNOWN = "actuator", "torque_sensor", "encoder", "unknown"
CLASSES = (ACTUATOR, TORQUE_SENSOR, ENCODER, UNKNOWN)
SENSOR_CLASSES = (TORQUE_SENSOR, ENCODER)
# the increment of tau_s just before a sensor step's stays within this share of the jump
STEP_ISOLATION = 0.25
# a sensor jump counts (step test and onset ratio) from this many standard deviations of the
# noise of tau_s's increment
JUMP_SIGMAS = 6.0
# a level step fitted across the window (a jump too small for one sample) counts from this
# many of its standard deviations
FIT_SIGMAS = 8.0
# ... and only if the reading is that line and step within this many noise std (RMS), with at
# least this share of the step in the candidate sample's increment and the next
FIT_RESIDUAL = 2.0
FIT_SHARE = 0.5
SQRT6 = math.sqrt(6.0)    # a second difference's std over white noise's
# the step statistic's acceleration comes from the velocity averaged over the whole samples
# of this long [s] (none below 250 Hz: at 200 Hz a sample's velocity does not alternate,
# and a two-sample mean only smeared the controller's answer to a step into the statistic)
VELOCITY_MEAN_S = 0.008
# values of the step statistic learned before its noise is trusted (a tenth of a second of
# one-way motion at 1 kHz)
MIN_CHANGES = 100
# noise burst (see above): a second difference of tau_s beyond this many learned standard
# deviations is large; this share of the window's samples large is a burst
NOISE_SIGMAS = 6.0
NOISE_SHARE = 0.5
NOISE_MIN_SAMPLES = 40
# a large sample is learned at this share of the EWMA's weight (capped at the bound)
NOISE_LARGE_WEIGHT = 0.1
# the K_tau-above-one signature is judged after the module was armed this long [s]
K_SETTLE_S = 1.0
# onset jump: a sample whose speed falls or rises by more than this share, or reverses, is a
# stick transition (from this share of moving_velocity up; below it the joint is at rest)
STOP_SHARE = 0.5
REST_SHARE = 0.1


class LineStepFit:
    r"""Least squares of :math:`y_i = a + b\,i + c\,[i \ge k]` over the last ``n`` samples
    (``i = 0`` the oldest), kept as running sums so that a sample costs O(1) whatever the
    window's length. The sums are of ``y`` less a reference taken when they are summed
    afresh, once per window length: no drift of the running sums, and no cancellation
    against a large mean in the residual sum of squares."""

    def __init__(self, n: int, k: int):
        if not 0 < k < n or n < 4:
            raise ValueError(f"LineStepFit: need 0 < k < n and n >= 4, got n={n}, k={k}")
        self.n, self.k = n, k
        cols = [[1.0] * n, [float(i) for i in range(n)], [float(i >= k) for i in range(n)]]
        g = [[sum(map(mul, u, v)) for v in cols] for u in cols]
        det = (g[0][0] * (g[1][1] * g[2][2] - g[1][2] * g[2][1])
               - g[0][1] * (g[1][0] * g[2][2] - g[1][2] * g[2][0])
               + g[0][2] * (g[1][0] * g[2][1] - g[1][1] * g[2][0]))
        # the inverse of the (symmetric) Gram matrix: its cofactors over the determinant
        self._inv = [[(g[(j + 1) % 3][(i + 1) % 3] * g[(j + 2) % 3][(i + 2) % 3]
                       - g[(j + 1) % 3][(i + 2) % 3] * g[(j + 2) % 3][(i + 1) % 3]) / det
                      for j in range(3)] for i in range(3)]
        self.step_sd = math.sqrt(self._inv[2][2])   # of c, for y's white noise of unit std
        self._y: deque[float] = deque(maxlen=n)
        self._ref = 0.0
        # of y - ref: the sum, the sum of i y, the sum over i >= k, the sum of squares
        self._s0 = self._s1 = self._sh = self._s2 = 0.0
        self._slid = 0

    def clear(self) -> None:
        self._y.clear()

    def full(self) -> bool:
        return len(self._y) == self.n

    def push(self, y: float) -> None:
        w = self._y
        if len(w) < self.n:
            w.append(y)
            if len(w) == self.n:
                self._resum()
            return
        ref = self._ref
        old0, oldk = w[0] - ref, w[self.k] - ref
        w.append(y)
        self._slid += 1
        if self._slid >= self.n:
            self._resum()
            return
        y -= ref
        rest = self._s0 - old0
        self._s0 = rest + y
        self._s1 += (self.n - 1) * y - rest
        self._sh += y - oldk
        self._s2 += y * y - old0 * old0

    def _resum(self) -> None:
        w = self._y
        ref = sum(w) / len(w)
        z = [v - ref for v in w]
        self._ref, self._slid = ref, 0
        self._s0, self._s1, self._sh = sum(z), sum(map(mul, range(len(z)), z)), sum(z[self.k:])
        self._s2 = sum(map(mul, z, z))

    def step(self) -> float:
        """c, the fitted level step at sample k (the window must be full)."""
        r = self._inv[2]
        return r[0] * self._s0 + r[1] * self._s1 + r[2] * self._sh

    def solve(self) -> tuple[float, float, float, float]:
        """a, b, c and the residual sum of squares (the window must be full)."""
        s0, s1, sh = self._s0, self._s1, self._sh
        a, b, c = (r[0] * s0 + r[1] * s1 + r[2] * sh for r in self._inv)
        rss = self._s2 - (a * s0 + b * s1 + c * sh)     # y'y - beta' X'y
        return a + self._ref, b, c, max(rss, 0.0)


def _robust_update(var: float, x2: float, w: float) -> tuple[float, bool]:
    """One robust EWMA step of a variance ``var`` by the squared sample ``x2`` at weight
    ``w``: a sample beyond ``NOISE_SIGMAS`` standard deviations counts capped at that bound
    and at ``NOISE_LARGE_WEIGHT`` of the weight, so a burst or a stiction transient is
    learned only slowly. Returns the new variance and whether the sample was large."""
    bound = NOISE_SIGMAS ** 2 * var
    if x2 > bound:
        return var + NOISE_LARGE_WEIGHT * w * (bound - var), True
    return var + w * (x2 - var), False


def _stick_transition(v0: float, v1: float, rest: float) -> bool:
    """Whether the joint came to rest, broke free or reversed between two samples of its
    velocity: stiction then jolts the link torque, a jump of the sensor that is neither a
    sensor step nor the actuator's share of a fault."""
    a, b = abs(v0), abs(v1)
    if max(a, b) < rest:
        return False                  # at rest throughout: a jump there is evidence
    return v0 * v1 <= 0.0 or min(a, b) < STOP_SHARE * max(a, b)


class FaultIsolator:
    """The sensor signatures of every sample and the class of each detection."""

    def __init__(self, config: IsolationConfig, nominal: NominalModel, control_period: float):
        self.config = config
        self.nominal = nominal
        self._m = nominal.rotor_inertia * nominal.gear_ratio
        # a sensor reading's share of the torque balance d (motor side), eq. (8): eta/gamma
        self._kappa = nominal.sensor_gain / nominal.gear_ratio
        self._n = max(4, math.ceil(config.window / control_period) + 1)
        self._hist: deque[tuple[float, float, float]] = deque(maxlen=self._n)  # tau_s, d, qdot
        self._ns = max(4, math.ceil(config.step_window / control_period))
        self._steps: deque[tuple] = deque(maxlen=2 * self._ns + 2)   # (dtau, d, qdot)
        # d of the same samples alone: the step test's means are summed from it at C speed
        # (the same left-to-right float sum as over the tuples, so the same result)
        self._d_win: deque[float] = deque(maxlen=2 * self._ns + 2)
        self._moving = [0, 0]         # samples of _steps with qdot > and < moving_velocity
        # tau_s of the same samples, fitted by a line with a level step at the candidate
        self._fit = LineStepFit(2 * self._ns + 2, self._ns + 1)
        self._fit_floor = FIT_SIGMAS * self._fit.step_sd / SQRT6   # per unit of J's std
        # the velocity's moving average, for the step statistic's acceleration
        self._v_recent: deque[float] = deque(maxlen=max(1, int(VELOCITY_MEAN_S
                                                               / control_period + 1e-9)))
        self._v_mean = math.nan
        self._v_sum = 0.0
        self._var_j = math.nan        # EWMA of the second difference of tau_s, squared
        self._ewma = 1.0 - math.exp(-control_period / 1.0)
        self._var_quiet = 0.0         # the same, robust (the step floor, the noise-burst level)
        self._fed_quiet = 0
        n_noise = math.ceil(config.noise_window / control_period - 1e-9)
        self._noise_on = n_noise >= NOISE_MIN_SAMPLES      # off at low rates (see above)
        self._large: deque[bool] = deque(maxlen=n_noise)
        self._n_large = 0
        # The noise of the step test's statistic itself, the change of the mean of d across
        # the window: d's per-sample noise is mostly the differenced velocity's, which
        # telescopes in a mean, so a white-noise estimate from d's increments overstated it
        # 5x in Section VI (0.0078 against 0.0015 N m measured). It is learned from the
        # statistic's own fault-free values, each fed only once it is older than the window
        # (a step under judgement never inflates the noise it is judged against).
        self._var_change = math.nan   # running mean, then EWMA, of (after - before)^2
        self._var_change_robust = math.nan   # the same, robust (see _change_noise)
        self._robust_floor = self._ns >= NOISE_MIN_SAMPLES   # (see _sensor_step)
        self._fed = 0
        self._pending: deque[tuple[int, float]] = deque()   # (sample number, change)
        self._sample = 0
        self._prev: tuple[float, float, float] | None = None             # q, qdot, tau_s
        self._same_tau = 0
        self._same_enc = 0
        self._judged_s = 0.0          # armed time judged so far (K_tau rule from K_SETTLE_S)
        self.sensor_fault = ""        # class of a sensor fault seen directly (latched)
        self.evidence = ""            # why the last class was given
        self.detections: list[tuple[float, str]] = []

    def restart(self) -> None:
        """A new time base (hand-over, resync): no step across the gap is evidence."""
        self._prev = None
        self._v_recent.clear()
        self._v_mean, self._v_sum = math.nan, 0.0
        self._hist.clear()
        self._clear_steps()
        self._same_tau = self._same_enc = 0

    def observe(self, dt: float, q: float, qdot: float, tau_s: float, tau_applied: float,
                qdot_d: float, judge: bool = True, k_hat: float = 1.0) -> str:
        """One accepted sample (``tau_applied``: the command of the period that ended now;
        ``k_hat``: the K_tau estimate, 1 when it is no evidence); returns the class of a
        sensor fault first seen now, '' otherwise. With ``judge`` false (the module's
        detector not armed: its start or a hand-over) the sample only extends the history:
        no signature spans such a window (a joint the bridge still held braked sticks and
        slips, which the drive's differenced velocity does not follow)."""
        prev = self._prev
        self._prev = (q, qdot, tau_s)
        if prev is None or not self.config.enabled:
            return ""
        cfg, n = self.config, self.nominal
        q0, v0, tau0 = prev
        s = (qdot > 0.0) - (qdot < 0.0)
        d = (tau_applied - self._m * (qdot - v0) / dt - n.viscous * qdot
             - (n.coulomb + n.static * math.exp(-n.stribeck * qdot * qdot)) * s
             - (n.sensor_gain * tau_s + n.sensor_offset) / n.gear_ratio)
        self._hist.append((tau_s, d, qdot))
        # The step test's balance takes its acceleration from the velocity's moving average:
        # a window's mean of d telescopes to the velocities at its two ends, whose noise
        # (the drive's differenced velocity alternates sample to sample) was most of the
        # statistic's (README, Sensor faults)
        recent = self._v_recent
        if recent.maxlen == 1:
            d_step = d
        else:
            if len(recent) == recent.maxlen:
                self._v_sum -= recent[0]
            recent.append(qdot)
            self._v_sum += qdot
            v_mean, v_mean0 = self._v_sum / len(recent), self._v_mean
            self._v_mean = v_mean
            d_step = (d if math.isnan(v_mean0)
                      else d + self._m * ((qdot - v0) - (v_mean - v_mean0)) / dt)
        if not judge:
            self._clear_steps()
            self._same_tau = self._same_enc = 0
            return ""
        if self.sensor_fault:
            return ""
        self._judged_s += dt
        if k_hat > cfg.k_above and self._judged_s >= K_SETTLE_S:
            return self._found(TORQUE_SENSOR, f"K_tau estimate {k_hat:.4f} above "
                               f"{cfg.k_above:g}: more torque than commanded, the torque "
                               "sensor reads high (its gain fell)")
        step = self._sensor_step(tau_s, tau_s - tau0, d_step, qdot)
        if step:
            return self._found(TORQUE_SENSOR, step)
        moving = abs(qdot_d) > cfg.moving_velocity or abs(qdot) > cfg.moving_velocity
        self._same_tau = self._same_tau + 1 if (tau_s == tau0 and moving) else 0
        enc_same = q == q0 and qdot == v0
        self._same_enc = (self._same_enc + 1 if enc_same and abs(qdot_d) > cfg.moving_velocity
                          else 0)
        if self._same_tau + 1 >= cfg.frozen_samples:
            return self._found(TORQUE_SENSOR, f"torque sensor frozen at {tau_s:.6g} N m for "
                               f"{self._same_tau + 1} samples while moving")
        if self._same_enc + 1 >= cfg.frozen_samples:
            return self._found(ENCODER, f"encoder frozen at q = {q:.6g} rad for "
                               f"{self._same_enc + 1} samples while commanded to move")
        # also on a repeated reading: a position that stands still while the velocity says
        # it moved is the first sample of a frozen encoder, caught before the controller
        # acts on it (the frozen test above needs frozen_samples, and covers slow motion)
        moved = 0.5 * (qdot + v0) * dt
        if abs(q - q0 - moved) > cfg.encoder_jump:
            if enc_same:
                return self._found(ENCODER, f"encoder frozen at q = {q:.6g} rad while its "
                                   f"velocity says it moved {moved:.3g} rad")
            return self._found(ENCODER, f"position step {q - q0:.3g} rad against "
                               f"{moved:.3g} rad from the velocity")
        return ""

    def _sensor_step(self, tau_s: float, dtau: float, d: float, qdot: float) -> str:
        """The torque-sensor noise-burst test on the latest ``noise_window`` and the step
        test on the sample ``step_window`` ago (see above); neither across a velocity
        reversal or a stop (sticking friction moves tau_s and d alike)."""
        st = self._steps
        self._sample += 1
        if st:
            dj = dtau - st[-1][0]
            if math.isnan(self._var_j):
                self._var_j = dj * dj
            else:
                self._var_j += self._ewma * (dj * dj - self._var_j)
            self._learn_quiet(dj * dj)
        v, moving = self.config.moving_velocity, self._moving
        if len(st) == st.maxlen:                  # the oldest sample leaves the window
            old = st[0][2]
            moving[0] -= old > v
            moving[1] -= old < -v
        st.append((dtau, d, qdot))
        self._fit.push(tau_s)
        d_win = self._d_win
        d_win.append(d)
        moving[0] += qdot > v
        moving[1] += qdot < -v
        ns = self._ns
        if len(st) < 2 * ns + 2:
            return ""
        if not (moving[0] == len(st) or moving[1] == len(st)):    # all one way, moving
            return ""
        large = self._large
        if (self._noise_on and len(large) == large.maxlen and self._var_quiet > 0.0
                and self._n_large >= NOISE_SHARE * len(large)):
            return (f"torque sensor noise burst: {self._n_large} of the last {len(large)} "
                    f"second differences of its reading beyond {NOISE_SIGMAS:g} x "
                    f"{math.sqrt(self._var_quiet):.3g} (its learned noise) while moving")
        k = ns + 1                              # the candidate jump sample
        before = sum(islice(d_win, 1, k)) / (k - 1)
        after = sum(islice(d_win, k, None)) / (len(d_win) - k)
        plain, robust = self._change_noise(after - before)
        jump = st[k][0] - st[k - 1][0]
        kappa = self._kappa
        if math.isnan(plain):
            return ""
        fitted = ""
        jump_sd = math.sqrt(self._jump_var())
        if abs(jump) < JUMP_SIGMAS * jump_sd:
            # A step too small for one sample (or spread over two by the sensor's sampling)
            # is still a level step of the reading's trend: the line fitted across the
            # window with a step at the candidate sample has a far smaller noise than a
            # second difference (0.4 against 2.4 sensor noise std at 50 ms and 1 kHz).
            level = self._fitted_step(st[k][0] + st[k + 1][0], jump_sd)
            if level is None:
                return ""
            jump, fitted = level, ", a level step fitted across the window"
        # The statistic's floor. Where a real change of the link torque reaches the sensor
        # over several samples (the step window holds NOISE_MIN_SAMPLES, 800 Hz and up at
        # 50 ms), a one-sample jump beyond 6 sigma of the robust increment noise that starts
        # the change is itself rare, so the change of d need only stand out of its bulk: the
        # robust noise (the post-reversal transients' tails swelled the plain one 3x in
        # Section V, where a 20 N m offset on m1 fell below it). Elsewhere it must stand out
        # of the tails too: at 200 Hz a 6-module chain's link torque changed by 1.4 N m in
        # one sample with the balance (ratio 0.92; floors 0.78 robust, 1.63 plain), and a
        # fitted level step is found wherever the reading bends within the window (Section
        # V's m1 at 200 Hz, a fitted step of 3.1 N m, ratio 0.93, on the robust floor).
        noise = robust if self._robust_floor and not fitted else plain
        if abs(jump) * kappa < 6.0 * noise:
            return ""
        pts = list(st)
        # The jump must start the change: a real change of the link torque (a neighbour
        # braking, or its braked joint coming to rest, which moves d alike through the rotor
        # coupling) reaches the sensor through the link's compliance over several samples,
        # and a later sample of that transient, against the large increment before it,
        # looked like a step of its own. (After a sensor step the increments are large too:
        # the controller answers the reading, and the link torque follows.)
        lead = sorted(x[0] for x in pts[max(1, k - 6):k - 1])
        if abs(pts[k - 1][0] - lead[len(lead) // 2]) > STEP_ISOLATION * abs(jump):
            return ""
        ratio = -(after - before) / (jump * kappa)
        lo = self.config.sensor_ratio
        if not lo <= ratio <= 2.0 - lo:
            return ""
        # A sensor step shifts d by a constant from the jump on; a real torque step through
        # the coupling (a neighbour braking) shifts it only while the measured acceleration
        # lags the load, so the two halves after the jump disagree. The halves' own noise is
        # allowed for (about twice the whole window's: a step near the noise, as a
        # Section VI offset of 1 N m, differs by that much between them).
        h = (len(pts) - k) // 2
        early = -(sum(x[1] for x in pts[k:k + h]) / h - before) / (jump * kappa)
        late = -(sum(x[1] for x in pts[k + h:]) / (len(pts) - k - h) - before) / (jump * kappa)
        if abs(early - late) > 1.0 - lo + 3.0 * 2.0 * noise / abs(jump * kappa):
            return ""
        return (f"torque sensor stepped by {jump:.3g} (its unit; {jump * kappa:.3g} N m motor "
                f"side{fitted}), torque balance by {after - before:.3g} N m, ratio {ratio:.2f}")

    def _fitted_step(self, two_increments: float, jump_sd: float) -> float | None:
        """The level step of tau_s at the candidate sample of a line fitted across the
        window, if it is one: at least ``FIT_SIGMAS`` of its standard deviation (tau_s's
        noise std taken as the second difference's over sqrt(6), white noise), the reading
        a line and that step within ``FIT_RESIDUAL`` noise std (RMS), and at least
        ``FIT_SHARE`` of the step in the increments of the candidate sample and the next (a
        step the sensor's sampling spread over two). Without the last two, the break-free
        transient after a reversal at the window's start, which no line follows, read as a
        level step (Section V m1 at 500 Hz, 10.3 against increments of 0.2-0.4)."""
        fit = self._fit
        if abs(fit.step()) < self._fit_floor * jump_sd:
            return None
        sigma = jump_sd / SQRT6
        _, b, level, rss = fit.solve()
        if rss > FIT_RESIDUAL ** 2 * sigma * sigma * fit.n:
            return None
        if (two_increments - 2.0 * b) * level < FIT_SHARE * level * level:
            return None
        return level

    def _jump_var(self) -> float:
        """The step test's increment noise: the robust estimate once it has learned
        ``MIN_CHANGES`` samples, the plain EWMA before."""
        return self._var_quiet if self._fed_quiet > MIN_CHANGES else self._var_j

    def _change_noise(self, change: float) -> tuple[float, float]:
        """Feed the step statistic of this sample; return its fault-free std learned from
        the samples older than the window, plain and robust (:func:`_robust_update`, as the
        increment noise); NaN until ``MIN_CHANGES`` were learned."""
        pending = self._pending
        pending.append((self._sample, change))
        oldest = self._sample - self._ns - 1
        while pending and pending[0][0] <= oldest:
            c = pending.popleft()[1]
            self._fed += 1
            w = max(self._ewma, 1.0 / self._fed)    # a running mean first, then the EWMA
            c2 = c * c
            var = 0.0 if self._fed == 1 else self._var_change
            self._var_change = var + w * (c2 - var)
            var = 0.0 if self._fed == 1 else self._var_change_robust
            self._var_change_robust = (_robust_update(var, c2, w)[0] if self._fed > MIN_CHANGES
                                       else var + w * (c2 - var))
        if self._fed < MIN_CHANGES:
            return math.nan, math.nan
        return math.sqrt(self._var_change), math.sqrt(self._var_change_robust)

    def _learn_quiet(self, dj2: float) -> None:
        """The robust increment noise's sample (the step test's floor at every rate, the
        noise-burst test's level where it is on): counted large or not, then learned (a
        running mean over the first ``MIN_CHANGES``, then the EWMA; a large one at a tenth
        of the weight and capped at the largeness bound, so a burst the test could not
        judge, or the stiction transient of a reversal, is learned only slowly)."""
        self._fed_quiet += 1
        if self._fed_quiet <= MIN_CHANGES:
            var = 0.0 if self._fed_quiet == 1 else self._var_quiet
            self._var_quiet = var + (dj2 - var) / self._fed_quiet
            return
        self._var_quiet, large = _robust_update(self._var_quiet, dj2, self._ewma)
        if self._noise_on:
            window = self._large
            if len(window) == window.maxlen:
                self._n_large -= window[0]
            window.append(large)
            self._n_large += large

    def _clear_steps(self) -> None:
        self._steps.clear()
        self._d_win.clear()
        self._fit.clear()
        self._moving = [0, 0]
        self._large.clear()
        self._n_large = 0

    def _found(self, cls: str, why: str) -> str:
        self.sensor_fault, self.evidence = cls, why
        return cls

    def classify(self) -> str:
        """Class of a residual detection now, from the onset in the look-back window (see
        the module docstring); sets :attr:`evidence`."""
        if self.sensor_fault:
            return self.sensor_fault
        if self._same_enc:
            # the frozen test's first sample: d, from this encoder, is no evidence (docstring)
            self.evidence = (f"encoder reading repeated whole ({self._same_enc + 1} samples) "
                             "while commanded to move, at the detection")
            return ENCODER
        hist = list(self._hist)
        if len(hist) < 4:
            self.evidence = "too little history before the detection"
            return UNKNOWN
        steps = [hist[k][0] - hist[k - 1][0] for k in range(1, len(hist))]
        typical = sorted(steps)[len(steps) // 2]
        moving = self.config.moving_velocity
        rest = REST_SHARE * moving
        span = len(steps)
        if any(h[2] > rest for h in hist) and any(h[2] < -rest for h in hist):
            # a velocity reversal in the window: only the one-way motion before it is
            # looked at (the docstring: stiction's break-away, not a step)
            v_first = hist[0][2]
            span = next(i for i, h in enumerate(hist)
                        if abs(h[2]) < moving or h[2] * v_first <= 0.0) - 1
            if span < 1:
                self.evidence = ("a velocity reversal in the window, no one-way motion "
                                 "before it: no jump there is evidence")
                return ACTUATOR
        candidates = [i for i in range(span)
                      if not _stick_transition(hist[i][2], hist[i + 1][2], rest)]
        k = max(candidates or range(span), key=lambda i: abs(steps[i] - typical)) + 1
        reading = steps[k - 1] - typical                 # in the sensor's unit
        jump = reading * self._kappa                     # its share of d, motor side
        before = [h[1] for h in hist[max(0, k - 3):k]]
        after = [h[1] for h in hist[k:]]
        change = sum(after) / len(after) - sum(before) / len(before)
        if change == 0.0:
            self.evidence = "no change of the torque balance"
            return UNKNOWN
        ratio = abs(jump) / abs(change)
        self.evidence = (f"onset sensor jump {reading:.3g} (its unit; {jump:.3g} N m motor "
                         f"side), torque-balance change {change:.3g} N m, ratio {ratio:.2f}")
        cfg = self.config
        significant = (JUMP_SIGMAS * math.sqrt(self._var_j) if not math.isnan(self._var_j)
                       else 0.0)
        if abs(reading) < significant:
            # no sensor jump above its noise in the window: a detection later than the
            # window after an actuator onset finds only noise there, which against the
            # small change of d that is left read as a sensor's ratio
            self.evidence += f"; no jump above the sensor's noise ({significant:.3g})"
            return ACTUATOR
        if ratio >= cfg.sensor_ratio:
            return TORQUE_SENSOR
        if ratio <= cfg.actuator_ratio:
            return ACTUATOR
        return UNKNOWN

    def state(self) -> dict:
        return {"sensor_fault": self.sensor_fault, "evidence": self.evidence,
                "detections": [list(d) for d in self.detections]}

    def load_state(self, state: dict) -> None:
        cls = state.get("sensor_fault", "")
        dets = state.get("detections", [])
        if cls not in ("", *SENSOR_CLASSES) or not isinstance(dets, list) or not all(
                isinstance(d, list) and len(d) == 2 and d[1] in CLASSES for d in dets):
            raise ValueError("isolation state: expected sensor_fault '' or a sensor class "
                             "and detections [[t, class], ...]")
        self.sensor_fault, self.evidence = cls, str(state.get("evidence", ""))
        self.detections = [(float(t), c) for t, c in dets]
