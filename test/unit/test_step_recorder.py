"""The demo's per-step records read back from an MCAP recording (``step_recorder.from_mcap``)
equal the run that was recorded: an offline Section V run written by ``mrr scenario
--mcap`` (every control step on ``/mrr/<m>/residual``) and read back step for step."""
import numpy as np

from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.run_recording import write_mcap
from mrr_sim_bridge.scenario_files import resolve_config
from mrr_sim_bridge.tools.step_recorder import from_mcap


def test_records_read_back_from_a_recording_equal_the_recorded_run(tmp_path):
    raw = scenario.load_raw(resolve_config("paper_sec5"))
    raw["thresholds_file"] = str(resolve_config(raw["thresholds_file"]))
    raw.update(duration=0.6, events=[{"t": 0.3, "module": "m1", "actuator_effectiveness": 0.5}])
    scen = scenario.from_dict(raw)
    offline = runner.run(scen, plots=False)
    path = write_mcap(tmp_path / "run.mcap", scen, offline.recorder)
    steps = from_mcap(path, scen.names)
    assert steps.counts == dict.fromkeys(scen.names, offline.recorder.size)
    assert steps.malformed == 0
    back = steps.to_recorder(scen)
    np.testing.assert_array_equal(back.times, offline.recorder.times)
    for name in scen.names:
        for channel in ("q", "q_d", "residual", "tau_c", "k_hat", "k_true"):
            np.testing.assert_array_equal(back.series(name, channel),
                                          offline.recorder.series(name, channel),
                                          err_msg=f"{name}.{channel}")
