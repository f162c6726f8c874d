"""Recording a run, its metrics (``metrics.json`` contract), ``timeseries.csv`` and plots.

The offline runner and the ROS demo both fill a :class:`Recorder` sample by sample and hand
it to :func:`compute_metrics` and :func:`write_outputs`, so both produce the same files.
"""
from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

RESERVED_KEYS = ("duration_s", "control_rate_hz", "wall_time_s", "scenario")
CHANNELS = ("q", "q_d", "residual", "fault", "tau_c", "tau_s", "k_true", "k_hat")
# measured velocity: kept for recordings (the encoder topic of an MCAP file), not in the CSV
QDOT = "qdot"
FALSE_ALARM_WINDOW_S = 1.0


class Recorder:
    """Preallocated per-control-step arrays of every module's channels (and of the
    measured velocity :data:`QDOT`, NaN unless given)."""

    def __init__(self, names: Sequence[str], capacity: int):
        self.names = tuple(names)
        self.t = np.full(capacity, np.nan)
        self.data = {name: {ch: np.full(capacity, np.nan) for ch in (*CHANNELS, QDOT)}
                     for name in self.names}
        self.size = 0

    def add(self, t: float, values: dict[str, Sequence[float]],
            qdot: Sequence[float] | None = None) -> None:
        """Append one sample: ``values[name]`` in :data:`CHANNELS` order; ``qdot``: the
        measured velocity of every module, in ``names`` order."""
        k = self.size
        if k >= self.t.size:
            self._grow()
        self.t[k] = t
        for name, row in values.items():
            channels = self.data[name]
            for ch, v in zip(CHANNELS, row, strict=True):
                channels[ch][k] = v
        if qdot is not None:
            for name, v in zip(self.names, qdot, strict=True):
                self.data[name][QDOT][k] = v
        self.size = k + 1

    def _grow(self) -> None:
        extra = max(1024, self.t.size)
        self.t = np.concatenate([self.t, np.full(extra, np.nan)])
        for channels in self.data.values():
            for ch in (*CHANNELS, QDOT):
                channels[ch] = np.concatenate([channels[ch], np.full(extra, np.nan)])

    def series(self, name: str, channel: str) -> np.ndarray:
        return self.data[name][channel][:self.size]

    @property
    def times(self) -> np.ndarray:
        return self.t[:self.size]


def _rising_edges(t: np.ndarray, flag: np.ndarray) -> list[float]:
    """Times where the flag goes up; samples without a value (NaN: a step the module did not
    answer) are skipped, so a gap neither clears nor raises the flag."""
    known = np.isfinite(flag)
    t, f = t[known], flag[known] > 0.5
    edges = np.flatnonzero(f[1:] & ~f[:-1]) + 1
    out = [float(t[i]) for i in edges]
    if f.size and f[0]:
        out.insert(0, float(t[0]))
    return out


def _last_finite(x: np.ndarray) -> float | None:
    finite = x[np.isfinite(x)]
    return float(finite[-1]) if finite.size else None


def _max_abs(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(np.abs(x))) if x.size else None


def compute_metrics(rec: Recorder, *, onsets: dict[str, list[float]],
                    thresholds: dict[str, float], duration: float, control_rate: float,
                    wall_time: float, armed_after: dict[str, float] | None = None,
                    extra: dict | None = None,
                    onset_kinds: dict[str, list[str]] | None = None,
                    classes: dict[str, list[tuple[float, str]]] | None = None,
                    threshold_series: dict[str, np.ndarray] | None = None) -> dict:
    """The ``metrics.json`` mapping for a recorded run.

    ``max_abs_residual_before_first_fault_rad_s`` (and ``residual_margin``, threshold over
    it) is taken over the samples where the module's detector is armed, i.e. from
    ``armed_after[name]`` seconds on, up to the first fault onset on any module. Where
    ``threshold_series[name]`` gives the module's residual threshold at every sample (an
    envelope raised near stick), ``residual_margin`` is the smallest ratio of that to |e|
    over the same samples.
    ``onset_kinds[name]``: the true class of each onset (``fault_onset_kinds``);
    ``classes[name]``: the module's own (time, class) of each detection, matched to
    ``detections_s`` within half a control period (``detection_classes``, 'unknown' where
    the module named none). ``false_alarms``: the rising edges of the module's flag that
    are neither the first one after one of its onsets (that one is the onset's detection,
    however late: ``detection_latency_s``) nor within ``FALSE_ALARM_WINDOW_S`` after one.
    """
    armed_after = armed_after or {}
    t = rec.times
    first_fault = min((o for v in onsets.values() for o in v), default=np.inf)
    result: dict = {"duration_s": duration, "control_rate_hz": control_rate,
                    "wall_time_s": wall_time}
    for name in rec.names:
        err = rec.series(name, "q") - rec.series(name, "q_d")
        residual = rec.series(name, "residual")
        detections = _rising_edges(t, rec.series(name, "fault"))
        mod_onsets = onsets.get(name, [])
        latencies, matched = [], set()
        for i, onset in enumerate(mod_onsets):
            end = mod_onsets[i + 1] if i + 1 < len(mod_onsets) else np.inf
            hit = [d for d in detections if onset <= d < end]
            latencies.append(hit[0] - onset if hit else None)
            matched.update(hit[:1])
        # the detection of an onset, however late, is counted once: as its latency
        false_alarms = sum(1 for d in detections if d not in matched and not any(
            o <= d <= o + FALSE_ALARM_WINDOW_S for o in mod_onsets))
        judged = (t < first_fault) & (t >= armed_after.get(name, 0.0))
        before = residual[judged]
        max_before = _max_abs(before)
        margin = (thresholds[name] / max_before) if max_before else None
        series = (threshold_series or {}).get(name)
        if series is not None and max_before:
            e, thr = np.abs(before), series[judged]
            keep = np.isfinite(e) & np.isfinite(thr) & (e > 0.0)
            margin = float(np.min(thr[keep] / e[keep])) if keep.any() else None
        k_hat, k_true = rec.series(name, "k_hat"), rec.series(name, "k_true")
        k_err_5s = []
        for onset in mod_onsets:
            idx = np.searchsorted(t, onset + 5.0)
            err_5s = abs(k_hat[idx] - k_true[idx]) if idx < t.size else math.nan
            k_err_5s.append(float(err_5s) if math.isfinite(err_5s) else None)
        threshold = thresholds[name]
        finite_err = err[np.isfinite(err)]
        result[name] = {
            "max_abs_tracking_error_rad": _max_abs(err),
            "rms_tracking_error_rad": (float(np.sqrt(np.mean(finite_err ** 2)))
                                       if finite_err.size else None),
            "max_abs_tracking_error_before_first_fault_rad": _max_abs(err[t < first_fault]),
            "max_abs_tracking_error_last_10s_rad": _max_abs(err[t >= t[-1] - 10.0]),
            "max_abs_tracking_error_last_5s_rad": _max_abs(err[t >= t[-1] - 5.0]),
            "threshold_rad_s": threshold,
            "max_abs_residual_before_first_fault_rad_s": max_before,
            "residual_margin": margin,
            "fault_onsets_s": mod_onsets,
            "detections_s": detections,
            "detection_latency_s": latencies,
            "false_alarms": false_alarms,
            "actuator_effectiveness_estimate_final": _last_finite(k_hat),
            "actuator_effectiveness_error_5s_after_onsets": k_err_5s,
        }
        if onset_kinds is not None:
            result[name]["fault_onset_kinds"] = list(onset_kinds.get(name, []))
        if classes is not None:
            own = classes.get(name, [])
            tol = 0.5 / control_rate
            result[name]["detection_classes"] = [
                next((c for tc, c in own if abs(tc - d) <= tol), "unknown") for d in detections]
    if extra:
        result.update(extra)
    return result


def write_timeseries(rec: Recorder, path: Path, every: int = 1) -> None:
    """``timeseries.csv``: a ``t`` column and ``<name>.<channel>`` columns."""
    header = ["t"] + [f"{n}.{ch}" for n in rec.names for ch in CHANNELS]
    cols = [rec.times] + [rec.series(n, ch) for n in rec.names for ch in CHANNELS]
    table = np.column_stack(cols)[::max(1, every)]
    with path.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows([f"{v:.9g}" for v in row] for row in table)


def save_figure(fig, path: Path) -> Path:
    """Lay out, write as PNG and close a matplotlib figure; return its path."""
    import matplotlib.pyplot as plt  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_plots(rec: Recorder, out: Path, thresholds: dict[str, float],
                onsets: dict[str, list[float]], title: str) -> list[Path]:
    """Analogues of the paper's figures: tracking error, residual vs threshold, K_tau."""
    import matplotlib  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 (matplotlib is heavy: loaded only to plot)

    t = rec.times
    paths = []
    fig, ax = plt.subplots(figsize=(8, 4))
    for name in rec.names:
        ax.plot(t, 1e3 * (rec.series(name, "q") - rec.series(name, "q_d")), lw=0.8, label=name)
    ax.set(xlabel="time [s]", ylabel="tracking error q - q_d [mrad]",
           title=f"{title}: tracking errors (cf. Figs. 2, 6)")
    ax.grid(alpha=0.3)
    ax.legend()
    paths.append(save_figure(fig, out / "tracking_error.png"))

    n = len(rec.names)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.4 * n + 0.6), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], rec.names, strict=True):
        ax.plot(t, rec.series(name, "residual"), lw=0.8, label="residual e = v - qdot")
        thr = thresholds[name]
        ax.axhline(thr, color="r", ls="--", lw=0.8, label=f"threshold {thr:.4g}")
        ax.axhline(-thr, color="r", ls="--", lw=0.8)
        for o in onsets.get(name, []):
            ax.axvline(o, color="k", ls=":", lw=0.8)
        fault = rec.series(name, "fault")
        ax.fill_between(t, 0, 1, where=fault > 0.5, color="orange", alpha=0.15,
                        transform=ax.get_xaxis_transform(), label="fault flag")
        ax.set_ylabel(f"{name} [rad/s]")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=7)
    axes[0, 0].set_title(f"{title}: velocity-observer residuals (cf. Figs. 3, 4, 7)")
    axes[-1, 0].set_xlabel("time [s]")
    paths.append(save_figure(fig, out / "residuals.png"))

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for name in rec.names:
        line, = ax.plot(t, rec.series(name, "k_hat"), lw=0.9, label=f"{name} estimate")
        ax.plot(t, rec.series(name, "k_true"), lw=0.8, ls="--", color=line.get_color(),
                label=f"{name} true")
    ax.set(xlabel="time [s]", ylabel="K_tau [-]", ylim=(-0.05, 1.3),
           title=f"{title}: actuator effectiveness (health)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    paths.append(save_figure(fig, out / "health.png"))
    return paths


def write_outputs(rec: Recorder, metrics: dict, out: Path, *, thresholds: dict[str, float],
                  onsets: dict[str, list[float]], title: str, csv_every: int = 1,
                  plots: bool = True) -> list[Path]:
    """Write metrics.json, timeseries.csv and the plots into ``out``; return the paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "metrics.json", out / "timeseries.csv"]
    paths[0].write_text(json.dumps(metrics, indent=2) + "\n")
    write_timeseries(rec, paths[1], csv_every)
    if plots:
        paths += write_plots(rec, out, thresholds, onsets, title)
    return paths
