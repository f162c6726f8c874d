"""The campaign's plots: detection latency per detector, false alarms per detector and
controller, tracking RMS per controller (PNG, Agg)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from mrr_sim_bridge.campaign.jobs import AUTO, ENVELOPE, SHORT_LABEL
from mrr_sim_bridge.campaign.matrix import CONTROLLERS, DETECTORS, Matrix
from mrr_sim_bridge.report import save_figure


def write_plots(runs: list[dict], summary: list[dict], matrix: Matrix, out: Path) -> list[Path]:
    """Latency distributions, false-alarm counts and tracking RMS per method (Agg PNGs)."""
    import matplotlib  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    cells = [(s, r) for s in matrix.setups for r in matrix.rates
             if any(x["setup"] == s and x["rate"] == r for x in runs)]
    paths = []
    ncol = len(cells)

    fig, axes = plt.subplots(1, ncol, figsize=(4.2 * ncol, 4.0), squeeze=False)
    for ax, (s, rate) in zip(axes[0], cells, strict=True):
        data, labels = [], []
        for ctrl, d in [(AUTO, "ours"), (ENVELOPE, "ours"), *(("ours", d) for d in DETECTORS)]:
            lat = [1e3 * x["detectors"][d]["latency_s"] for x in runs
                   if x["setup"] == s and x["rate"] == rate and x["controller"] == ctrl
                   and x["kind"] == "fault" and x["detectors"][d]["latency_s"] is not None]
            n = sum(1 for x in runs if x["setup"] == s and x["rate"] == rate
                    and x["controller"] == ctrl and x["kind"] == "fault")
            if n:
                data.append(lat or [np.nan])
                labels.append(f"{SHORT_LABEL.get(ctrl, d)}\n{len(lat)}/{n}")
        for k, lat in enumerate(data):
            jitter = np.linspace(-0.15, 0.15, len(lat)) if len(lat) > 1 else [0.0]
            ax.scatter(k + 1 + np.asarray(jitter), lat, s=10, alpha=0.6)
        ax.boxplot([[v for v in x if np.isfinite(v)] or [np.nan] for x in data],
                   showfliers=False)
        ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7)
        ax.set_yscale("log")
        ax.set(title=f"{s} @ {rate:g} Hz", ylabel="detection latency [ms]")
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("Detection latency per detector (our controller; detected/faults)")
    paths.append(save_figure(fig, out / "latency.png"))

    fig, axes = plt.subplots(1, ncol, figsize=(4.6 * ncol, 4.6), squeeze=False)
    kinds = ("fault", *matrix.fault_free)
    for ax, (s, rate) in zip(axes[0], cells, strict=True):
        rows = [r for r in summary if r["setup"] == s and r["rate"] == rate]
        order = (*CONTROLLERS, AUTO, ENVELOPE)
        rows.sort(key=lambda r: (DETECTORS.index(r["detector"]),
                                 order.index(r["controller"])))
        bottom = np.zeros(len(rows))
        for kind in kinds:
            vals = np.array([r["false_alarms_by_kind"].get(kind, 0) for r in rows], float)
            ax.bar(range(len(rows)), vals, bottom=bottom,
                   label="before onset" if kind == "fault" else kind)
            bottom += vals
        ax.set_xticks(range(len(rows)), [f"{r['detector']} / {r['controller']}"
                                         for r in rows], fontsize=6, rotation=90)
        hours = max((r["fault_free_hours"] for r in rows), default=0.0)
        ax.set(title=f"{s} @ {rate:g} Hz ({60 * hours:.0f} fault-free min each)",
               ylabel="false-alarm episodes", ylim=(0, max(1.0, 1.15 * bottom.max())))
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("False alarms per detector / controller")
    paths.append(save_figure(fig, out / "false_alarms.png"))

    fig, axes = plt.subplots(1, ncol, figsize=(4.2 * ncol, 4.0), squeeze=False)
    for ax, (s, rate) in zip(axes[0], cells, strict=True):
        ctrls = [c for c in matrix.controllers
                 if any(x["controller"] == c and x["setup"] == s for x in runs)]
        for k, c in enumerate(ctrls):
            rs = [x for x in runs if x["setup"] == s and x["rate"] == rate
                  and x["controller"] == c and x["kind"] == "fault"]
            for off, key, colour in ((-0.18, "rms_before_rad", "C0"),
                                     (0.18, "rms_after_rad", "C3")):
                vals = [1e3 * x[key] for x in rs if x[key] is not None]
                if vals:
                    ax.boxplot([vals], positions=[k + off], widths=0.3, showfliers=False,
                               boxprops={"color": colour}, medianprops={"color": colour})
        ax.set_xticks(range(len(ctrls)), ctrls, fontsize=7)
        ax.set_yscale("log")
        ax.set(title=f"{s} @ {rate:g} Hz", ylabel="faulted joint RMS [mrad]")
        ax.plot([], [], color="C0", label="before onset")
        ax.plot([], [], color="C3", label="after onset")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3, which="both")
    fig.suptitle("Tracking RMS per controller")
    paths.append(save_figure(fig, out / "tracking_rms.png"))
    return paths
