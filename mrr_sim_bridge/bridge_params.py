"""The sim_bridge node's ROS parameters: the single place their defaults and rules are written."""
from __future__ import annotations

from dataclasses import dataclass

from mrr_sim_bridge.scenario import Scenario

MODES = ("lockstep", "realtime")
POLICIES = ("brake", "limp", "detach")


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter of the bridge: the single place its default and rules are written."""

    name: str
    default: object
    description: str
    read_only: bool = True
    low: float | None = None     # inclusive range (numbers)
    high: float | None = None
    choices: tuple[str, ...] = ()
    string_array: bool = False   # list of strings (its default is computed by the node)


PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("scenario", "", "path of the scenario YAML (hardware list, control_rate, "
              "physics_rate, gravity, seed, payload, events) [file]"),
    ParamSpec("mode", "lockstep", "'lockstep': step k+1 only after every live module "
              "answered step k (or step_timeout); 'realtime': fixed wall-clock rate "
              "control_rate * realtime_factor, latest commands applied [-]", choices=MODES),
    ParamSpec("detach_policy", "brake", "joint of a module whose node is not live: 'brake' "
              "(locked), 'limp' (zero motor torque), 'detach' (module and distal links "
              "removed from the chain) [-]", choices=POLICIES),
    ParamSpec("wait_for_modules", (), "modules whose nodes must be live before the first "
              "step; default: every module of the scenario [module names]",
              string_array=True),
    ParamSpec("start_timeout", 30.0, "longest wait for wait_for_modules, then start with the "
              "modules that are live; 0 = wait forever [s]", low=0.0, high=3600.0),
    ParamSpec("step_timeout", 0.5, "lockstep: wall-clock wait for a live module's command "
              "before it holds its last command and a miss is counted [s]", read_only=False,
              low=1e-3, high=60.0),
    ParamSpec("duration", 0.0, "simulated time to run, 0 = the scenario's duration [s]",
              low=0.0, high=86400.0),
    ParamSpec("realtime_factor", 1.0, "realtime mode: simulated seconds per wall-clock "
              "second [-]", low=0.01, high=100.0),
    ParamSpec("exit_on_done", False, "main() returns after the summary instead of staying up "
              "with the stepping stopped [-]"),
    ParamSpec("clock_period", 0.0, "publish /clock at the first step at least this much "
              "simulated time after the previous one; 0 = every step. /clock only drives "
              "the nodes' ROS time (stamps of diagnostics), the control uses the sample "
              "stamps, and each /clock message costs every use_sim_time node a callback [s]",
              low=0.0, high=1.0),
    ParamSpec("summary_file", "", "write the end-of-run summary (steps, counters, "
              "reconfigurations) there as JSON, atomically; '' = only log it [file]"),
)
FAULT_PREFIX = "fault."
PAYLOAD_RANGE = (0.0, 1000.0)


def runtime_parameters(scenario: Scenario) -> tuple[ParamSpec, ...]:
    """The parameters settable while running: ``payload_mass`` and ``fault.<module>``."""
    out = [ParamSpec("payload_mass", float(scenario.payload_mass),
                     "tip payload mass, applied at the next step [kg]", read_only=False,
                     low=PAYLOAD_RANGE[0], high=PAYLOAD_RANGE[1])]
    out += [ParamSpec(f"{FAULT_PREFIX}{m}", 1.0,
                      f"actuator effectiveness K_tau of module {m} (1 healthy, 0 failed), "
                      "applied at the next step [-]", read_only=False, low=0.0, high=1.0)
            for m in scenario.names]
    return tuple(out)


def check_choice(spec: ParamSpec, value: object) -> str:
    """'' when ``value`` is allowed for ``spec``, else the reason."""
    if spec.choices and value not in spec.choices:
        return f"{spec.name}: must be one of {', '.join(spec.choices)}, got {value!r}"
    return ""
