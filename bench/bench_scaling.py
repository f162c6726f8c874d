"""How cost grows with chain length: ours (decentralised) vs the centralised baselines.

    .venv/bin/python bench/bench_scaling.py [--sizes 1 3 6 12 24] [--steps 2000] [--out DIR]

Chains of n modules are built from the module entries of config/scenarios/paper_sec5.yaml,
copied in turn (m1, m2, m3, m1, ...) and renamed m1..mn, no faults, 1 kHz control / 2 kHz
physics, every joint on the paper's trajectory. The links are scaled by 3/n (length, COM,
mass; inertia by (3/n)^3) so that every chain is a 3 m arm of the Section V mass: with
plain copies the 6- to 24-module arms (6-24 m long) need far more than the 300 N m torque
limit, every controller saturates and the closed loop is meaningless (and, without the
limit, ours diverges from n = 6 on). Rotors and gears are copied unchanged. The detector
thresholds are left as they are (they do not change the cost). The max tracking error of
each closed loop is printed next to its cost so a saturated or failing loop is visible.

Per n it prints and plots:

* per-module control-step cost [us]: our controller (eqs. 20-23) alone and the whole module
  core (controller, observer, detector, K_tau estimator) — each module runs on its own
  processor, so this is the per-processor load — against the centralised computed-torque
  controller and the centralised momentum observer, whose cost per control step is one
  computation for the whole chain (shown per step and divided by n). Timed by replaying
  the inputs recorded in a closed-loop run (best of 3 passes over ``--steps`` steps);
* offline simulation speed: simulated seconds per wall second of the whole closed loop
  (physics + all modules + recording) with our controller (``runner.run``, the default
  path) and with the computed-torque controller (``baselines.simulate``, our detector);
* the ROS lockstep step rate is measured by bench/bench_lockstep.py (the nodes issue).

Figures, not assertions: they depend on the machine (2 cores here) and its load.
"""
from __future__ import annotations

import argparse
import copy
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))   # the source tree, not an older installed copy

from mrr_ftc_nodes.core.module import JointModuleCore  # noqa: E402
from mrr_sim_bridge import baselines, runner, scenario  # noqa: E402


def chain_raw(n: int, duration: float, *, scale_links: bool = True,
              torque_limit: float | None = None) -> dict:
    """The n-module chain (see the module docstring)."""
    base = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    base.pop("thresholds_file", None)
    k = len(base["modules"]) / n if scale_links else 1.0
    modules = []
    for i in range(n):
        m = copy.deepcopy(base["modules"][i % len(base["modules"])])
        m["name"] = f"m{i + 1}"
        link = m["link"]
        link.update(mass=link["mass"] * k, length=link["length"] * k, com=link["com"] * k,
                    inertia=link["inertia"] * k ** 3)
        if torque_limit is not None:
            m.setdefault("controller", {})["torque_limit"] = torque_limit
        modules.append(m)
    base.update(name=f"chain_{n}", modules=modules, events=[], duration=float(duration))
    return base


def best_of(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure(n: int, steps: int) -> dict:
    sim_duration = max(0.5, min(3.0, 6.0 / n))
    scen = scenario.from_dict(chain_raw(n, max(sim_duration, steps / 1000.0)))
    dt = scen.control_period

    result = runner.run(scenario.from_dict(chain_raw(n, sim_duration)), plots=False)
    speed_ours = sim_duration / result.metrics["wall_time_s"]   # the loop, not the set-up
    err_ours = max(result.metrics[m]["max_abs_tracking_error_rad"] for m in result.scenario.names)

    ct_scen = scenario.from_dict(chain_raw(n, sim_duration))
    ct_trace = baselines.simulate(ct_scen, "computed_torque", detectors=("ours",))
    speed_ct = sim_duration / ct_trace.wall_time
    err_ct = float(np.max(np.abs(ct_trace.q - ct_trace.q_d)))

    trace = baselines.simulate(scen, "ours", detectors=("ours",))
    k = min(steps, trace.t.size)
    t = trace.t[:k].tolist()
    q, qdot = trace.q[:k].tolist(), trace.qdot[:k].tolist()
    tau_s, tau_c = trace.tau_s[:k].tolist(), trace.tau_c[:k].tolist()

    def ours_core():
        for i, m in enumerate(scen.modules):
            core = JointModuleCore(m.config, m.trajectory, dt)
            for j in range(k):
                core.step(t[j], q[j][i], qdot[j][i], tau_s[j][i])

    def ours_controller():
        for i, m in enumerate(scen.modules):
            core = JointModuleCore(m.config, m.trajectory, dt)
            ctrl, traj = core.controller, m.trajectory
            for j in range(k):
                ctrl.update(dt, q[j][i], qdot[j][i], tau_s[j][i], *traj(t[j]))

    model = baselines.ChainModel([m.hardware for m in scen.modules], gravity=scen.gravity,
                                 payload_mass=scen.payload_mass)
    ct = baselines.ComputedTorque(scen, model)
    nominal = [m.config.nominal for m in scen.modules]

    def computed_torque():
        for j in range(k):
            ct.commands(t[j], q[j], qdot[j])

    def momentum_observer():
        gmo = baselines.MomentumObserver(model, nominal)
        for j in range(k):
            gmo.update(dt, q[j], qdot[j], tau_c[j - 1] if j else tau_c[0])

    limit = scen.modules[0].config.controller.torque_limit
    saturated = any(np.any(np.abs(result.recorder.series(m, "tau_c")) >= limit)
                    for m in result.scenario.names)
    row = {
        "n": n, "saturated_ours": saturated,
        "ours_controller_us": 1e6 * best_of(ours_controller) / (k * n),
        "ours_core_us": 1e6 * best_of(ours_core) / (k * n),
        "ct_step_us": 1e6 * best_of(computed_torque) / k,
        "gmo_step_us": 1e6 * best_of(momentum_observer) / k,
        "speed_ours": speed_ours, "speed_ct": speed_ct,
        "max_err_ours_mrad": 1e3 * err_ours, "max_err_ct_mrad": 1e3 * err_ct,
        "sim_s": sim_duration,
    }
    model.close()
    row["ct_module_us"] = row["ct_step_us"] / n
    row["gmo_module_us"] = row["gmo_step_us"] / n
    return row


def growth(rows: list[dict], key: str) -> float:
    """Exponent b of cost ~ n^b fitted over the sizes >= 3 (log-log least squares)."""
    pts = [(r["n"], r[key]) for r in rows if r["n"] >= 3 and r[key] > 0]
    if len(pts) < 2:
        return float("nan")
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    n = [r["n"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    for key, label, style in (("ours_controller_us", "ours: controller, per module", "o-"),
                              ("ours_core_us", "ours: whole module core, per module", "s-"),
                              ("ct_step_us", "computed torque: per control step", "^--"),
                              ("ct_module_us", "computed torque: per step / n", "^:"),
                              ("gmo_step_us", "momentum observer: per step", "v--")):
        a.plot(n, [r[key] for r in rows], style, label=label)
    a.set(xscale="log", yscale="log", xlabel="modules n", ylabel="cost [µs]",
          title="control-step cost (1 kHz control)")
    a.set_xticks(n, [str(x) for x in n])
    a.grid(alpha=0.3, which="both")
    a.legend(fontsize=7)
    b.plot(n, [r["speed_ours"] for r in rows], "o-", label="ours (runner.run)")
    b.plot(n, [r["speed_ct"] for r in rows], "^--", label="computed torque")
    b.axhline(1.0, color="k", lw=0.8, ls=":", label="real time")
    b.set(xscale="log", yscale="log", xlabel="modules n", ylabel="simulated s per wall s",
          title="offline simulation speed (incl. 2 kHz physics)")
    b.set_xticks(n, [str(x) for x in n])
    b.grid(alpha=0.3, which="both")
    b.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 3, 6, 12, 24])
    parser.add_argument("--steps", type=int, default=2000, help="replayed control steps")
    parser.add_argument("--out", default=str(ROOT / "results/bench"))
    args = parser.parse_args(argv)
    rows = []
    for n in args.sizes:
        rows.append(measure(n, args.steps))
        print(f"  n = {n:2d} measured", flush=True)
    header = (f"{'n':>3} | {'ours ctrl':>9} | {'ours core':>9} | {'CT/step':>8} | "
              f"{'CT/mod':>7} | {'GMO/step':>8} | {'sim s/s ours':>12} | {'sim s/s CT':>10} | "
              f"{'max|e| ours':>11} | {'max|e| CT':>9} | ROS lockstep")
    print("\nper-module control-step cost [µs] (ours: on each module's own processor) vs the "
          "centralised baselines [µs per control step, and per module]; offline speed; "
          "max tracking error [mrad] over the speed run")
    print(header)
    print("-" * len(header))  # S: ours hit the torque limit in the speed run
    for r in rows:
        print(f"{r['n']:3d} | {r['ours_controller_us']:9.1f} | {r['ours_core_us']:9.1f} | "
              f"{r['ct_step_us']:8.1f} | {r['ct_module_us']:7.1f} | {r['gmo_step_us']:8.1f} | "
              f"{r['speed_ours']:12.2f} | {r['speed_ct']:10.2f} | "
              f"{r['max_err_ours_mrad']:9.3g}{' S' if r['saturated_ours'] else '  '} | "
              f"{r['max_err_ct_mrad']:9.3g} | "
              "see bench_lockstep.py")
    print("\ngrowth exponent b of cost ~ n^b (sizes >= 3): "
          f"ours core per module {growth(rows, 'ours_core_us'):.2f}, "
          f"computed torque per step {growth(rows, 'ct_step_us'):.2f}, "
          f"momentum observer per step {growth(rows, 'gmo_step_us'):.2f}, "
          f"offline wall per simulated s (ours) "
          f"{-growth([{**r, 'x': r['speed_ours']} for r in rows], 'x'):.2f}")
    path = Path(args.out) / "scaling.png"
    plot(rows, path)
    print(f"wrote {path}")
    return rows


if __name__ == "__main__":
    main()
