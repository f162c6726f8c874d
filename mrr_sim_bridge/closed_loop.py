"""The closed loop every way of running a scenario shares: the step grid, the scenario's
events, and the plant side of one control period.

Each control period ``k`` of a scenario is, in this order and for every driver (the offline
runner :mod:`mrr_sim_bridge.runner`, the baselines' simulation
:mod:`mrr_sim_bridge.baselines.simulation` and the bridge's stepper
:mod:`mrr_sim_bridge.bridge_core`):

1. ``t_k = StepGrid.time(k)``: ``k dt`` after a round trip through a ROS stamp, the time a
   module reads from its sample (so offline and lockstep runs see bit-identical times);
2. the events due at ``t_k`` (:meth:`EventQueue.due`: the first control instant at or after
   the event's time, within ``EVENT_TOL_S``) are applied through :func:`apply_event`;
3. the plant's sensors are read and the modules compute their commands (the driver's part);
4. :func:`actuate`: the commands are applied and held over ``physics_rate / control_rate``
   physics steps.

:func:`run` is that loop for the drivers that compute the commands synchronously (offline
runner, baselines); the bridge drives the same pieces from its message callbacks.
"""
from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Sequence
from typing import Protocol

from tqdm import tqdm

from mrr_ftc_nodes.core import timebase
from mrr_sim_bridge.physics import ChainPlant, SensorSample
from mrr_sim_bridge.scenario import Event, Scenario

EVENT_TOL_S = 1e-9  # an event at t is due at the first control instant t_k >= t - EVENT_TOL_S
PROGRESS_EVERY = 1000  # steps between progress-bar updates


def step_count(duration: float, control_rate: float) -> int:
    """Control steps of a run: k = 0 .. round(duration * control_rate), both ends included."""
    return int(round(duration * control_rate)) + 1


class StepGrid:
    """The control instants of a scenario (optionally run for another ``duration``)."""

    def __init__(self, scenario: Scenario, duration: float | None = None):
        self.control_rate = scenario.control_rate
        self.dt = scenario.control_period
        self.substeps = scenario.substeps
        self.duration = float(duration) if duration else scenario.duration
        self.n_steps = step_count(self.duration, self.control_rate)

    def key(self, k: int) -> int:
        """Stamp of step k in whole nanoseconds (what travels in a ROS stamp)."""
        return timebase.to_ns(k * self.dt)

    def time(self, k: int) -> float:
        """t_k as a module reads it from the stamp of step k."""
        return timebase.ns_to_time(self.key(k))

    def on_grid(self, key: int) -> bool:
        """``key`` [ns] is the stamp of some step k >= 0."""
        k = round(key * 1e-9 * self.control_rate)
        return k >= 0 and self.key(k) == key


class EventQueue:
    """The scenario's timed events not yet applied, in time order."""

    def __init__(self, events: Iterable[Event]):
        self._pending = sorted(events, key=lambda ev: ev.t)

    def due(self, t: float) -> list[Event]:
        """Remove and return the events due at control instant ``t``."""
        n = 0
        while n < len(self._pending) and self._pending[n].t <= t + EVENT_TOL_S:
            n += 1
        due, self._pending = self._pending[:n], self._pending[n:]
        return due


class PlantChanges(Protocol):
    """What a scenario event can change, by module name."""

    def set_payload_mass(self, mass: float) -> None: ...

    def set_sensor_fault(self, module: str, key: str, value: float | bool) -> None: ...

    def set_actuator_effectiveness(self, module: str, value: float) -> None: ...


def apply_event(ev: Event, target: PlantChanges) -> None:
    """One scenario event on ``target``."""
    fault = ev.sensor_fault
    if ev.payload_mass is not None:
        target.set_payload_mass(ev.payload_mass)
    elif fault is not None:
        target.set_sensor_fault(ev.module, *fault)
    else:
        target.set_actuator_effectiveness(ev.module, ev.actuator_effectiveness)


class ChainChanges:
    """:class:`PlantChanges` on a plant whose modules are the scenario's, in order; keeps the
    true actuator effectiveness of each module (``k_true``) for the records."""

    def __init__(self, plant: ChainPlant, names: Sequence[str]):
        self.plant = plant
        self.index = {name: i for i, name in enumerate(names)}
        self.k_true = [1.0] * len(names)

    def set_payload_mass(self, mass: float) -> None:
        self.plant.set_payload_mass(mass)

    def set_sensor_fault(self, module: str, key: str, value: float | bool) -> None:
        self.plant.set_sensor_fault(self.index[module], key, value)

    def set_actuator_effectiveness(self, module: str, value: float) -> None:
        i = self.index[module]
        self.plant.set_actuator_effectiveness(i, value)
        self.k_true[i] = value


def build_plant(scenario: Scenario) -> ChainPlant:
    """The physics of a scenario, started on the desired trajectory at t = 0."""
    q0 = [m.trajectory(0.0)[0] for m in scenario.modules]
    qdot0 = [m.trajectory(0.0)[1] for m in scenario.modules]
    plant = ChainPlant([m.hardware for m in scenario.modules], gravity=scenario.gravity,
                       physics_dt=1.0 / scenario.physics_rate, seed=scenario.seed,
                       q0=q0, qdot0=qdot0)
    plant.set_payload_mass(scenario.payload_mass)
    return plant


def actuate(plant: ChainPlant, commands: Sequence[float], substeps: int) -> None:
    """Apply the commands and hold them over one control period of physics steps."""
    plant.apply_commands(commands)
    plant.advance(substeps)


# control(k, t_k, samples, k_true) -> the command of every module for the period from t_k;
# k_true: the true actuator effectiveness of every module (ground truth, for the records)
Control = Callable[[int, float, list[SensorSample], list[float]], Sequence[float]]


def run(scenario: Scenario, control: Control, *,
        on_step: Callable[[int, float], None] | None = None,
        progress: str | None = None) -> ChainChanges:
    """Run the closed loop of ``scenario`` with commands from ``control``; the plant is
    closed afterwards. ``on_step(k, t_k)`` is called after ``control`` of each step;
    ``progress`` is the description of a progress bar (None: no bar). Returns the plant
    changes, whose ``k_true`` is the effectiveness at the end."""
    grid = StepGrid(scenario)
    plant = build_plant(scenario)
    changes = ChainChanges(plant, scenario.names)
    events = EventQueue(scenario.events)
    bar = (tqdm(total=grid.n_steps, desc=progress, unit="step", mininterval=0.5, leave=False,
                disable=not sys.stderr.isatty())      # no '\r' frames in a log file
           if progress is not None else None)
    try:
        for k in range(grid.n_steps):
            t = grid.time(k)
            for ev in events.due(t):
                apply_event(ev, changes)
            commands = control(k, t, plant.read_sensors(), changes.k_true)
            if on_step is not None:
                on_step(k, t)
            actuate(plant, commands, grid.substeps)
            if bar is not None and k % PROGRESS_EVERY == 0:
                bar.update(min(PROGRESS_EVERY, grid.n_steps - bar.n))
    finally:
        if bar is not None:
            bar.close()
        plant.close()
    return changes
