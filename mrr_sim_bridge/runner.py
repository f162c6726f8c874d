"""Offline closed loop: the physics and one :class:`JointModuleCore` per module, no ROS.

Data flows one way each control period: the plant's sensors -> each module's core, fed only
with that module's own sample -> the commands -> the plant, which holds them over
``physics_rate / control_rate`` physics steps. Events (faults, payload) are applied at the
first control instant at or after their time. The ROS lockstep mode reproduces this loop
exactly, which is what the determinism test compares.

With a scenario's ``message_loss`` (:mod:`mrr_sim_bridge.loss`), a module whose measurement
of a step is lost does not step (its row repeats its last residual, flag and estimate) and
its actuator holds the last command; a lost command is held over as well.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mrr_ftc_nodes.core.module import JointModuleCore
from mrr_ftc_nodes.core.timebase import stamp_time
from mrr_sim_bridge.loss import LossChannel
from mrr_sim_bridge.physics.chain import ChainPlant
from mrr_sim_bridge.report import Recorder, compute_metrics, write_outputs
from mrr_sim_bridge.scenario import Scenario


@dataclass
class RunResult:
    """A finished offline run."""

    scenario: Scenario
    recorder: Recorder
    metrics: dict
    cores: list[JointModuleCore]
    paths: list[Path]


def build_plant(scenario: Scenario) -> ChainPlant:
    """The physics of a scenario, started on the desired trajectory at t = 0."""
    q0 = [m.trajectory(0.0)[0] for m in scenario.modules]
    qdot0 = [m.trajectory(0.0)[1] for m in scenario.modules]
    plant = ChainPlant([m.hardware for m in scenario.modules], gravity=scenario.gravity,
                       physics_dt=1.0 / scenario.physics_rate, seed=scenario.seed,
                       q0=q0, qdot0=qdot0)
    plant.set_payload_mass(scenario.payload_mass)
    return plant


def apply_event(plant, ev, index: dict[str, int], k_true: list[float]) -> None:
    """One scenario event on the plant; ``k_true`` follows the actuator effectiveness."""
    if ev.payload_mass is not None:
        plant.set_payload_mass(ev.payload_mass)
    elif ev.torque_sensor_offset is not None:
        plant.set_torque_sensor_offset(index[ev.module], ev.torque_sensor_offset)
    else:
        i = index[ev.module]
        plant.set_actuator_effectiveness(i, ev.actuator_effectiveness)
        k_true[i] = ev.actuator_effectiveness


def build_cores(scenario: Scenario) -> list[JointModuleCore]:
    return [JointModuleCore(m.config, m.trajectory, scenario.control_period)
            for m in scenario.modules]


def thresholds_of(scenario: Scenario) -> dict[str, float]:
    return {m.hardware.name: m.config.detector.threshold for m in scenario.modules}


def armed_after_of(scenario: Scenario) -> dict[str, float]:
    return {m.hardware.name: m.config.detector.arm_delay for m in scenario.modules}


def onsets_of(scenario: Scenario) -> dict[str, list[float]]:
    return {name: scenario.fault_onsets(name) for name in scenario.names}


def run(scenario: Scenario, out: Path | None = None, *, progress: bool = False,
        plots: bool = True, csv_rate: float = 200.0,
        on_step: Callable[[int, float], None] | None = None) -> RunResult:
    """Run a scenario offline; write metrics, time series and plots into ``out`` if given.

    A scenario with an ``evaluation`` block (a baseline controller or detector) is run by
    :func:`mrr_sim_bridge.baselines.run` instead, with the same outputs."""
    if scenario.evaluation is not None:
        from mrr_sim_bridge import baselines

        return baselines.run(scenario, out, progress=progress, plots=plots,
                             csv_rate=csv_rate, on_step=on_step)
    plant = build_plant(scenario)
    cores = build_cores(scenario)
    names = scenario.names
    n_steps = int(round(scenario.duration * scenario.control_rate)) + 1
    rec = Recorder(names, n_steps)
    k_true = [1.0] * len(names)
    index = {name: i for i, name in enumerate(names)}
    pending = list(scenario.events)
    dt = scenario.control_period
    substeps = scenario.substeps
    loss = LossChannel(scenario.message_loss, names)
    held = [0.0] * len(names)                  # command on each actuator
    last = [(0.0, 0.0, 1.0)] * len(names)      # residual, flag, k_hat of each module's last step
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, desc=scenario.name, unit="step", mininterval=0.5,
                   leave=False)
    wall0 = time.perf_counter()
    try:
        for k in range(n_steps):
            t = stamp_time(k * dt)     # bit-identical to what a module reads from a stamp
            while pending and pending[0].t <= t + 1e-9:
                apply_event(plant, pending.pop(0), index, k_true)
            samples = plant.read_sensors()
            drops = loss.draw()
            row = {}
            for i, (core, s) in enumerate(zip(cores, samples, strict=True)):
                lost = drops[names[i]]
                if lost.measurement:
                    q_d = core.trajectory(t)[0]
                else:
                    o = core.step(t, s.q, s.qdot, s.tau_s)
                    q_d, last[i] = o.q_d, (o.residual, float(o.fault), o.k_hat)
                    if not lost.command:
                        held[i] = o.tau_c
                row[names[i]] = (s.q, q_d, last[i][0], last[i][1], held[i], s.tau_s,
                                 k_true[i], last[i][2])
            rec.add(t, row)
            if on_step is not None:
                on_step(k, t)
            plant.apply_commands(list(held))
            plant.advance(substeps)
            if bar is not None and k % 1000 == 0:
                bar.update(min(1000, n_steps - bar.n))
    finally:
        if bar is not None:
            bar.close()
        plant.close()
    wall = time.perf_counter() - wall0
    thresholds, onsets = thresholds_of(scenario), onsets_of(scenario)
    metrics = compute_metrics(rec, onsets=onsets, thresholds=thresholds,
                              duration=scenario.duration, control_rate=scenario.control_rate,
                              wall_time=wall, armed_after=armed_after_of(scenario),
                              extra={"scenario": scenario.name})
    paths: list[Path] = []
    if out is not None:
        every = max(1, round(scenario.control_rate / csv_rate)) if csv_rate > 0 else 1
        paths = write_outputs(rec, metrics, Path(out), thresholds=thresholds, onsets=onsets,
                              title=scenario.name, csv_every=every, plots=plots)
    return RunResult(scenario, rec, metrics, cores, paths)
