"""``mrr dataset`` on a tiny matrix: one readable MCAP per run, whose ground-truth topics
agree with the run's labels in index.csv, and a README naming every topic."""
from __future__ import annotations

import csv
import json

import numpy as np

from mrr_sim_bridge import campaign
from mrr_sim_bridge.campaign import dataset
from test.mcaputil import read_all

TINY = campaign.Matrix(
    setups=("sec6",), rates=(200.0,), controllers=("ours",), severities=(0.4,),
    cases=(campaign.FaultCase("sec6", "m1", 0.4, 2.0),), after_onset=1.5,
    fault_free=("payload",), fault_free_repeats=1, fault_free_duration=3.0,
    calibration_duration=3.0, calibration_seeds=1, calibration_payloads=1,
    auto=False, envelope=False,       # the dataset's own rows only: one fault, one fault-free
    sensor_kinds=())


def test_dataset_runs_labels_and_readme(tmp_path):
    result, _ = dataset.write_dataset(tmp_path, quick=True, workers=1, progress=False,
                                      matrix=TINY, plots=False)
    with (tmp_path / "index.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(result.runs) == 2
    assert list(rows[0]) == list(dataset.COLUMNS)
    fault, free = sorted(rows, key=lambda r: r["kind"])
    assert (fault["kind"], fault["fault"], fault["faulted_module"]) == ("fault", "1", "m1")
    assert float(fault["fault_onset_s"]) == 2.0 and free["fault"] == "0"
    for row in rows:
        topics, summary = read_all(tmp_path / row["file"])
        n = round(float(row["duration_s"]) * 200.0) + 1
        assert len(topics["/mrr/m1/encoder"]) == len(topics["/mrr/m1/residual"]) == n
        t = np.array([x[0] for x in topics["/mrr/m1/encoder"]]) * 1e-9
        k = np.array([x[1].data for x in topics["/mrr/truth/m1/actuator_effectiveness"]])
        events = [json.loads(x[1].data) for x in topics["/mrr/truth/events"]]
        if row["fault"] == "1":
            assert k[t < 2.0].max() == 1.0 and k[t >= 2.0].min() == 0.4
            assert events[0] == {"t": 2.0, "kind": "actuator_effectiveness", "module": "m1",
                                 "value": 0.4}
            flags = [x[1].data for x in topics["/mrr/m1/fault"]]
            assert (row["detected"] == "1") == any(flags)
        else:
            assert (k == 1.0).all() and {e["kind"] for e in events} == {"payload_mass"}
    readme = (tmp_path / "README.md").read_text()
    for topic, *_ in dataset.TOPIC_ROWS:
        assert f"`{topic}`" in readme
