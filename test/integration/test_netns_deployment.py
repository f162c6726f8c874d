"""The stack across hosts: each module in a network namespace of its own (``mrr deploy``).

One namespace per host on a Linux bridge device, UDP between them (each process's Fast DDS
profile on its own host's address, no shared memory), discovery through ROS_STATIC_PEERS.
Checked:

* Section V in lockstep across the namespaces equals the offline run (tracking error max and
  RMS of every module within 1e-6 rad, same step count, detections within one control
  period), and the traffic really crossed the hosts' interfaces;
* a module's link cut mid-run: noticed within the lease, its joint braked (or limp), the
  other modules neither lost nor missing a step; the link healed: re-attached within 1 s,
  the module resumes without a fault flag, and no other module raises one (the base
  module cut off with ``brake``: its braking and its joint coming to rest move the distal
  modules' torque sensors and torque balance alike through the rotor coupling);
* the bridge's own link cut (realtime, 500 Hz): every module noticed lost within the lease
  and braked, all re-attached within 1 s of the heal, no fault flag anywhere (in realtime
  the bridge holds each module's last command until the lease runs out; flags on that
  window were seen here while the bridge handled its liveliness events one per
  housekeeping, noticing the three modules up to 45 ms apart, and not since);
* ``mrr deploy`` stopped by SIGTERM leaves no namespace, link or process behind.

Where namespaces cannot be created (not root, no ``ip``), every test here is skipped with the
reason. Each test bounds its wall time.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.tools import deployment, netns
from mrr_sim_bridge.tools.deploy import DeployRun, partition_report
from test.rosutil import domain_for

ROOT = Path(__file__).resolve().parents[2]
DEPLOYMENT = ROOT / "config/deployments/sec5_hosts.yaml"
LEASE_S = 0.2
NOTICE_LIMIT_S = 0.25 + 0.05      # the 250 ms goal plus the bridge picking the event up
REATTACH_LIMIT_S = 1.0     # the goal (bench_netns.py measures the spread)
RUN_LIMIT_S = 90.0

_REASON = netns.can_create()
pytestmark = pytest.mark.skipif(bool(_REASON), reason=f"network namespaces: {_REASON}")
if _REASON:
    print(f"test_netns_deployment skipped: {_REASON}", file=sys.stderr)


def sec5(duration: float, events: list, **fields) -> dict:
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw["thresholds_file"] = str(ROOT / "config/scenarios" / raw["thresholds_file"])
    raw |= {"duration": duration, "events": events, **fields}
    return raw


def ours(pid: int | None = None) -> tuple[set[str], set[str]]:
    """The namespaces of the deployments of process ``pid`` (default: this one), and the
    links of this namespace named like ours (a deployment makes none here)."""
    links = subprocess.run(["ip", "-o", "link", "show"], capture_output=True, text=True).stdout
    names = {line.split(":")[1].strip().split("@")[0] for line in links.splitlines()}
    tag = f"{netns.PREFIX}{os.getpid() if pid is None else pid}-"
    return ({n for n in netns.namespaces() if n.startswith(tag)},
            {n for n in names if n.startswith(netns.PREFIX)})


@pytest.fixture
def sec5_hosts():
    before = ours()
    yield deployment.load(str(DEPLOYMENT))
    assert ours() == before, "the deployment left namespaces or links behind"


def test_lockstep_across_namespaces_equals_the_offline_run(sec5_hosts, tmp_path):
    raw = sec5(3.0, [{"t": 2.0, "module": "m1", "actuator_effectiveness": 0.5}])
    scen = scenario.from_dict(raw)
    offline = runner.run(scen, plots=False)
    with DeployRun(sec5_hosts, raw, tmp_path, domain_id=domain_for(97)) as run:
        run.wait_started()
        summary = run.wait_done(RUN_LIMIT_S)
        events = run.fault_events()
        traffic = {h.name: run.network.link_stats(h.name) for h in sec5_hosts.hosts}
    assert summary["steps"] == offline.recorder.size
    for name in scen.names:
        e = offline.recorder.series(name, "q") - offline.recorder.series(name, "q_d")
        track = summary["tracking"][name]
        assert track["samples"] == e.size
        np.testing.assert_allclose(track["max_abs_rad"], np.abs(e).max(), atol=1e-6, rtol=0)
        np.testing.assert_allclose(track["rms_rad"], np.sqrt(np.mean(e * e)), atol=1e-6,
                                   rtol=0)
        assert summary["counters"][name]["missed"] == 0
        raised = [ev["t"] for ev in events[name] if ev["event"] == "fault_raised"]
        assert raised == pytest.approx(offline.metrics[name]["detections_s"],
                                       abs=scen.control_period)
    assert offline.metrics["m1"]["detections_s"], "the offline run must detect the fault"
    assert all(r["kind"] == "live" for r in summary["reconfigurations"])
    # every step's samples and command crossed the hosts' interfaces (UDP, not shared memory)
    for host in ("j1", "j2", "j3"):
        assert traffic[host]["rx_packets"] >= 2 * summary["steps"], traffic
        assert traffic[host]["tx_packets"] >= summary["steps"], traffic


def _run_partition(deploy, raw, tmp_path, host, *, at, length, domain, **kwargs):
    with DeployRun(deploy, raw, tmp_path, domain_id=domain, **kwargs) as run:
        t0 = run.wait_started()
        assert not run.wait_bridge_until(t0 + at), "the run ended before the cut"
        run.set_link(host, False)
        assert not run.wait_bridge_until(time.time() + length), "the run ended in the cut"
        run.set_link(host, True)
        summary = run.wait_done(RUN_LIMIT_S)
        events = run.fault_events()
        report = partition_report(deploy, summary, run.cuts)
    print(report)
    return summary, events, report


@pytest.mark.parametrize(("host", "policy"), [("j1", "brake"), ("j3", "brake"),
                                              ("j3", "limp")])
def test_a_module_cut_off_is_stopped_in_time_and_resumes_after_the_heal(sec5_hosts, tmp_path,
                                                                        host, policy):
    raw = sec5(5.0, [])                                         # fault-free: any flag is false
    summary, events, report = _run_partition(
        sec5_hosts, raw, tmp_path, host, at=0.8, length=0.5, policy=policy,
        domain=domain_for({"j1": 96, "j3": 98}[host] if policy == "brake" else 99))
    cut = "m" + host[1:]
    [row] = report["cuts"]
    assert row["module"] == cut and row["action"] == policy and row["lost_before_heal"]
    assert LEASE_S * 0.8 <= row["notice_s"] <= NOTICE_LIMIT_S, row
    assert row["reattach_s"] is not None and row["reattach_s"] <= REATTACH_LIMIT_S, row
    assert row["reattach_action"] == "release"
    assert report["false_losses"] == [], "a module that was not cut off was reported lost"
    others = [m for m in ("m1", "m2", "m3") if m != cut]
    for name in others:
        assert summary["counters"][name]["missed"] == 0
    assert summary["steps"] == summary["steps_planned"]
    assert events[cut] == [], "the module cut off raised a fault flag after the heal"
    assert {m: events[m] for m in others} == dict.fromkeys(others, []), \
        "a module that was not cut off raised a fault flag"


def test_the_bridge_cut_off_stops_every_joint_and_all_come_back(sec5_hosts, tmp_path):
    raw = sec5(4.0, [], control_rate=500.0,
               thresholds_file=str(ROOT / "config/scenarios/paper_sec5_500hz.thresholds.yaml"))
    summary, events, report = _run_partition(
        sec5_hosts, raw, tmp_path, "sim", at=1.2, length=0.5, mode="realtime",
        domain=domain_for(100))
    assert [r["module"] for r in report["cuts"]] == ["m1", "m2", "m3"]
    for row in report["cuts"]:
        assert row["action"] == "brake" and row["lost_before_heal"], row
        assert row["notice_s"] <= NOTICE_LIMIT_S, row
        assert row["reattach_s"] is not None and row["reattach_s"] <= REATTACH_LIMIT_S, row
    assert report["false_losses"] == []
    lost_at = {r["module"]: r["sim_t"] for r in summary["reconfigurations"] if r["kind"] == "lost"}
    assert events == {"m1": [], "m2": [], "m3": []}, \
        f"a fault flag through the bridge's partition (lost at t_sim {lost_at})"


def test_sigterm_of_mrr_deploy_leaves_nothing_behind(tmp_path):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_for(97)))
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrr_sim_bridge.tools.cli", "deploy", str(DEPLOYMENT),
         "--set", "duration=60", "--out", str(tmp_path)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    before = (set(), ours()[1])          # the child's namespaces cannot exist yet
    try:
        lines = []
        for line in proc.stdout:                # until the bridge steps
            lines.append(line)
            if "sim_bridge stepping" in line:
                break
        assert proc.poll() is None, "".join(lines)
        during, _ = ours(proc.pid)
        assert len(during) == 5, during                   # switch + 4 hosts
        pids = [int(p) for ns in during
                for p in netns.ip("netns", "pids", ns).stdout.split()]
        assert len(pids) >= 4
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, "".join(lines) + out
    assert "terminated" in out
    assert ours(proc.pid) == before
    alive = [p for p in pids if os.path.exists(f"/proc/{p}")]
    assert alive == [], f"processes left running: {alive}"
