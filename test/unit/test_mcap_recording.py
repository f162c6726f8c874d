"""MCAP recordings read back by the ``mcap`` reader and decoded by
``rclpy.serialization.deserialize_message`` (a path independent of the writer), against the
run's own ``timeseries.csv``; the ``ros2msg`` schema texts checked by ``mcap_ros2``'s decoder;
a file cut off after a chunk reads up to that chunk."""
import csv
import json
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64, String

from mrr_ftc_nodes import cdr
from mrr_sim_bridge.mcap_recording import McapWriter, schema_text
from mrr_sim_bridge.tools import cli
from test.mcaputil import read_all, read_until_cut

ROOT = Path(__file__).resolve().parents[2]
PER_STEP = ("encoder", "torque", "command", "residual")
EVENTS = ["events=[{t: 0.5, module: m1, actuator_effectiveness: 0.4}, "
          "{t: 0.8, payload_mass: 1.5}, {t: 1.2, module: m3, torque_sensor_offset: 0.2}]"]


def test_schema_text_is_the_msg_file_with_its_dependencies():
    text = schema_text("sensor_msgs/msg/JointState")
    head, *deps = text.split("=" * 80 + "\n")
    assert "std_msgs/Header header" in head and "float64[] position" in head
    assert [d.splitlines()[0] for d in deps] == ["MSG: std_msgs/Header",
                                                 "MSG: builtin_interfaces/Time"]
    diag = schema_text("diagnostic_msgs/msg/DiagnosticArray")
    assert "MSG: diagnostic_msgs/DiagnosticStatus" in diag
    assert "MSG: diagnostic_msgs/KeyValue" in diag and "byte STALE=3" in diag


@pytest.fixture(scope="module")
def offline_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("sec5")
    code = cli.main(["scenario", "paper_sec5", "--out", str(out), "--mcap", "--csv-rate", "0",
                     "--no-plots", "--quiet", "--set", "duration=1.5", "--set", EVENTS[0]])
    assert code == 0
    with (out / "timeseries.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    table = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return read_all(out / "run.mcap"), table


def test_every_step_of_the_csv_is_on_the_ros_topics(offline_run):
    (topics, summary), csv_table = offline_run
    t = csv_table["t"]
    n = t.size
    assert n == 1501
    for m in ("m1", "m2", "m3"):
        for kind in PER_STEP:
            msgs = topics[f"/mrr/{m}/{kind}"]
            assert len(msgs) == n, kind
            stamps = np.array([x[1].header.stamp.sec + 1e-9 * x[1].header.stamp.nanosec
                               for x in msgs])
            np.testing.assert_allclose(stamps, t, atol=1e-9, rtol=0)
            np.testing.assert_array_equal([x[0] for x in msgs], np.rint(t * 1e9))

        def col(ch, m=m):
            return csv_table[f"{m}.{ch}"]

        enc = topics[f"/mrr/{m}/encoder"]
        assert all(x[1].name == [m] and len(x[1].velocity) == 1 for x in enc)
        np.testing.assert_allclose([x[1].position[0] for x in enc], col("q"), rtol=1e-8)
        assert all(x[2].position[0] == x[1].position[0] for x in enc)    # both decoders
        np.testing.assert_allclose([x[1].wrench.torque.z for x in topics[f"/mrr/{m}/torque"]],
                                   col("tau_s"), rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose([x[1].effort[0] for x in topics[f"/mrr/{m}/command"]],
                                   col("tau_c"), rtol=1e-8, atol=1e-12)
        res = topics[f"/mrr/{m}/residual"]
        assert res[0][1].name == ["residual", "threshold", "k_hat", "q_d", "q", "tau_c",
                                  "tau_s", "fault"]
        values = np.array([x[1].position for x in res])
        for i, ch in enumerate(("residual", None, "k_hat", "q_d", "q", "tau_c", "tau_s",
                                "fault")):
            if ch:
                np.testing.assert_allclose(values[:, i], col(ch), rtol=1e-8, atol=1e-12)
        truth = [x[1].data for x in topics[f"/mrr/truth/{m}/actuator_effectiveness"]]
        np.testing.assert_allclose(truth, col("k_true"), rtol=1e-9)
        # the flag: on change and every second, each value the CSV's at that step
        flags = topics[f"/mrr/{m}/fault"]
        idx = np.rint(np.array([x[0] for x in flags]) * 1e-6).astype(int)   # 1 kHz steps
        assert [x[1].data for x in flags] == [bool(v > 0.5) for v in col("fault")[idx]]
        assert {0, 1000} <= set(idx.tolist())
    assert csv_table["m1.k_true"][-1] == 0.4
    assert (csv_table["m1.fault"] > 0.5).any()         # the fault is detected in the run
    payload = np.array([x[1].data for x in topics["/mrr/truth/payload_mass"]])
    assert payload.size == n and payload[t < 0.8].max() == 0.0 and payload[t >= 0.8].min() == 1.5
    events = [json.loads(x[1].data) for x in topics["/mrr/truth/events"]]
    assert [(e["kind"], e["module"], e["value"]) for e in events] == [
        ("actuator_effectiveness", "m1", 0.4), ("payload_mass", None, 1.5),
        ("torque_sensor_offset", "m3", 0.2)]
    clock = [x[1].clock.sec * 1e9 + x[1].clock.nanosec for x in topics["/clock"]]
    np.testing.assert_array_equal(clock, np.arange(0, 1.5e9 + 1, 1e7))     # every 10 ms
    diag = topics["/diagnostics"]
    assert {s.hardware_id for x in diag for s in x[1].status} == {"m1", "m2", "m3"}
    assert any(s.level == b"\x01" and s.hardware_id == "m1" for x in diag for s in x[1].status)
    stats = summary.statistics
    assert stats.message_count == sum(len(v) for v in topics.values())
    assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)


def test_a_file_cut_after_a_chunk_reads_up_to_that_chunk(tmp_path):
    path = tmp_path / "cut.mcap"
    w = McapWriter(path, chunk_size=1 << 30)
    a = w.channel("/mrr/a", "std_msgs/msg/Float64")
    for k in range(10):
        w.add(a, k, serialize_message(Float64(data=float(k))))
    w.flush()
    size_after_first = path.stat().st_size
    b = w.channel("/mrr/b", "sensor_msgs/msg/JointState")    # a topic that appears later
    for k in range(10, 20):
        w.add(b, k, serialize_message(JointState(name=["x"], position=[float(k)])))
    w.flush()
    w.add(a, 99, serialize_message(Float64(data=99.0)))      # in the open chunk only
    whole = path.read_bytes()                                 # as a SIGKILL would leave it
    assert len(whole) > size_after_first
    (tmp_path / "killed.mcap").write_bytes(whole + b"\x06\x00\x10")   # a torn last record
    got, error = read_until_cut(tmp_path / "killed.mcap")
    assert error is not None                                  # the cut, where a footer was
    assert [m.data for m in got["/mrr/a"]] == list(map(float, range(10)))
    assert [m.position[0] for m in got["/mrr/b"]] == list(map(float, range(10, 20)))
    w.close()
    topics, summary = read_all(path)
    assert [x[1].data for x in topics["/mrr/a"]] == [*map(float, range(10)), 99.0]
    assert [x[1].position[0] for x in topics["/mrr/b"]] == list(map(float, range(10, 20)))
    assert summary.statistics.channel_message_counts == {1: 11, 2: 10}


def test_the_foxglove_layout_plots_topics_of_a_recording(offline_run):
    (topics, _), _ = offline_run
    layout = json.loads((ROOT / "config" / "foxglove_layout.json").read_text())
    outputs = {}
    for script in layout["userNodes"].values():
        src = script["sourceCode"]
        output, source = (src.split(f'{k} = {q}')[1].split('"')[0]
                          for k, q in (("output", '"'), ("inputs", '["')))
        outputs[output] = source
    paths = [p["value"] for panel in layout["configById"].values() for p in panel["paths"]]
    assert len(paths) >= 15
    for path in paths:
        topic = path.split(".")[0]
        assert topic in topics or outputs.get(topic) in topics, path
    placed = json.dumps(layout["layout"])
    assert all(f'"{pid}"' in placed for pid in layout["configById"])


def test_the_codec_encodes_bool_string_and_diagnostics_as_rclpy_reads_them():
    assert deserialize_message(cdr.encode_bool(True), Bool).data is True
    assert deserialize_message(cdr.encode_bool(False), Bool).data is False
    assert deserialize_message(cdr.encode_string('{"t": 1.5} K̂'), String).data == '{"t": 1.5} K̂'
    raw = cdr.encode_diagnostic_array(7, 250, [
        (1, "mrr/m1", "actuator fault latched", "m1", [("residual", "0.1"), ("k_hat", "0.4")]),
        (0, "mrr/m2", "", "m2", [])])
    msg = deserialize_message(raw, DiagnosticArray)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (7, 250, "")
    assert [(s.level, s.name, s.message, s.hardware_id, [(v.key, v.value) for v in s.values])
            for s in msg.status] == [
        (b"\x01", "mrr/m1", "actuator fault latched", "m1", [("residual", "0.1"),
                                                            ("k_hat", "0.4")]),
        (b"\x00", "mrr/m2", "", "m2", [])]
    with pytest.raises(cdr.CdrError, match=r"status\[0\].level"):
        cdr.encode_diagnostic_array(0, 0, [(300, "a", "b", "c", [])])
