"""``mrr dataset``: the campaign's evaluation runs as a labelled dataset of actuator faults.

    DIR/runs/<run>.mcap   one recording per run (:mod:`mrr_sim_bridge.run_recording`)
    DIR/index.csv         one row per run: scenario, labels, metrics (:data:`COLUMNS`)
    DIR/README.md         topics, units and labels (:func:`readme_text`)
    DIR/campaign/         the campaign's report.md, runs.json, thresholds.json

The runs are those of :func:`mrr_sim_bridge.campaign.run_campaign` (``--quick``: its small
matrix), every controller included; the recordings carry our detector's residual and flag.
"""
from __future__ import annotations

import csv
from pathlib import Path

from mrr_sim_bridge.campaign import CampaignResult, run_campaign
from mrr_sim_bridge.campaign.matrix import DETECTORS, Matrix
from mrr_sim_bridge.run_recording import CLOCK_PERIOD_S, STATUS_PERIOD_S

LABELS = ("setup", "control_rate_hz", "controller", "kind", "fault", "faulted_module",
          "fault_onset_s", "actuator_effectiveness_after", "duration_s")
METRICS = ("detected", "detection_latency_s", "false_alarms", "isolation_error",
           "rms_before_rad", "rms_after_rad", "max_after_rad", "rms_rad", "k_error_5s")
COLUMNS = ("file", *LABELS, *METRICS,
           *(f"{d}.{k}" for d in DETECTORS for k in ("latency_s", "false_alarms")))


def index_row(run: dict) -> dict:
    """One run's row of ``index.csv``: labels from the run's plan, metrics from its result
    (those of our detector unprefixed, every detector's latency and false alarms prefixed)."""
    case = run["case"] or {}
    ours = run["detectors"]["ours"]
    row = {"file": f"runs/{run['mcap']}", "setup": run["setup"],
           "control_rate_hz": run["rate"], "controller": run["controller"],
           "kind": run["kind"], "fault": int(run["kind"] == "fault"),
           "faulted_module": case.get("module", ""), "fault_onset_s": case.get("onset", ""),
           "actuator_effectiveness_after": case.get("severity", ""),
           "duration_s": run["duration_s"],
           "detected": int(ours.get("latency_s") is not None) if case else "",
           "detection_latency_s": ours.get("latency_s", ""),
           "false_alarms": ours["false_alarms"],
           "isolation_error": int(ours["isolation_error"]) if "isolation_error" in ours else ""}
    for key in ("rms_before_rad", "rms_after_rad", "max_after_rad", "rms_rad", "k_error_5s"):
        row[key] = run.get(key, "")
    for d, values in run["detectors"].items():
        row[f"{d}.latency_s"] = values.get("latency_s", "")
        row[f"{d}.false_alarms"] = values["false_alarms"]
    return {k: ("" if v is None else v) for k, v in row.items()}


TOPIC_ROWS = (
    ("/mrr/<m>/encoder", "sensor_msgs/JointState",
     "`position[0]` q [rad], `velocity[0]` measured q̇ [rad/s], `effort[0]` the command "
     "applied over the period before [N m]", "every control step"),
    ("/mrr/<m>/torque", "geometry_msgs/WrenchStamped",
     "`wrench.torque.z`: joint-torque sensor output τ_s [N m]", "every step"),
    ("/mrr/<m>/command", "sensor_msgs/JointState", "`effort[0]`: motor command τ_c [N m]",
     "every step"),
    ("/mrr/<m>/residual", "sensor_msgs/JointState",
     "`name`/`position` pairs: residual [rad/s], threshold [rad/s], k_hat (K̂_τ) [-], "
     "q_d [rad], q [rad], tau_c [N m], tau_s [N m], fault (0/1)", "every step"),
    ("/mrr/<m>/fault", "std_msgs/Bool", "latched fault flag of the module's detector",
     f"on change and every {STATUS_PERIOD_S:g} s"),
    ("/clock", "rosgraph_msgs/Clock", "simulated time", f"every {CLOCK_PERIOD_S * 1e3:g} ms"),
    ("/mrr/truth/<m>/actuator_effectiveness", "std_msgs/Float64",
     "**ground truth**: K_τ of the module's actuator [-]", "every step"),
    ("/mrr/truth/payload_mass", "std_msgs/Float64", "**ground truth**: tip payload [kg]",
     "every step"),
    ("/mrr/truth/events", "std_msgs/String",
     '**ground truth**: each scenario event as JSON `{"t", "kind", "module", "value"}`, kind '
     "`actuator_effectiveness`, `payload_mass` or `torque_sensor_offset`", "at each event"),
)


def topic_table() -> str:
    lines = ["| topic | type | content, unit | rate |", "|---|---|---|---|"]
    lines += [f"| `{t}` | {ty} | {c} | {r} |" for t, ty, c, r in TOPIC_ROWS]
    return "\n".join(lines)


def readme_text(result: CampaignResult, quick: bool) -> str:
    runs = result.runs
    n_fault = sum(1 for r in runs if r["kind"] == "fault")
    return f"""# mrr_ftc actuator-fault dataset

Simulated runs of a modular robot whose joint modules each run a decentralised adaptive
fault-tolerant controller with a velocity-observer fault detector (the mrr_ftc project). In
the faulted runs one module's actuator effectiveness K_tau drops at a random onset; the
fault-free runs change the payload, drift the torque-sensor offsets or add sensor noise.
{len(runs)} runs ({n_fault} faulted, {len(runs) - n_fault} fault-free), the
{"quick" if quick else "full"} matrix of `mrr campaign`; written by `mrr dataset`.

## Files
- `runs/*.mcap`: one recording per run (MCAP, ROS 2 profile: `ros2msg` schemas, CDR
  payloads, zstd chunks). Opens in Foxglove and PlotJuggler, plays with `ros2 bag play`,
  reads in Python with `mcap` + `mcap-ros2-support` or `rclpy.serialization`.
- `index.csv`: one row per run, the columns below.
- `campaign/`: the campaign's `report.md` (methods, thresholds, results), `runs.json`,
  `thresholds.json`.

## Topics (stamps and log times in simulated time, ns)
{topic_table()}

`<m>` is a module name (`m1`…`m3` in `sec5`, the Section V chain; `m1` in `sec6`, the Section
VI single module). The residual and flag are those of our detector, whatever the controller.
The runs come from the evaluation loop, which keeps no module statuses: no `/diagnostics`
(a `mrr scenario --mcap` run has them).

## index.csv
Labels: `setup` (sec5 / sec6), `control_rate_hz`, `controller` (ours, pd, pid,
computed_torque; ours_auto and ours_envelope: our controller with every module on
`threshold: auto` or on its calibrated envelope, whose residual topic then carries the
detector's normalised statistic, flag above 1), `kind` (fault, payload, offset_drift,
noise), `fault` (1 = faulted run), `faulted_module`, `fault_onset_s`,
`actuator_effectiveness_after` (K_τ after the onset), `duration_s`.
Metrics (our detector): `detected` (1/0, faulted runs), `detection_latency_s`,
`false_alarms` (alarm episodes on fault-free time), `isolation_error` (a healthy module
crossed its threshold after the onset), tracking RMS of the faulted joint `rms_before_rad` /
`rms_after_rad` and `max_after_rad`, `rms_rad` (fault-free runs), `k_error_5s`
(|K̂_τ − K_τ| 5 s after the onset). `<detector>.latency_s` and `<detector>.false_alarms` for
every detector the campaign compares ({", ".join(DETECTORS)}), all calibrated the same way
(see `campaign/report.md`).
"""


def write_dataset(out: Path, *, quick: bool, workers: int = 2, progress: bool = True,
                  matrix: Matrix | None = None,
                  plots: bool = True) -> tuple[CampaignResult, list[Path]]:
    """Run the campaign (``matrix``: another than the quick or full one) with recordings and
    write the dataset into ``out``."""
    out = Path(out)
    result = run_campaign(quick, out / "campaign", matrix=matrix, workers=workers,
                          progress=progress, plots=plots, mcap_dir=out / "runs")
    index = out / "index.csv"
    with index.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for run in result.runs:
            writer.writerow(index_row(run))
    readme = out / "README.md"
    readme.write_text(readme_text(result, quick))
    return result, [index, readme, out / "runs", *result.paths]
