"""The closed loop with a baseline plugged in, and the runner for scenarios that name one.

:func:`simulate` runs :func:`mrr_sim_bridge.closed_loop.run` with one controller for the
chain and any set of passive detectors watching it (each gets every sample and the commands
applied over the period that ended); :func:`run` is the offline runner's output (metrics,
time series, plots) for a scenario with an ``evaluation`` block.
"""
from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrr_ftc_nodes.core.module import JointModuleCore
from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge import closed_loop, runner
from mrr_sim_bridge.baselines.controllers import (
    ComputedTorque,
    HeldCommand,
    PIDController,
    frozen_config,
)
from mrr_sim_bridge.baselines.detectors import MomentumObserver, PaperObserver, latched_flag
from mrr_sim_bridge.baselines.method import CONTROLLERS, DETECTORS, UNITS, Method
from mrr_sim_bridge.physics.chain_model import ChainModel
from mrr_sim_bridge.report import QDOT, Recorder, compute_metrics, write_outputs
from mrr_sim_bridge.scenario import Scenario


@dataclass
class Trace:
    """Arrays of one run (rows = control steps, columns = modules)."""

    names: tuple[str, ...]
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    q_d: np.ndarray
    tau_c: np.ndarray
    tau_s: np.ndarray
    k_true: np.ndarray
    k_hat: np.ndarray
    ours_fault: np.ndarray
    residuals: dict[str, np.ndarray]
    wall_time: float
    cores: list[JointModuleCore]
    statistic: np.ndarray | None = None   # our detector's normalised test, flag above 1


def build_cores(scenario: Scenario, controller: str, pid_integral_gain: float | None = None
                ) -> tuple[list[JointModuleCore], list[HeldCommand]]:
    """One module core per module with the controller of the baseline plugged in; for the
    centralised computed torque, the held commands that stand in for the modules'
    controllers (empty otherwise)."""
    cores, held = [], []
    for m in scenario.modules:
        config = frozen_config(m.config) if controller == "pd" else m.config
        plugged = None
        if controller == "pid":
            plugged = PIDController(m.config, pid_integral_gain)
        elif controller == "computed_torque":
            plugged = HeldCommand(m.config)
            held.append(plugged)
        cores.append(JointModuleCore(config, m.trajectory, scenario.control_period, plugged))
    return cores, held


def _check(controller: str, detectors: Sequence[str]) -> None:
    if controller not in CONTROLLERS:
        raise ConfigError(f"controller: must be one of {', '.join(CONTROLLERS)}, "
                          f"got {controller!r}")
    unknown = [d for d in detectors if d not in DETECTORS]
    if unknown:
        raise ConfigError(f"detector: must be one of {', '.join(DETECTORS)}, got {unknown[0]!r}")


def simulate(scenario: Scenario, controller: str = "ours", *,
             detectors: Sequence[str] = DETECTORS, method: Method | None = None,
             on_step: Callable[[int, float], None] | None = None,
             progress: str | None = None) -> Trace:
    """Run the closed loop with ``controller`` and record every requested detector's residual.

    Passive detectors get each sample and the commands applied over the period that ended.
    ``progress``: description of a progress bar (None: none)."""
    method = method or Method(controller=controller)
    _check(controller, detectors)
    n = len(scenario.names)
    cores, held = build_cores(scenario, controller, method.pid_integral_gain)
    need_model = controller == "computed_torque" or "gmo" in detectors
    model = (ChainModel([m.hardware for m in scenario.modules], gravity=scenario.gravity,
                        payload_mass=scenario.payload_mass) if need_model else None)
    ct = (ComputedTorque(scenario, model, method.computed_torque_bandwidth)
          if controller == "computed_torque" else None)
    paper = ([PaperObserver(m.config) for m in scenario.modules]
             if "paper_observer" in detectors else None)
    gmo = (MomentumObserver(model, [m.config.nominal for m in scenario.modules],
                            method.gmo_gain) if "gmo" in detectors else None)
    want_te = "tracking_error" in detectors
    dt = scenario.control_period
    applied = [0.0] * n
    rows: list[tuple] = []
    r_paper: list[list[float]] = []
    r_gmo: list[list[float]] = []
    r_te: list[list[float]] = []
    rng_n = range(n)

    def control(k: int, t: float, samples: list, k_true: list[float]) -> list[float]:
        nonlocal applied
        if ct is not None:
            taus = ct.commands(t, [s.q for s in samples], [s.qdot for s in samples])
            for h, tau, sat in zip(held, taus, ct.saturated, strict=True):
                h.hold(tau, sat)
        outs = [core.step(t, s.q, s.qdot, s.tau_s) for core, s in zip(cores, samples,
                                                                       strict=True)]
        commands = [o.tau_c for o in outs]
        if paper is not None:
            r_paper.append([paper[i].update(dt, samples[i].qdot, samples[i].tau_s,
                                            applied[i]) for i in rng_n])
        if gmo is not None:
            r_gmo.append(gmo.update(dt, [s.q for s in samples], [s.qdot for s in samples],
                                    applied))
        if want_te:
            r_te.append([samples[i].q - outs[i].q_d for i in rng_n])
        rows.append((t, [s.q for s in samples], [o.q_d for o in outs], commands,
                     [s.tau_s for s in samples], list(k_true), [o.k_hat for o in outs],
                     [o.residual for o in outs], [float(o.fault) for o in outs],
                     [s.qdot for s in samples], [c.detector.statistic for c in cores]))
        applied = commands
        return commands

    wall0 = time.perf_counter()
    try:
        closed_loop.run(scenario, control, on_step=on_step, progress=progress)
    finally:
        if model is not None:
            model.close()
    wall = time.perf_counter() - wall0
    cols = list(zip(*rows, strict=True))
    arr = [np.asarray(c, dtype=float) for c in cols]
    residuals = {}
    if "ours" in detectors:
        residuals["ours"] = arr[7]
    if paper is not None:
        residuals["paper_observer"] = np.asarray(r_paper)
    if want_te:
        residuals["tracking_error"] = np.asarray(r_te)
    if gmo is not None:
        residuals["gmo"] = np.asarray(r_gmo)
    return Trace(scenario.names, arr[0], arr[1], arr[9], arr[2], arr[3], arr[4], arr[5],
                 arr[6], arr[8], residuals, wall, cores, arr[10])


def thresholds_for(scenario: Scenario, method: Method) -> dict[str, float]:
    """Per-module thresholds of the method's detector: the modules' own for ours, else the
    evaluation block's (each module required)."""
    names = scenario.names
    if method.detector == "ours":
        return runner.thresholds_of(scenario)
    given = dict(method.thresholds or {})
    missing = [nm for nm in names if nm not in given]
    extra = sorted(set(given) - set(names))
    if extra:
        raise ConfigError(f"evaluation.thresholds: {extra[0]!r} is not a module of the "
                          f"scenario ({', '.join(names)})")
    if missing:
        raise ConfigError(f"evaluation.thresholds.{missing[0]}: required for detector "
                          f"{method.detector} (unit {UNITS[method.detector]}; `mrr campaign`"
                          " reports calibrated values)")
    return {nm: float(given[nm]) for nm in names}


def trace_recorder(trace: Trace, residual: np.ndarray, fault: np.ndarray) -> Recorder:
    """A closed loop's trace as a :class:`~mrr_sim_bridge.report.Recorder`, with one
    detector's ``residual`` and ``fault`` flag (arrays steps x modules)."""
    rec = Recorder(trace.names, trace.t.size)
    for i, name in enumerate(trace.names):
        ch = rec.data[name]
        for key, values in (("q", trace.q[:, i]), ("q_d", trace.q_d[:, i]),
                            ("residual", residual[:, i]), ("fault", fault[:, i]),
                            ("tau_c", trace.tau_c[:, i]), ("tau_s", trace.tau_s[:, i]),
                            ("k_true", trace.k_true[:, i]), ("k_hat", trace.k_hat[:, i]),
                            (QDOT, trace.qdot[:, i])):
            ch[key][:] = values
    rec.t[:] = trace.t
    rec.size = trace.t.size
    return rec


def run(scenario: Scenario, out: Path | None = None, *, progress: bool = False,
        plots: bool = True, csv_rate: float = 200.0,
        on_step: Callable[[int, float], None] | None = None) -> runner.RunResult:
    """:func:`mrr_sim_bridge.runner.run` for a scenario with an ``evaluation`` block: the
    chosen controller closes the loop, the chosen detector's residual and latched flag fill
    ``residual``/``fault``."""
    method = Method.of(scenario)
    names = scenario.names
    thresholds = thresholds_for(scenario, method)
    title = f"{scenario.name} [{method.controller}/{method.detector}]"
    trace = simulate(scenario, method.controller, detectors=(method.detector,),
                     method=method, on_step=on_step, progress=title if progress else None)
    if method.detector == "ours":
        thresholds = runner.learned_thresholds(scenario, trace.cores)
    armed_after = runner.armed_after_of(scenario)
    residual = trace.residuals[method.detector]
    fault = np.column_stack([
        trace.ours_fault[:, i] if method.detector == "ours" else
        latched_flag(trace.t, residual[:, i], thresholds[name], armed_after[name])
        for i, name in enumerate(names)])
    rec = trace_recorder(trace, residual, fault)
    onsets = runner.onsets_of(scenario)
    metrics = compute_metrics(rec, onsets=onsets, thresholds=thresholds,
                              duration=scenario.duration, control_rate=scenario.control_rate,
                              wall_time=trace.wall_time, armed_after=armed_after,
                              extra={"scenario": scenario.name,
                                     "controller": method.controller,
                                     "detector": method.detector,
                                     "residual_unit": UNITS[method.detector]})
    paths: list[Path] = []
    if out is not None:
        every = max(1, round(scenario.control_rate / csv_rate)) if csv_rate > 0 else 1
        paths = write_outputs(rec, metrics, Path(out), thresholds=thresholds, onsets=onsets,
                              title=title, csv_every=every, plots=plots)
    return runner.RunResult(scenario, rec, metrics, trace.cores, paths)
