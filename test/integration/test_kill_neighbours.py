"""SIGKILLs of real joint_module processes under a lockstep bridge: every kill is noticed in
time, every restarted module is re-attached, and no HEALTHY neighbour is reported lost
(which would brake its joint).

Runs ``bench/bench_kill.py`` as a child process (the bridge in it, three
``mrr_ftc_nodes.joint_module_node`` processes, 4 kills rotating m1, m2, m3, m1, each
restarted with the same command and re-attached before the next) and asserts on the JSON it
writes. A child process, because Fast DDS reads its XML profile once per process: the
configuration under test is set only in the environment of the processes this test starts
(FASTRTPS_DEFAULT_PROFILES_FILE), whatever the pytest process itself loaded.

Configuration: the project's config/fastdds_profile.xml: no shared memory for the ROS
traffic (FASTDDS_BUILTIN_TRANSPORTS cannot do that under
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, see the profile); the test checks that the bridge
really maps no other process's SHM port. ``MRR_KILL_TEST_PROFILE=FILE`` runs it with another
profile, e.g. one without the participant block (shared memory on), where it fails:
bench_kill.py measured about 5 % of kills or restarts followed by a healthy neighbour lost
with shared memory and 0 in 124 without, at the same moderate load
(``MRR_KILL_TEST_KILLS=30`` shows it). ``MRR_KILL_TEST_KILLS=N`` changes the number of kills.

A healthy loss during which the lost module's main thread or the bridge's threads waited
100 ms or more for a CPU (bench_kill.py reads /proc/<pid>/task/*/schedstat over the lease
before the notice) is the README's known limit of a starved Python process on this 2-core
machine, whatever the transport: the test then ends as xfail and lists it. Any other healthy
loss fails it.

Notice limit: the 250 ms goal plus 50 ms. The lease (200 ms) runs from the module's last
liveliness assertion, which precedes the kill, so the notice itself comes at most 200 ms
after it; the margin covers the bridge process picking the event up (its spin loop, a
lockstep callback in progress) on this machine under other work (measured 163-226 ms over
about 300 kills at load averages 3-7).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from test.rosutil import domain_for

ROOT = Path(__file__).resolve().parents[2]
NOTICE_LIMIT_S = 0.25 + 0.05
KILLS = int(os.environ.get("MRR_KILL_TEST_KILLS", "4"))
OTHER_PROFILE = os.environ.get("MRR_KILL_TEST_PROFILE")     # default: the project's


def test_sigkills_are_noticed_in_time_and_never_hit_a_healthy_neighbour(tmp_path):
    out = tmp_path / "bench_kill.json"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_for(31)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [sys.executable, str(ROOT / "bench" / "bench_kill.py"), "--kills", str(KILLS),
           "--warmup", "1", "--gap", "0.5", "--attach-timeout", "20",
           "--wall-limit", str(60 + 15 * KILLS), "--json", str(out)]
    if OTHER_PROFILE:
        cmd += ["--profile", OTHER_PROFILE]
    run = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=120 + 20 * KILLS)
    print(run.stdout[-8000:], run.stderr[-3000:], sep="\n")
    assert run.returncode == 0 and out.exists(), "bench_kill.py did not complete (see output)"
    result = json.loads(out.read_text())

    if not OTHER_PROFILE:
        assert result["shm_peer_ports"] == 0, "the bridge still maps other processes' SHM ports"
    kills = result["kills"]
    assert len(kills) == KILLS
    assert [k["module"] for k in kills[:3]] == ["m1", "m2", "m3"][:KILLS]
    late = [(k["module"], k["notice_s"]) for k in kills
            if k["notice_s"] is None or not 0.0 < k["notice_s"] <= NOTICE_LIMIT_S]
    assert not late, f"kills not noticed within {NOTICE_LIMIT_S * 1e3:.0f} ms: {late}"
    assert all(k["reattach_s"] is not None for k in kills), "a restarted module never came back"
    lost = [(f["module"], f["kind"], f["during"], f["cpu_ms"])
            for f in result["false_losses"] if not f["starved"]]
    assert not lost, f"healthy modules reported lost while they and the bridge had CPU: {lost}"
    starved = [(f["module"], f["kind"], f["during"]) for f in result["false_losses"]]
    if starved:
        pytest.xfail("known limit (README, failure handling): a healthy module or the bridge "
                     f"starved of CPU past the 200 ms lease on this 2-core machine: {starved}")
