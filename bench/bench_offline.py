"""Offline speed: Section V closed loop wall time, and the cost of each piece per step.

    make bench            (or .venv/bin/python bench/bench_offline.py [--repeat N])

Prints: wall time of the 60 s Section V run at 1 kHz (goal <= 2 s), and microseconds per
step of one module's core (controller + observer + detector + K_tau estimator + fault
isolation, and each part alone) and of the 3-link physics at the scenario's physics rate.
Figures, not assertions.
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from mrr_sim_bridge import closed_loop, runner, scenario

ROOT = Path(__file__).resolve().parents[1]


def best_of(repeat, fn):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def core_costs(scen, steps=20000):
    """us per call of each core piece, fed with a recorded closed-loop input stream."""
    result = runner.run(scenario.from_dict({**scen.raw, "duration": steps / scen.control_rate}))
    rec = result.recorder
    name = scen.names[0]
    t = rec.times
    q, tau_s = rec.series(name, "q"), rec.series(name, "tau_s")
    qdot = [0.0] + [float(q[k] - q[k - 1]) * scen.control_rate for k in range(1, t.size)]
    inputs = list(zip(t.tolist(), q.tolist(), qdot, tau_s.tolist(), strict=True))
    tau_c = rec.series(name, "tau_c").tolist()
    applied = [0.0, *tau_c[:-1]]                       # the command of the period before
    with_applied = [(*a, u) for a, u in zip(inputs, applied, strict=True)]
    cores = runner.build_cores(scen)
    core = cores[0]
    dt = scen.control_period
    out = {}
    t0 = time.perf_counter()
    for args in inputs:
        core.step(*args)
    out["module core step (all parts)"] = (time.perf_counter() - t0) / len(inputs)
    fresh = runner.build_cores(scen)[0]
    parts = {
        "  controller, eqs (20)-(23)": lambda a: fresh.controller.update(
            dt, a[1], a[2], a[3], *fresh.trajectory(a[0])),
        "  observer, eqs (34)-(38)": lambda a: fresh.observer.update(dt, a[2], a[3], 1.0),
        "  detector": lambda a: fresh.detector.update(a[0], 0.0),
        "  K_tau estimator": lambda a: fresh.health.update(dt, a[2], a[3], 1.0),
        "  fault isolation (signatures)": lambda a: fresh.isolation.observe(
            dt, a[1], a[2], a[3], a[4], a[2]),
    }
    for label, fn in parts.items():
        t0 = time.perf_counter()
        for args in with_applied:
            fn(args)
        out[label] = (time.perf_counter() - t0) / len(inputs)
    return out


def physics_cost(scen, steps=20000):
    plant = closed_loop.build_plant(scen)
    plant.apply_commands([10.0] * plant.n)
    t0 = time.perf_counter()
    plant.advance(steps)
    cost = (time.perf_counter() - t0) / steps
    plant.close()
    return cost


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scen = scenario.load(ROOT / "config/scenarios/paper_sec5.yaml")
    best, median = best_of(args.repeat, lambda: runner.run(scen, plots=False))
    print(f"Section V offline, {scen.duration:g} s simulated at {scen.control_rate:g} Hz "
          f"control / {scen.physics_rate:g} Hz physics, 3 modules:")
    print(f"  wall time: best {best:.2f} s, median {median:.2f} s of {args.repeat} "
          f"(goal <= 2 s); {scen.duration / best:.1f} simulated s per wall s")
    print("per step, us:")
    for label, cost in core_costs(scen).items():
        print(f"  {label:34} {1e6 * cost:7.1f}")
    print(f"  {'physics step, 3 links':34} {1e6 * physics_cost(scen):7.1f}  "
          f"(x{scen.substeps} per control step)")


if __name__ == "__main__":
    main()
