"""Offline closed loop: the physics and one :class:`JointModuleCore` per module, no ROS.

Data flows one way each control period: the plant's sensors -> each module's core, fed only
with that module's own sample -> the commands -> the plant, which holds them over
``physics_rate / control_rate`` physics steps. Events (faults, payload) are applied at the
first control instant at or after their time. The loop itself is
:func:`mrr_sim_bridge.closed_loop.run`; the ROS lockstep bridge drives the same pieces, which
is what the determinism test compares.

With a scenario's ``message_loss`` (:mod:`mrr_sim_bridge.loss`), a module whose measurement
of a step is lost does not step (its row repeats its last residual, flag and estimate) and
its actuator holds the last command; a lost command is held over as well.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mrr_ftc_nodes.core.module import JointModuleCore
from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge import closed_loop
from mrr_sim_bridge.closed_loop import StepGrid
from mrr_sim_bridge.loss import LossChannel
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
    statuses: list = field(default_factory=list)   # (t, [Status per module]), see run()


STATUS_PERIOD_S = 1.0    # module statuses kept this often: the nodes' heartbeat period


def build_cores(scenario: Scenario) -> list[JointModuleCore]:
    return [JointModuleCore(m.config, m.trajectory, scenario.control_period)
            for m in scenario.modules]


def thresholds_of(scenario: Scenario) -> dict[str, float]:
    """The configured residual thresholds (NaN for ``auto``: learned by the module)."""
    return {m.hardware.name: (math.nan if m.config.detector.auto
                              else m.config.detector.threshold) for m in scenario.modules}


def learned_thresholds(scenario: Scenario, cores: list[JointModuleCore]) -> dict[str, float]:
    """Each module's residual threshold away from stick as its detector holds it at the end
    of a run (the learned one with ``threshold: auto``; NaN if it never finished)."""
    return {n: c.detector.threshold for n, c in zip(scenario.names, cores, strict=True)}


def armed_after_of(scenario: Scenario) -> dict[str, float]:
    return {m.hardware.name: m.config.detector.arm_delay for m in scenario.modules}


def onsets_of(scenario: Scenario) -> dict[str, list[float]]:
    return {name: scenario.fault_onsets(name) for name in scenario.names}


def run(scenario: Scenario, out: Path | None = None, *, progress: bool = False,
        plots: bool = True, csv_rate: float = 200.0,
        on_step: Callable[[int, float], None] | None = None,
        keep_statuses: bool = False) -> RunResult:
    """Run a scenario offline; write metrics, time series and plots into ``out`` if given.
    With ``keep_statuses``, the modules' statuses (what their nodes put on ``/diagnostics``)
    are kept in ``statuses`` every ``STATUS_PERIOD_S`` and at each flag change, for the
    run's recording (:func:`mrr_sim_bridge.run_recording.write_mcap`).

    Scenarios with an ``evaluation`` block (a baseline controller or detector) are run by
    :func:`mrr_sim_bridge.baselines.run`; this is the decentralised scheme alone."""
    if scenario.evaluation is not None:
        raise ConfigError("evaluation: this scenario names a baseline; run it with "
                          "mrr_sim_bridge.baselines.run (mrr scenario does so)")
    cores = build_cores(scenario)
    names = scenario.names
    n_steps = StepGrid(scenario).n_steps
    rec = Recorder(names, n_steps)
    # each module's residual threshold at each step (raised near stick), as its record says
    tested = {n: np.full(n_steps, np.nan) for n in names}
    loss = LossChannel(scenario.message_loss, names)
    held = [0.0] * len(names)                  # command on each actuator
    last = [(0.0, 0.0, 1.0)] * len(names)      # residual, flag, k_hat of each module's last step
    statuses: list = []
    next_status = [0.0]

    def control(k: int, t: float, samples: list, k_true: list[float]) -> list[float]:
        drops = loss.draw()
        row = {}
        for i, (core, s) in enumerate(zip(cores, samples, strict=True)):
            lost = drops[names[i]]
            if lost.measurement:
                q_d = core.trajectory(t)[0]
            else:
                o = core.step(t, s.q, s.qdot, s.tau_s, held[i])   # as the encoder says
                q_d, last[i] = o.q_d, (o.residual, float(o.fault), o.k_hat)
                tested[names[i]][k] = core.detector.residual_threshold
                if not lost.command:
                    held[i] = o.tau_c
            row[names[i]] = (s.q, q_d, last[i][0], last[i][1], held[i], s.tau_s,
                             k_true[i], last[i][2])
        if keep_statuses:
            due = t >= next_status[0] - 1e-9
            flips = rec.size > 0 and any(rec.data[n]["fault"][rec.size - 1] != row[n][3]
                                         for n in names)
            if due or flips:
                statuses.append((t, [core.status() for core in cores]))
            if due:
                next_status[0] += STATUS_PERIOD_S
        rec.add(t, row, [s.qdot for s in samples])
        return list(held)

    wall0 = time.perf_counter()
    closed_loop.run(scenario, control, on_step=on_step,
                    progress=scenario.name if progress else None)
    wall = time.perf_counter() - wall0
    thresholds, onsets = learned_thresholds(scenario, cores), onsets_of(scenario)
    metrics = compute_metrics(rec, onsets=onsets, thresholds=thresholds,
                              duration=scenario.duration, control_rate=scenario.control_rate,
                              wall_time=wall, armed_after=armed_after_of(scenario),
                              extra={"scenario": scenario.name},
                              onset_kinds={n: [k for _, k in scenario.fault_onset_kinds(n)]
                                           for n in names},
                              classes={n: list(c.isolation.detections)
                                       for n, c in zip(names, cores, strict=True)},
                              threshold_series={n: v[:rec.size] for n, v in tested.items()})
    paths: list[Path] = []
    if out is not None:
        every = max(1, round(scenario.control_rate / csv_rate)) if csv_rate > 0 else 1
        paths = write_outputs(rec, metrics, Path(out), thresholds=thresholds, onsets=onsets,
                              title=scenario.name, csv_every=every, plots=plots)
    return RunResult(scenario, rec, metrics, cores, paths, statuses)
