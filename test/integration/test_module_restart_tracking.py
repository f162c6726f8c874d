"""A joint_module process SIGKILLed mid-run and started again resumes from its saved state:
its tracking error after the restart is no worse than before the kill, and its latched fault
is still reported.

Section V at 500 Hz, the demo's rate (thresholds calibrated for it), three
joint_module processes, the bridge in this process (lockstep, brake policy, recording).
m3 loses half its actuator effectiveness at 2 s (detected, latched, K_tau re-learnt), is
killed at 12 s and started again at 13 s of simulated time. Tracking is compared over one
period (2 pi s) of the reference each: the one that ends at the kill, and the one that
starts 8 s after the bridge re-attached the module: the start blend from the braked pose
(up to 1.4 rad away when the restart takes a few seconds of wall time under load; time
constant 0.5 s, critically damped) has decayed below 0.01 mrad by then.
"""
import math
import os
import signal
import subprocess

import numpy as np
from rclpy.node import Node
from std_msgs.msg import Bool

from mrr_ftc_nodes import protocol
from mrr_sim_bridge import scenario
from mrr_sim_bridge.bridge_node import BridgeNode
from mrr_sim_bridge.scenario_files import resolve_config
from mrr_sim_bridge.tools.demo import _stop, module_command
from test.rosutil import domain_for, ros_context, spin_until

RATE, DURATION = 500.0, 34.0
KILL_AT, RESTART_AT, SETTLE = 12.0, 13.0, 8.0
PERIOD = 2.0 * math.pi


def rms_error(rec, name, t0, t1):
    t = rec.times
    window = (t >= t0) & (t < t1)
    assert window.sum() > 0.9 * (t1 - t0) * RATE, "window outside the run"
    err = rec.series(name, "q")[window] - rec.series(name, "q_d")[window]
    return float(np.sqrt(np.mean(err ** 2)))


def run_with_restart(tmp_path):
    raw = scenario.load_raw(resolve_config("paper_sec5"))
    raw.update(duration=DURATION, control_rate=RATE,
               thresholds_file=str(resolve_config("paper_sec5_500hz.thresholds.yaml")),
               events=[{"t": 2.0, "module": "m3", "actuator_effectiveness": 0.5}])
    scen = scenario.from_dict(raw)
    params = tmp_path / "params.yaml"
    params.write_text(scenario.params_file_text(scen, "test"))
    state = tmp_path / "state"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    log = (tmp_path / "modules.log").open("a")

    def start(name):
        return subprocess.Popen(module_command(name, params, state), env=env, stdout=log,
                                stderr=subprocess.STDOUT)

    procs = {name: start(name) for name in scen.names}
    restarted = None
    try:
        with ros_context() as (ctx, ex):
            probe = Node("probe", context=ctx)
            flags = []
            probe.create_subscription(Bool, protocol.topic("m3", protocol.FAULT),
                                      lambda msg: flags.append((procs["m3"].pid, msg.data)),
                                      protocol.LATCHED_QOS)
            bridge = BridgeNode(scenario=scen, context=ctx, record=True)
            for node in (probe, bridge):
                ex.add_node(node)
            sim_t = lambda: bridge.core.k * scen.control_period   # noqa: E731
            assert spin_until(ex, lambda: sim_t() >= KILL_AT, timeout=120.0, step=0.005)
            assert (procs["m3"].pid, True) in flags, "m3 did not detect its fault"
            procs["m3"].send_signal(signal.SIGKILL)
            procs["m3"].wait(timeout=10)
            assert spin_until(ex, lambda: sim_t() >= RESTART_AT, timeout=60.0, step=0.005)
            procs["m3"] = restarted = start("m3")
            assert spin_until(ex, lambda: bridge.summary is not None, timeout=180.0)
            ex.remove_node(bridge)
            bridge.destroy_node()
            probe.destroy_node()
    finally:
        for proc in procs.values():
            _stop(proc)
    attach = [r for r in bridge.summary["reconfigurations"]
              if r["module"] == "m3" and r["kind"] == "live" and r["step"] > 0]
    assert len(attach) == 1 and attach[0]["action"] == "release", \
        bridge.summary["reconfigurations"]
    t_back = attach[0]["applied_step"] * scen.control_period
    rec = bridge.core.recorder()
    before = rms_error(rec, "m3", KILL_AT - PERIOD, KILL_AT)
    after = rms_error(rec, "m3", t_back + SETTLE, t_back + SETTLE + PERIOD)
    flags_after = [data for pid, data in flags if pid == restarted.pid]
    return before, after, flags_after, t_back


def test_restarted_module_tracks_as_before_and_reports_its_latched_fault(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(13)))
    before, after, flags_after, t_back = run_with_restart(tmp_path)
    print(f"m3 rms tracking error over one period: before the kill {1e3 * before:.3f} mrad, "
          f"after the restart (re-attached at {t_back:.2f} s) {1e3 * after:.3f} mrad")
    assert after <= before * 1.05, (before, after, t_back)   # no worse, up to 5 % window noise
    assert flags_after and all(flags_after), "the latched fault was not reported"
