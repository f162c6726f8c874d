"""The sim_bridge node's ROS parameters: the single place their defaults and rules are written.

:class:`BridgeConfig` is a schema group (:mod:`mrr_ftc_nodes.core.schema`) like the module
settings: the node declares it through :mod:`mrr_ftc_nodes.ros_params` and reads it back as a
frozen config. The parameters whose names depend on the scenario (``payload_mass`` with the
scenario's payload as default, ``fault.<module>``) are :func:`runtime_parameters`, written
with the same rules.
"""
from __future__ import annotations

from dataclasses import dataclass

from mrr_ftc_nodes.core.latency import LatencyConfig
from mrr_ftc_nodes.core.names import MODES, POLICIES
from mrr_ftc_nodes.core.schema import (
    ConfigError,
    ParamSpec,
    check_value,
    parameter_specs,
    setting,
    spec,
)
from mrr_sim_bridge.detach_policy import DETACH_GRACE_S
from mrr_sim_bridge.physics.sensors import SENSOR_FAULTS
from mrr_sim_bridge.scenario import Scenario

__all__ = ["FAULT_PREFIX", "MODES", "PARAMETERS", "PAYLOAD_RANGE", "POLICIES", "SENSOR_FAULTS",
           "BridgeConfig", "ParamSpec", "check_choice", "runtime_parameters", "sensor_fault_of"]

FAULT_PREFIX = "fault."
PAYLOAD_RANGE = (0.0, 1000.0)


def _fixed(default, description, **rules):
    """A setting read once at start (read-only on ROS)."""
    return setting(default, description, read_only=True, **rules)


@dataclass(frozen=True)
class BridgeConfig:
    """The bridge's own settings (the chain and the modules come from the scenario)."""

    scenario: str = _fixed("", "the scenario YAML (hardware list, control_rate, "
                           "physics_rate, gravity, seed, payload, events): a path, or a name "
                           "under config/scenarios, e.g. paper_sec5 [file]")
    mode: str = _fixed("lockstep", "'lockstep': step k+1 only after every live module "
                       "answered step k (or step_timeout); 'realtime': fixed wall-clock rate "
                       "control_rate * realtime_factor, latest commands applied [-]",
                       choices=MODES)
    detach_policy: str = _fixed("brake", "joint of a module whose node is not live: 'brake' "
                                "(locked), 'limp' (zero motor torque), 'detach' (module and "
                                "distal links removed from the chain) [-]", choices=POLICIES)
    detach_grace: float = _fixed(DETACH_GRACE_S, "detach_policy 'detach': a lost module's "
                                 "joint is braked at once and removed only once its node has "
                                 "left the ROS graph or stayed silent this long; a module "
                                 "answering within it is released (a stalled node is not a "
                                 "dead one); 0 = remove at once [s]", ge=0.0, le=60.0)
    wait_for_modules: tuple = _fixed((), "modules whose nodes must be live before the first "
                                     "step; default: every module of the scenario [module "
                                     "names]", items=str)
    start_timeout: float = _fixed(30.0, "longest wait for wait_for_modules, then start with "
                                  "the modules that are live; 0 = wait forever [s]",
                                  ge=0.0, le=3600.0)
    step_timeout: float = setting(0.5, "lockstep: wall-clock wait for a live module's command "
                                  "before it holds its last command and a miss is counted [s]",
                                  ge=1e-3, le=60.0)
    duration: float = _fixed(0.0, "simulated time to run, 0 = the scenario's duration [s]",
                             ge=0.0, le=86400.0)
    realtime_factor: float = _fixed(1.0, "realtime mode: simulated seconds per wall-clock "
                                    "second [-]", ge=0.01, le=100.0)
    exit_on_done: bool = _fixed(False, "main() returns after the summary instead of staying "
                                "up with the stepping stopped (`mrr bridge` sets it unless "
                                "--stay-up) [-]")
    progress_period: float = _fixed(5.0, "log one progress line (simulated time, steps/s, live "
                                    "modules) every this much wall time while stepping; "
                                    "0 = never [s]", ge=0.0, le=3600.0)
    clock_period: float = _fixed(0.01, "publish /clock at the first step at least this "
                                 "much simulated time after the previous one; 0 = every step. "
                                 "/clock only drives the nodes' ROS time (stamps of "
                                 "diagnostics), the control uses the sample stamps, and each "
                                 "/clock message costs every use_sim_time node a callback [s]",
                                 ge=0.0, le=1.0)
    lockstep_fifo: bool = _fixed(False, "lockstep: run the stepping loop at SCHED_FIFO "
                                 "(latency.rt_priority) too, pausing lockstep_yield of the wall "
                                 "time for the other processes: about 1.5x the steps/s here, but "
                                 "a neighbour of a base module whose link was cut and healed "
                                 "raised a false flag in some runs (README, Limits); off: the "
                                 "loop at the normal policy, its DDS threads at FIFO [-]")
    lockstep_yield: float = _fixed(0.1, "lockstep_fifo: share of the wall time the stepping "
                                   "loop leaves to every other process, as a pause every 10 ms "
                                   "of stepping; 0 = never pauses (core/latency.py, Pacer) [-]",
                                   ge=0.0, le=0.9)
    latency: LatencyConfig = LatencyConfig()
    summary_file: str = _fixed("", "write the end-of-run summary (steps, counters, "
                               "reconfigurations) there as JSON, atomically; '' = only log it "
                               "[file]")

    def check_modules(self, names: tuple[str, ...]) -> None:
        """wait_for_modules must name modules of the scenario (``names``)."""
        unknown = [m for m in self.wait_for_modules if m not in names]
        if unknown:
            raise ConfigError(f"wait_for_modules: {', '.join(unknown)} not in the scenario "
                              f"({', '.join(names)})")


PARAMETERS: tuple[ParamSpec, ...] = tuple(parameter_specs(BridgeConfig))


def _sensor_spec(key: str, module: str) -> ParamSpec:
    fault = SENSOR_FAULTS[key]
    name = f"{key}.{module}"
    if fault.kind is bool:
        return spec(name, False, f"module {module}: {fault.description}, applied at the next "
                    "step")
    default = 1.0 if key == "torque_sensor_gain" else 0.0
    rule = {"gt" if fault.low_open else "ge": fault.low, "le": fault.high}
    return spec(name, default, f"module {module}: {fault.description}, applied at the next "
                "step", **rule)


def sensor_fault_of(name: str) -> tuple[str, str] | None:
    """(key, module) of a run-time sensor-fault parameter ``<key>.<module>``, else None."""
    key, _, module = name.partition(".")
    return (key, module) if key in SENSOR_FAULTS and module else None


def runtime_parameters(scenario: Scenario) -> tuple[ParamSpec, ...]:
    """The parameters settable while running: ``payload_mass``, ``fault.<module>`` and the
    sensor faults ``<key>.<module>`` (the scenario's event keys, e.g.
    ``torque_sensor_stuck.m2``). The defaults are the healthy values; the scenario's own
    gain and offset hold until such a parameter is set."""
    lo, hi = PAYLOAD_RANGE
    out = [spec("payload_mass", float(scenario.payload_mass),
                "tip payload mass, applied at the next step [kg]", ge=lo, le=hi)]
    out += [spec(f"{FAULT_PREFIX}{m}", 1.0, f"actuator effectiveness K_tau of module {m} "
                 "(1 healthy, 0 failed), applied at the next step [-]", ge=0.0, le=1.0)
            for m in scenario.names]
    out += [_sensor_spec(key, m) for m in scenario.names for key in SENSOR_FAULTS]
    return tuple(out)


def check_choice(entry: ParamSpec, value: object) -> str:
    """'' when ``value`` is allowed for ``entry``, else the reason."""
    try:
        check_value(entry.name, value, entry.kind, entry.meta)
    except ConfigError as exc:
        return str(exc)
    return ""
