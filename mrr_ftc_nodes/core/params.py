"""One schema for every per-module setting: the core, the scenario validator and the node.

Each setting is a field of a frozen dataclass group (`NominalModel`, `ControllerConfig`,
`ObserverConfig`, `DetectorConfig`, `HealthConfig`, `InputConfig`, `IsolationConfig`),
written with
:func:`~mrr_ftc_nodes.core.schema.setting`: the field's metadata carries the description
(units, the paper's symbol), the allowed range and, for arrays, the length. From that single
definition

* :func:`json_schema` builds the JSON Schema that validates a scenario file's module blocks,
* :func:`parameter_specs` lists a :class:`~mrr_ftc_nodes.core.schema.ParamSpec` per setting
  for the ROS node, which declares each as a parameter with a descriptor and range,
* :func:`build_module_config` turns a nested mapping (scenario block, or parameters) into a
  validated :class:`ModuleConfig`, raising :class:`ConfigError` naming the field and range.

Rules over several settings: ``theta_min <= theta_max`` (:meth:`ControllerConfig.cross_check`),
a stick line that stays above zero (:meth:`DetectorConfig.cross_check`) and, with the control
rate, :func:`check_rates` (the discrete loops' stability limits).

Defaults are the paper's Section V values (eq. 44 and the text after Table I) where the paper
gives one; the numerical choices that the paper leaves open (adaptation rates, projection
bounds, boundary layers, sub-steps) are explained in each description and in the README.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from mrr_ftc_nodes.core import schema
from mrr_ftc_nodes.core.schema import ConfigError, ParamSpec, setting, sub_path


@dataclass(frozen=True)
class NominalModel:
    """What a module knows of its own hardware (data sheet and offline identification)."""

    rotor_inertia: float = setting(0.4, "I_m: nominal rotor inertia [kg m^2]", gt=0.0)
    gear_ratio: float = setting(10.0, "gamma: gear reduction ratio [-]", ge=1.0)
    viscous: float = setting(1.2, "B: nominal viscous friction, rotor side [N m s/rad]", ge=0.0)
    coulomb: float = setting(1.0, "F_c: nominal Coulomb friction, rotor side [N m]", ge=0.0)
    static: float = setting(0.8, "F_s: nominal static (Stribeck) friction [N m]", ge=0.0)
    stribeck: float = setting(
        80.0, "F_tau: nominal Stribeck velocity parameter used by the observer [s^2/rad^2]",
        ge=0.0)
    sensor_gain: float = setting(
        1.0, "eta: nominal torque-sensor gain, tau_J = eta tau_s + mu, eq. (8) [-]", gt=0.0)
    sensor_offset: float = setting(
        0.0, "mu: nominal torque-sensor offset, eq. (8) [N m]", ge=-1e4, le=1e4)


@dataclass(frozen=True)
class ControllerConfig:
    """Adaptive fault-tolerant controller, eqs. (20)-(23)."""

    lam: float = setting(100.0, "lambda: sliding-variable slope, eq. (20) [1/s]", gt=0.0)
    k_d: float = setting(100.0, "K_D: feedback gain on q_r, eq. (21) [N m s/rad]", ge=0.0)
    rho: float = setting(2.0, "rho: robust-term amplitude, eq. (23) [N m]", ge=0.0)
    epsilon: float = setting(0.1, "epsilon: robust-term boundary layer, eq. (23) [rad/s]",
                             gt=0.0)
    stribeck: float = setting(
        100.0, "F_tau: Stribeck parameter in the regressor Y, eq. (11) [s^2/rad^2]", ge=0.0)
    friction_sign_width: float = setting(
        0.002, "width of the sat(qdot) boundary layer in Y, 0 = sign as eq. (5) [rad/s]; "
        "keeps encoder noise near zero speed from toggling the friction compensation", ge=0.0)
    friction_velocity: str = setting(
        "reference", "velocity in the friction slots of Y: 'measured' (qdot, as printed) or "
        "'reference' (qdot_a of eq. 20): a stuck joint has qdot = 0, so with 'measured' the "
        "friction compensation vanishes exactly when break-away needs it",
        choices=("measured", "reference"))
    adaptation_rates: tuple = setting(
        (10.0, 5.0, 50.0, 50.0, 0.05, 1.0),
        "Gamma^-1 diagonal, eq. (22), per entry of theta = [M, B, F_c, F_s, kappa, l]/K_tau. "
        "The paper's Gamma = I diverges at 1 kHz on the kappa entry (its regressor tau_s is "
        "~100 N m, and the friction entries must triple within a second after a fault; "
        "rates are scaled to each regressor's magnitude (see README)",
        ge=0.0, length=6)
    theta_initial: tuple = setting(
        (), "initial estimate of theta/K_tau; empty = nominal [I_m gamma, B, F_c, F_s, "
        "eta/gamma, mu/gamma]", length=None)
    theta_min: tuple = setting(
        (0.5, 0.0, 0.0, 0.0, 0.0, -5.0), "projection lower bounds of the estimate, eq. (22)",
        length=6)
    theta_max: tuple = setting(
        (80.0, 30.0, 20.0, 40.0, 1.0, 5.0),
        "projection upper bounds of the estimate (a healthy value divided by the smallest "
        "K_tau the module must tolerate)", length=6)
    start_blend_time: float = setting(
        0.5, "a module (re)started away from its trajectory follows q_d plus the start error "
        "decaying critically damped with this time constant, instead of jumping to q_d "
        "(0 = jump) [s]", ge=0.0)
    start_adaptation_hold: float = setting(
        1e-3, "eq. (22) is frozen while the start blend's offset from q_d exceeds this: the "
        "blend is the hand-over from the brake (the bridge may still hold it until the "
        "module's first command arrives) or a stopped joint, and adapting through it learns "
        "the hand-over, not the joint [rad]", gt=0.0)
    torque_limit: float = setting(300.0, "|tau_c| saturation of the motor command [N m]",
                                  gt=0.0)

    def cross_check(self, path: str) -> None:
        for i, (lo, hi) in enumerate(zip(self.theta_min, self.theta_max, strict=True)):
            if lo > hi:
                raise ConfigError(f"{path}.theta_min[{i}]: must be <= theta_max[{i}] "
                                  f"({hi:g}), got {lo:g}")
        if self.theta_initial and len(self.theta_initial) != 6:
            raise ConfigError(f"{path}.theta_initial: expected 0 or 6 numbers, got "
                              f"{len(self.theta_initial)}")


@dataclass(frozen=True)
class ObserverConfig:
    """Velocity observer, eqs. (35)-(38)."""

    k1: float = setting(20.0, "K_1: linear observer gain, eq. (37) [1/s]", gt=0.0)
    k2: float = setting(10.0, "K_2: switching observer gain, eq. (37) [rad/s^2]", ge=0.0)
    rho_f: float = setting(1.0, "rho_F: robust-term amplitude, eq. (38) [N m]", ge=0.0)
    epsilon0: float = setting(0.2, "epsilon_0: robust-term boundary layer, eq. (38) [rad/s]",
                              gt=0.0)
    sign_width: float = setting(
        0.1, "width of the boundary layer replacing sat(e) in the K_2 term; 0 = sign exactly "
        "as printed (which hides the Section V joint-1 fault) [rad/s]", ge=0.0)
    substeps: int = setting(
        10, "integration sub-steps per control period, inputs interpolated linearly; "
        "1 = explicit Euler at the control rate as a literal reading", ge=1, le=1000)


@dataclass(frozen=True)
class DetectorConfig:
    """Fault test and fault-flag policy (Section IV; the stick envelope and the
    commissioning are this repository's, see core/detector.py and core/commissioning.py)."""

    threshold: float | str = setting(
        "auto", "epsilon_f: residual threshold away from stick-slip, |e| > threshold is a "
        "fault [rad/s]; 'auto': learned by the module itself during commissioning", gt=0.0,
        words=("auto",))
    method: str = setting(
        "envelope", "'threshold': |e| > threshold alone, the paper's test; 'envelope': the "
        "threshold is raised near stick (|qdot| small) by stick_threshold and a tracking-error "
        "channel is tested alike (core/detector.py)", choices=("envelope", "threshold"))
    stick_threshold: float = setting(
        0.0, "envelope: added to the residual threshold times the stick indicator z in [0, 1]; "
        "negative lowers it while stuck, threshold + stick_threshold must stay > 0 (ignored "
        "with threshold 'auto', which learns it) [rad/s]")
    threshold_ceiling: float = setting(
        0.0, "envelope: the residual threshold (threshold + stick_threshold z) never exceeds "
        "this; 0 = no ceiling. mrr calibrate writes the calibrated single threshold here "
        "(ignored with threshold 'auto') [rad/s]", ge=0.0)
    tracking_threshold: float = setting(
        0.0, "envelope: |q - q_d| above this (plus tracking_stick_threshold z) is a fault; "
        "0 = channel off (ignored with threshold 'auto', which learns it) [rad]", ge=0.0)
    tracking_stick_threshold: float = setting(
        0.0, "envelope: added to tracking_threshold times z; negative lowers it while stuck "
        "(a joint held by stiction follows its reference closely), tracking_threshold + "
        "tracking_stick_threshold must stay > 0 (ignored with 'auto') [rad]")
    k_threshold: float = setting(
        0.0, "envelope: the K_tau estimate (core/health.py) below this is a fault; 0 = channel "
        "off (ignored with threshold 'auto', which learns it) [-]", ge=0.0, lt=1.0)
    stick_speed: float = setting(
        0.01, "envelope: the stick indicator is exp(-(qdot/stick_speed)^2), held and decayed "
        "with stick_memory [rad/s]", gt=0.0)
    stick_memory: float = setting(
        0.02, "envelope: decay time of the stick indicator after the joint moves again: the "
        "observer error needs a few 1/rate to settle after stiction released it [s]", gt=0.0)
    commissioning_time: float = setting(
        8.0, "'auto': seconds of motion (|qdot| >= motion_speed, armed) learned from before "
        "the test is armed [s]", gt=0.0, le=10.0)
    commissioning_margin: float = setting(
        1.6, "'auto': the learned residual and K_tau thresholds are this times the largest "
        "value (of the residual, of 1 - K_tau) seen while commissioning [-]", ge=1.0)
    commissioning_tracking_margin: float = setting(
        2.0, "'auto': the same for the tracking-error threshold, larger: a payload step "
        "moves the tracking error of a base module more than its residual [-]", ge=1.0)
    commissioning_stick_margin: float = setting(
        3.0, "'auto': the same for the stick terms: the residual while stuck varies more from "
        "one stick to the next than when moving (it depends on the command swing while "
        "stuck) [-]", ge=1.0)
    commissioning_k_step: float = setting(
        0.1, "'auto': the learned K_tau threshold is at least this far below the lowest "
        "estimate seen while commissioning (and below 1) [-]",
        gt=0.0, lt=1.0)
    motion_speed: float = setting(
        0.01, "'auto': |qdot| from which a sample counts as motion for the commissioning time "
        "[rad/s]", gt=0.0)
    commissioning_k_guard: float = setting(
        0.7, "'auto': while commissioning, from its second second of motion on, a K_tau "
        "estimate below this raises the flag and restarts the commissioning (the estimate's "
        "own start transient lasts about a second) [-]", ge=0.0, lt=1.0)
    residual: str = setting(
        "observer", "residual source: 'observer' (e = v - qdot, eq. 34)", choices=("observer",))
    latch: bool = setting(
        True, "keep the fault flag set once raised until reset (a lost actuator needs "
        "maintenance); False: clear after the test stayed below threshold for clear_after")
    clear_after: float = setting(
        1.0, "with latch False: time below threshold before the flag clears [s]", ge=0.0)
    arm_delay: float = setting(
        0.25, "the test starts this long after the module (re)starts: the observer needs a "
        "few 1/K_1 to converge from v = qdot and the adaptive estimates from their initial "
        "values [s]", ge=0.0)
    confirm_samples: int = setting(
        1, "consecutive samples above threshold needed to raise the flag", ge=1, le=1000)

    @property
    def auto(self) -> bool:
        return self.threshold == "auto"

    def cross_check(self, path: str) -> None:
        # a falling stick line (what mrr calibrate and commissioning fit where the channel
        # reads smaller while stuck) must not reach zero: the test would flag every stick
        if not self.auto and self.threshold + self.stick_threshold <= 0.0:
            raise ConfigError(f"{path}.stick_threshold: threshold + stick_threshold must be "
                              f"> 0 (threshold {self.threshold:g}), got "
                              f"{self.stick_threshold:g}")
        if (self.tracking_threshold > 0.0
                and self.tracking_threshold + self.tracking_stick_threshold <= 0.0):
            raise ConfigError(f"{path}.tracking_stick_threshold: tracking_threshold + "
                              f"tracking_stick_threshold must be > 0 (tracking_threshold "
                              f"{self.tracking_threshold:g}), got "
                              f"{self.tracking_stick_threshold:g}")


@dataclass(frozen=True)
class HealthConfig:
    """Local estimator of the actuator effectiveness K_tau (the paper's 'health')."""

    filter_hz: float = setting(
        5.0, "cut-off of the first-order filter applied alike to every signal of the motor "
        "equation, so no raw acceleration is needed [Hz]", gt=0.0, le=1000.0)
    forgetting_time: float = setting(
        1.5, "time constant of the exponential forgetting of old data [s]", gt=0.0)
    update_rate: float = setting(
        200.0, "least-squares update rate (the filters run at the control rate) [Hz]",
        gt=0.0)
    prior_std: tuple = setting(
        (1.0, 0.25, 0.5, 1.0, 2.0, 1.0),
        "prior standard deviation of [K_tau, M/(I_m gamma), B, F_c, F_s, c] around the "
        "nominal model (units: -, -, N m s/rad, N m, N m, N m); resolves the K_tau/inertia "
        "ambiguity when the load is proportional to the acceleration", gt=0.0, length=6)
    equation_noise: float = setting(
        1.0, "expected size of the motor-equation error per sample (unmodelled coupling, "
        "noise): weighs the prior against the data [N m]", gt=0.0)
    reversal_guard: float = setting(
        0.9, "skip updates while |filtered sign(qdot)| is below this, i.e. right after a "
        "velocity reversal where friction is not the model's sign function [-]",
        ge=0.0, le=1.0)
    min_excitation: float = setting(
        0.5, "skip updates while the filtered command magnitude is below this [N m]", ge=0.0)
    stick_speed: float = setting(
        0.01, "skip updates while |qdot| is below this and for 2 filter time constants after "
        "it: a stuck joint's friction is reactive (any value up to breakaway), not the "
        "model's sign function, even when qdot keeps its sign [rad/s]", ge=0.0)


@dataclass(frozen=True)
class IsolationConfig:
    """Fault isolation: which part of the module failed (core/isolation.py)."""

    enabled: bool = setting(True, "classify each detection and watch the sensors' own "
                            "signatures (frozen output, encoder jump) [-]")
    frozen_samples: int = setting(
        5, "a torque sensor (or encoder) output bit-identical for this many consecutive "
        "samples while the joint moves is frozen [samples]", ge=2, le=10000)
    moving_velocity: float = setting(
        0.02, "the joint counts as moving (commanded or measured) above this speed [rad/s]",
        gt=0.0)
    encoder_jump: float = setting(
        5e-4, "a position step that differs from the integrated drive velocity by more than "
        "this in one control period is an encoder jump [rad]", gt=0.0)
    window: float = setting(
        0.03, "look-back before a detection for the torque-sensor jump at the onset, and the "
        "torque-balance baseline [s]", gt=0.0, le=10.0)
    step_window: float = setting(
        0.05, "torque-sensor step test: the torque balance is compared over this long before "
        "and after a sensor jump [s]", gt=0.0, le=10.0)
    noise_window: float = setting(
        0.05, "torque-sensor noise burst: at least half of the second differences of tau_s "
        "over this long beyond 6 standard deviations of their learned noise, while the joint "
        "moves one way; the test is off while this holds fewer than 40 samples [s]",
        gt=0.0, le=10.0)
    sensor_ratio: float = setting(
        0.75, "onset torque-sensor jump / torque-balance change (both motor side) at or above "
        "which a detection is the torque sensor's: an actuator change moves the sensor by "
        "only the link's share of the torque [-]", gt=0.0)
    actuator_ratio: float = setting(
        0.6, "that ratio at or below which the detection is the actuator's; between the two: "
        "unknown [-]", ge=0.0)
    k_above: float = setting(
        1.1, "a K_tau estimate (core/health.py) above this names the torque sensor: an "
        "actuator delivers at most the torque it is commanded (K_tau <= 1), so the sensor "
        "reads high (its gain fell); 1.5 = off, the estimate is clipped there [-]",
        gt=1.0, le=1.5)
    policy_encoder: str = setting(
        "zero", "what the module does once its encoder is isolated as faulty: 'zero' "
        "command, 'keep' going [-]", choices=("zero", "keep"))


@dataclass(frozen=True)
class InputConfig:
    """Plausibility limits and freshness of the module's measurements (safe state outside)."""

    max_abs_position: float = setting(1000.0, "|q| above this is rejected [rad]", gt=0.0)
    max_abs_velocity: float = setting(100.0, "|qdot| above this is rejected [rad/s]", gt=0.0)
    max_abs_torque: float = setting(1.0e5, "|tau_s| above this is rejected [sensor unit]",
                                    gt=0.0)
    timeout: float = setting(
        1.0, "no complete measurement for this long (steady clock) = stale: zero command, "
        "diagnostics STALE; a lockstep simulation may pause, so keep it above its pauses [s]",
        gt=0.0, le=3600.0)
    max_gap: float = setting(
        0.1, "a gap between two accepted samples longer than this, or than 5 control periods "
        "(in the samples' own time), is a hand-over, not a control period: the module was cut "
        "off (the bridge braked its joint, or it held the last command), so the observer, the "
        "detector's arming, the K_tau filters and the start blend restart from the sample "
        "after it, estimates and latched flag kept [s]", gt=0.0, le=3600.0)


@dataclass(frozen=True)
class ModuleConfig:
    """Everything one joint module needs, from its own data only."""

    nominal: NominalModel = NominalModel()
    controller: ControllerConfig = ControllerConfig()
    observer: ObserverConfig = ObserverConfig()
    detector: DetectorConfig = DetectorConfig()
    health: HealthConfig = HealthConfig()
    input: InputConfig = InputConfig()
    isolation: IsolationConfig = IsolationConfig()


GROUPS: dict[str, type] = {"nominal": NominalModel, "controller": ControllerConfig,
                           "observer": ObserverConfig, "detector": DetectorConfig,
                           "health": HealthConfig, "input": InputConfig,
                           "isolation": IsolationConfig}


def parameter_specs(cls=ModuleConfig, prefix: str = "") -> tuple[ParamSpec, ...]:
    """A :class:`ParamSpec` ``(dotted_name, default, metadata)`` per setting (for ROS)."""
    return tuple(schema.parameter_specs(cls, prefix))


def build_module_config(values: Mapping[str, Any] | None = None,
                        path: str = "module") -> ModuleConfig:
    """Nested mapping ``{group: {field: value}}`` -> validated :class:`ModuleConfig`."""
    return schema.build_group(ModuleConfig, values, path)


def flatten(config: ModuleConfig) -> dict[str, Any]:
    """``ModuleConfig`` -> ``{dotted_name: value}`` (the inverse of :func:`unflatten`)."""
    return schema.flatten(config)


unflatten = schema.unflatten


def json_schema() -> dict[str, Any]:
    """JSON Schema of the per-module blocks, generated from the dataclass fields."""
    return schema.json_schema_of(ModuleConfig)["properties"]


# --- rules over the control rate and several settings ------------------------------------
LAM_DT_LIMIT = 1.0        # refused at or above: the sliding-variable update is unstable
# warned above: the 6-module chain (campaign/chains.py) at 200 Hz with a 1 kg payload broke
# into a saturated oscillation within 5 s at lambda dt = 0.175 ... 0.5 and held at 0.1 and
# 0.125 (heavier payloads need the kappa adaptation slower too), where the paper's two
# set-ups hold at 0.5
LAM_DT_MARGINAL = 0.125
OBSERVER_STEP_LIMIT = 2.0     # refused at or above: explicit Euler of the error diverges
OBSERVER_STEP_MARGINAL = 1.0  # warned above: the error changes sign at every sub-step


def observer_rate(config: ModuleConfig) -> float:
    """Decay rate of the observer error inside both boundary layers, eq. (40) [1/s]:
    K_1 + K_2/sign_width + rho_F/(epsilon_0 I_m gamma) (K_2 is a sign for sign_width 0)."""
    obs, nominal = config.observer, config.nominal
    rate = obs.k1 + obs.rho_f / (obs.epsilon0 * nominal.rotor_inertia * nominal.gear_ratio)
    return rate + (obs.k2 / obs.sign_width if obs.sign_width > 0.0 else 0.0)


def check_rates(config: ModuleConfig, control_rate: float, path: str = "") -> tuple[str, ...]:
    """Refuse (ConfigError) what is known to break at this control rate [Hz]; return the
    warnings for what is only marginal. ``path``: prefix of the module's settings."""
    where = (lambda name: sub_path(path, name))
    dt = 1.0 / control_rate
    lam = config.controller.lam
    lam_dt = lam * dt
    if lam_dt >= LAM_DT_LIMIT:
        raise ConfigError(
            f"{where('controller.lam')} * (1/control_rate) = {lam_dt:.4} must be < 1 (the "
            f"sliding-variable update is unstable at or above 1): raise control_rate above "
            f"{lam:g} Hz or lower lam below {control_rate:g} 1/s")
    warnings = []
    if lam_dt > LAM_DT_MARGINAL:
        warnings.append(
            f"{where('controller.lam')} * (1/control_rate) = {lam_dt:.4} is above "
            f"{LAM_DT_MARGINAL:g}, marginal: the paper's set-ups hold up to 0.5, but a "
            f"6-module chain broke into a saturated oscillation at 0.175 and above (and the "
            f"3-module chain at 1, after 8 minutes); lam <= {LAM_DT_MARGINAL * control_rate:g} "
            f"1/s keeps it <= {LAM_DT_MARGINAL:g} at {control_rate:g} Hz")
    substeps = config.observer.substeps
    step = observer_rate(config) * dt / substeps
    needed = math.floor(observer_rate(config) * dt / OBSERVER_STEP_LIMIT) + 1
    formula = ("(k1 + k2/sign_width + rho_f/(epsilon0 I_m gamma)) * (1/control_rate) / "
               "substeps")
    if step >= OBSERVER_STEP_LIMIT:
        raise ConfigError(
            f"{where('observer')}: {formula} = {step:.4} must be < 2 (the observer's Euler "
            f"sub-steps diverge, or lock into an oscillation as wide as the boundary layer, "
            f"a false fault): raise {where('observer.substeps')} to {needed} or more, or "
            f"lower the gains")
    if step > OBSERVER_STEP_MARGINAL:
        warnings.append(
            f"{where('observer')}: {formula} = {step:.4} is above "
            f"{OBSERVER_STEP_MARGINAL:g}: the observer error changes sign at every sub-step "
            f"(it converges, but rings); more {where('observer.substeps')} avoid it")
    return tuple(warnings)
