"""The campaign's report: headline tables, the findings (where a baseline beats ours and
where ours is ahead) and the markdown of ``report.md``."""
from __future__ import annotations

from mrr_ftc_nodes.core.params import LAM_DT_MARGINAL, ControllerConfig
from mrr_sim_bridge.campaign import chains
from mrr_sim_bridge.campaign.jobs import AUTO, ENVELOPE, NORMALISED, SHORT_LABEL
from mrr_sim_bridge.campaign.matrix import DETECTORS, FULL, QUICK, SETUPS, TITLES, Matrix
from mrr_sim_bridge.campaign.statistics import STRONG

OURS_AUTO = "ours, self-commissioned (threshold: auto)"
OURS_ENVELOPE = "ours, calibrated envelope (mrr calibrate)"
OURS_CALIBRATED = "ours, calibrated threshold (paper's test)"


def method_rows(summary: list[dict], setup: str, rate: float) -> list[tuple[str, dict]]:
    """The headline's methods: ours self-commissioned (the reference of the findings),
    with the calibrated envelope and with the paper's calibrated threshold, our controller
    with each baseline detector, each baseline controller with our (calibrated) detector, and
    the fully centralised pair."""
    cell = {(r["controller"], r["detector"]): r for r in summary
            if r["setup"] == setup and r["rate"] == rate}
    out = []
    for label, key in ((OURS_AUTO, (AUTO, "ours")), (OURS_ENVELOPE, (ENVELOPE, "ours")),
                       (OURS_CALIBRATED, ("ours", "ours")),
                       ("paper observer (sign, Euler)", ("ours", "paper_observer")),
                       ("tracking-error threshold", ("ours", "tracking_error")),
                       ("GMO (centralised)", ("ours", "gmo")),
                       ("PD, eq. (21) w/o adaptation", ("pd", "ours")),
                       ("PID", ("pid", "ours")),
                       ("computed torque (centralised)", ("computed_torque", "ours")),
                       ("computed torque + GMO (all centralised)", ("computed_torque", "gmo"))):
        if key in cell:
            out.append((label, cell[key]))
    return out


def _f(x, fmt="{:.3g}", none="–"):
    return none if x is None else fmt.format(x)


def headline_table(summary: list[dict], setup: str, rate: float) -> list[str]:
    lines = ["| method (controller / detector) | detection rate | median latency ms | "
             "p95 latency ms | K_τ ≤ 0.6: detected, median / p95 ms | p95 from observable "
             "ms (K_τ ≤ 0.6) | false alarms /h | missed | isolation errors | "
             "RMS before mrad | RMS after mrad | K̂_τ error |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for label, r in method_rows(summary, setup, rate):
        lines.append(
            f"| {label} | {r['detected']}/{r['faults']} ({_f(r['detection_rate'], '{:.0%}')})"
            f" | {_f(r['median_latency_ms'], '{:.0f}')} | {_f(r['p95_latency_ms'], '{:.0f}')} "
            f"| {r['strong_detected']}/{r['strong_faults']}, "
            f"{_f(r['strong_median_ms'], '{:.0f}')} / {_f(r['strong_p95_ms'], '{:.0f}')} "
            f"| {_f(r['p95_obs_latency_ms'], '{:.0f}')} "
            f"| {_f(r['false_alarms_per_hour'], '{:.0f}')} ({r['false_alarms']} in "
            f"{60 * r['fault_free_hours']:.0f} min) | {r['missed']} | {r['isolation_errors']} "
            f"| {_f(r['rms_before_mrad'], '{:.3f}')} | {_f(r['rms_after_mrad'], '{:.3f}')} "
            f"| {_f(r['k_error'], '{:.3f}')} |")
    return lines


TIE = 0.10  # relative difference below which two continuous figures count as a tie


# differences below these absolute amounts are ties too
ABS_TIE = {"median_latency_ms": 2.0, "p95_latency_ms": 2.0, "rms_before_mrad": 0.005,
           "rms_after_mrad": 0.005, "k_error": 0.01}


def _better(theirs, mine, higher_better: bool, continuous: bool, abs_tie: float = 0.0
            ) -> bool | None:
    """True/False when one is better, None for a tie or a missing figure."""
    if theirs is None or mine is None:
        return None
    if continuous and (abs(theirs - mine) <= TIE * max(abs(theirs), abs(mine))
                       or abs(theirs - mine) <= abs_tie):
        return None
    if theirs == mine:
        return None
    return theirs > mine if higher_better else theirs < mine


def findings(summary: list[dict], matrix: Matrix) -> tuple[list[str], list[str]]:
    """Plain sentences: where a baseline beats ours, and where ours is ahead. Detectors are
    compared on our controller's loop (detection figures), controllers with our detector in
    their loop (tracking, K_tau, and how well our detector does there). Differences within
    10 % (or below :data:`ABS_TIE`) count as ties and are not listed."""
    detector_checks = [("detection rate", "detection_rate", True, True, "{:.0%}"),
                       ("median latency", "median_latency_ms", False, True, "{:.0f} ms"),
                       ("p95 latency", "p95_latency_ms", False, True, "{:.0f} ms"),
                       ("false alarms", "false_alarms_per_hour", False, False, "{:.0f}/h"),
                       ("isolation errors", "isolation_errors", False, False, "{:d}")]
    controller_checks = [
        ("tracking RMS before the fault", "rms_before_mrad", False, True, "{:.3f} mrad"),
        ("tracking RMS after the fault", "rms_after_mrad", False, True, "{:.3f} mrad"),
        ("K̂_τ error", "k_error", False, True, "{:.3f}"),
        ("detection rate of our detector in its loop", "detection_rate", True, True,
         "{:.0%}"),
        ("false alarms of our detector in its loop", "false_alarms_per_hour", False, False,
         "{:.0f}/h")]
    loses, wins = [], []
    for s in matrix.setups:
        for rate in matrix.rates:
            rows = method_rows(summary, s, rate)
            if not rows:
                continue
            ours = rows[0][1]
            where = f"{s} @ {rate:g} Hz"
            for label, r in rows[1:]:
                is_detector = r["controller"] in ("ours", *NORMALISED)
                both = r["controller"] != "ours" and r["detector"] != "ours"
                checks = (detector_checks + controller_checks[:3] if both
                          else detector_checks if is_detector else controller_checks)
                for what, key, higher_better, continuous, fmt in checks:
                    if "latency" in key and (r["detection_rate"] or 0) < (
                            ours["detection_rate"] or 0):
                        continue   # a faster median over fewer detections is no win
                    better = _better(r[key], ours[key], higher_better, continuous,
                                     ABS_TIE.get(key, 0.0))
                    if better is None:
                        continue
                    text = (f"{where}: **{label}** {'beats' if better else 'is behind'} ours "
                            f"on {what}: {fmt.format(r[key])} vs {fmt.format(ours[key])}")
                    (loses if better else wins).append(text)
    return loses, wins


def gains_note(matrix: Matrix) -> str:
    """Which lambda of eq. (20) and kappa adaptation rate of eq. (22) each set-up ran at each
    rate, and what the schema said of lambda."""
    paper = ControllerConfig()

    def gains(setup: str, rate: float) -> tuple[float, float]:
        by_rate = SETUPS[setup].gains_for_rate
        g = by_rate(rate) if by_rate is not None else {}
        return (g.get("lam", paper.lam),
                g.get("adaptation_rates", paper.adaptation_rates)[chains.KAPPA])

    cells = ["{} {}".format(s, ", ".join("λ {:g} 1/s, κ rate {:g} at {:g} Hz".format(
        *gains(s, r), r) for r in matrix.rates)) for s in matrix.setups]
    marginal = sorted({gains(s, r)[0] / r for s in matrix.setups for r in matrix.rates
                       if gains(s, r)[0] / r > LAM_DT_MARGINAL})
    note = ("Controller settings by rate (eqs. 20, 22): " + "; ".join(cells) + ". The chains "
            "choose them by the rate (`campaign/chains.py`: the 6-module chain breaks into a "
            "saturated oscillation at 200 Hz with the paper's)")
    if marginal:
        note += (f"; λ·dt = {', '.join(f'{x:g}' for x in marginal)} is above the schema's "
                 f"marginal limit {LAM_DT_MARGINAL:g} (warned), which the paper's set-ups hold")
    return note + "."


def severity_table(summary: list[dict], matrix: Matrix) -> list[str]:
    """Detection rate and median latency by severity, from onset and from observability."""
    lines = ["", "## Detection rate and median latency by severity (our controller)", "",
             "Each cell: detected, median latency from onset, and for K_τ ≤ "
             f"{STRONG:g} in brackets from observability (the first moment (1 − K_τ)|τ_c| "
             "reaches 20 % of the module's pre-fault peak |τ_c|; a fault that lands where "
             "the command is near zero waits for it).", "",
             "| set-up | rate | detector | " + " | ".join(
                 f"K_τ={s:g}" for s in matrix.severities) + " |",
             "|---|---|---|" + "---|" * len(matrix.severities)]
    for r in summary:
        if r["controller"] not in ("ours", *NORMALISED) or (r["controller"] in NORMALISED
                                                             and r["detector"] != "ours"):
            continue
        cells = []
        for sev in matrix.severities:
            b = r["by_severity"].get(float(sev))
            obs = b and b.get("obs_median_ms")
            cells.append("–" if b is None else
                         f"{b['rate']:.0%}, {_f(b['median_ms'], '{:.0f}')} ms"
                         + ("" if obs is None else f" ({obs:.0f})"))
        detector = SHORT_LABEL.get(r["controller"], r["detector"])
        lines.append(f"| {r['setup']} | {r['rate']:g} | {detector} | "
                     + " | ".join(cells) + " |")
    return lines


def report_text(summary, runs, thresholds, matrix: Matrix, *, quick: bool, wall: float,
                sim_time: float, cpu: float, n_jobs: int, workers: int, plots: list[str],
                sources: dict | None = None, envelopes: dict | None = None) -> str:
    kind = "Quick" if quick and matrix == QUICK else "Full" if matrix == FULL else "Reduced"
    lines = ["# Campaign: ours vs baselines", "",
             f"{kind} matrix; {n_jobs} runs ({sim_time:.0f} s "
             f"simulated, {cpu:.0f} s of closed-loop CPU) in **{wall:.0f} s wall** on "
             f"{workers} worker processes. Generated by "
             + ("`mrr campaign" + (" --quick`" if quick else "`") if kind != "Reduced"
                else "`run_campaign` with the matrix below")
             + " (`mrr_sim_bridge/campaign/`, definitions in "
             "the docstring of its `__init__.py`; methods in `mrr_sim_bridge/baselines.py`).",
             "",
             f"Matrix: set-ups {', '.join(matrix.setups)}; control rates "
             f"{', '.join(f'{r:g} Hz' for r in matrix.rates)}; controllers "
             f"{', '.join(matrix.controllers)}; severities K_τ ∈ "
             f"{{{', '.join(f'{s:g}' for s in matrix.severities)}}}"
             + (" (explicit cases)" if matrix.cases is not None else
                ", every module, " + ", ".join(f"{n} random onsets ({k})" for k, n
                                               in matrix.repeats.items()) + " each")
             + f", {matrix.after_onset:g} s after the onset; fault-free runs "
             f"{', '.join(matrix.fault_free)} x {matrix.fault_free_repeats} of "
             f"{matrix.fault_free_duration:g} s; thresholds = {matrix.margin:g} x fault-free "
             f"max over {matrix.calibration_duration:g} s calibration runs, per set-up, rate "
             f"and controller. Seed {matrix.seed}.", "", gains_note(matrix), ""]
    lines += ["Methods: the detectors are compared on our controller's closed loop; the "
              "baseline controllers with our detector (recalibrated on their loop). RMS = "
              "median over faulted runs of the faulted joint's tracking RMS; latency over "
              "detected faults; K̂_τ error = median |K̂_τ − K_τ| 5 s after the onset (our "
              "module's estimator).", ""]
    for s in matrix.setups:
        for rate in matrix.rates:
            if not method_rows(summary, s, rate):
                continue
            title = TITLES[s]
            lines += [f"## {title}, {rate:g} Hz", ""] + headline_table(summary, s, rate) + [""]
    loses, wins = findings(summary, matrix)
    lines += ["## Where a baseline beats ours", ""]
    lines += [f"- {x}" for x in loses] or ["- nowhere in this matrix"]
    lines += ["", "## Where ours is ahead", ""]
    lines += [f"- {x}" for x in wins] or ["- nowhere in this matrix"]
    lines += severity_table(summary, matrix)
    lines += ["", "## False alarms by fault-free condition (every controller × detector)", "",
              "Alarm episodes; `before onset` = the fault-free part of the faulted runs.", "",
              "| set-up | rate | controller | detector | before onset | "
              + " | ".join(matrix.fault_free) + " | per hour |",
              "|---|---|---|---|---|" + "---|" * len(matrix.fault_free) + "---|"]
    for r in summary:
        k = r["false_alarms_by_kind"]
        lines.append(f"| {r['setup']} | {r['rate']:g} | {r['controller']} | {r['detector']} | "
                     f"{k.get('fault', 0)} | "
                     + " | ".join(str(k.get(x, 0)) for x in matrix.fault_free)
                     + f" | {_f(r['false_alarms_per_hour'], '{:.0f}')} |")
    lines += ["", "## Full grid: detection rate / false alarms per hour", "",
              "| set-up | rate | controller | " + " | ".join(DETECTORS) + " |",
              "|---|---|---|" + "---|" * len(DETECTORS)]
    cells: dict[tuple, dict] = {}
    for r in summary:
        cells.setdefault((r["setup"], r["rate"], r["controller"]), {})[r["detector"]] = r
    for (s, rate, ctrl), per in cells.items():
        lines.append(f"| {s} | {rate:g} | {ctrl} | " + " | ".join(
            f"{_f(per[d]['detection_rate'], '{:.0%}')} / "
            f"{_f(per[d]['false_alarms_per_hour'], '{:.0f}')}" for d in DETECTORS) + " |")
    lines += ["", "## Calibrated thresholds", "",
              "Units: ours and paper observer rad/s, tracking error rad, GMO N·m (joint side). "
              "In brackets: the calibration run whose residual set the threshold.",
              "", "| set-up | rate | controller | detector | per module |",
              "|---|---|---|---|---|"]
    sources = sources or {}
    for s, per_rate in thresholds.items():
        for rate, per_ctrl in per_rate.items():
            for ctrl, per_det in per_ctrl.items():
                for d, per_mod in per_det.items():
                    lines.append(f"| {s} | {rate:g} | {ctrl} | {d} | " + ", ".join(
                        f"{n} {v:.4g} ({sources.get((s, rate, ctrl, d, n), '?')})"
                        for n, v in per_mod.items()) + " |")
    if envelopes:
        lines += ["", "## Calibrated envelopes (ours, `method: envelope`)", "",
                  "The settings `mrr calibrate` would write, fitted on our controller's "
                  "calibration runs above: residual threshold + stick term, capped at the "
                  "ceiling (our calibrated single threshold; rad/s), tracking-error "
                  "threshold + stick term (rad).", "",
                  "| set-up | rate | module | threshold | stick_threshold | "
                  "threshold_ceiling | tracking_threshold | tracking_stick_threshold |",
                  "|---|---|---|---|---|---|---|---|"]
        for s, per_rate in envelopes.items():
            for rate, per_mod in per_rate.items():
                for n, e in per_mod.items():
                    lines.append(f"| {s} | {rate:g} | {n} | {e['threshold']:.4g} | "
                                 f"{e['stick_threshold']:.4g} | {e['threshold_ceiling']:.4g} "
                                 f"| {e['tracking_threshold']:.4g} "
                                 f"| {e['tracking_stick_threshold']:.4g} |")
    if plots:
        lines += ["", "## Plots", ""] + [f"![{p}]({p})" for p in plots]
    lines += ["", "Per-run numbers: `runs.json`; thresholds: `thresholds.json`, "
              "`envelopes.json`.", ""]
    return "\n".join(lines)


def _median(xs: list[float]) -> float | None:
    xs = sorted(xs)
    return xs[len(xs) // 2] if xs else None


def _milli(x: float | None) -> float | None:
    return None if x is None else 1e3 * x


REPORTED = ("actuator", "torque_sensor", "encoder", "unknown", None)
ISOLATION_GOAL_KINDS = ("actuator", "torque_sensor_stuck", "torque_sensor_offset",
                        "encoder_stuck", "encoder_offset")


def isolation_section(runs: list[dict], sensor_runs: list[dict], matrix: Matrix) -> list[str]:
    """Sensor-fault rows next to the actuator ones (our scheme only, with the calibrated
    threshold and, when the matrix has those runs, with ``threshold: auto``): per set-up and
    rate the confusion matrix true x reported class of the modules' own flags
    (core/isolation.py), detection and latency per fault kind, the flags in fault-free runs
    and K_hat."""
    lines = ["## Sensor faults and isolation (ours)", "",
             "Class named by the faulted module at its first flag after the onset "
             "(`–`: not detected before the run ended); `unknown` counts as not correct. "
             "Correct share over actuator, frozen (stuck), offset and encoder faults; gain "
             "and noise-burst faults on their own rows.", ""]
    for s in matrix.setups:
        for rate in matrix.rates:
            for ctrl, label in (("ours", "calibrated threshold"),
                                (ENVELOPE, "calibrated envelope"), (AUTO, "threshold: auto")):
                lines += _isolation_cell(runs, sensor_runs, matrix, s, rate, ctrl, label)
    return lines


def _isolation_cell(runs, sensor_runs, matrix, s, rate, ctrl, label) -> list[str]:
    cell = [(r["case"]["kind"] if r["kind"] == "sensor" else "actuator", r)
            for r in [*sensor_runs, *(r for r in runs if r["kind"] == "fault")]
            if r["setup"] == s and r["rate"] == rate and r["controller"] == ctrl]
    if not cell:
        return []
    lines = [f"### {s} @ {rate:g} Hz, {label}", "",
             "| true kind | runs | actuator | torque_sensor | encoder | unknown | – | "
             "median latency ms | max latency ms | other modules flagged | "
             "max |K_hat change| | RMS before / after mrad |", "|---|" + "---|" * 11]
    correct = total = 0
    for kind in ("actuator", *matrix.sensor_kinds):
        rs = [r for k, r in cell if k == kind]
        if not rs:
            continue
        views = [r["module_view"] for r in rs]
        counts = [sum(1 for v in views if v["class"] == c) for c in REPORTED]
        lat = sorted(v["latency_s"] for v in views if v["latency_s"] is not None)
        true = "actuator" if kind == "actuator" else rs[0]["case"]["true_class"]
        if kind in ISOLATION_GOAL_KINDS:
            total += len(rs)
            correct += sum(1 for v in views if v["class"] == true)
        kdev = max((v["k_hat_max_dev_after"] for v in views), default=None) \
            if kind != "actuator" else None
        rms = [_median([r[k] for r in rs if r.get(k) is not None])
               for k in ("rms_before_rad", "rms_after_rad")]
        lines.append(
            f"| {kind} ({true}) | {len(rs)} | " + " | ".join(map(str, counts))
            + f" | {_f(1e3 * lat[len(lat) // 2] if lat else None, '{:.0f}')} | "
            f"{_f(1e3 * lat[-1] if lat else None, '{:.0f}')} | "
            f"{sum(v['other_flags'] for v in views)} | {_f(kdev, '{:.3f}')} | "
            f"{_f(_milli(rms[0]), '{:.3f}')} / {_f(_milli(rms[1]), '{:.3f}')} |")
    free = [r for r in runs if r["setup"] == s and r["rate"] == rate
            and r["controller"] == ctrl and r["kind"] != "fault"]
    ff = sum(r["module_view"]["false_flags"] for r in free)
    return lines + ["", f"Correct class: {correct}/{total}"
                    + (f" ({100.0 * correct / total:.0f} %)" if total else "")
                    + f"; module flags in {len(free)} fault-free runs: {ff}.", ""]
