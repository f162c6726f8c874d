"""`mrr up` end to end, and the introspection commands against what it starts.

1. A short Section V run (`--set duration=...`) runs to done with every module live, each
   module with its own state file, event log and log file, and exits 0; `mrr topic hz`
   during it reports the rate the bridge stepped at (the run lasts about 10 s of wall
   time so that hz, started once the status line says running, measures 3 s of it).
2. `--only m1` starts only the bridge and m1 (the bridge waits for the others): the graph
   shows exactly those nodes with default settings, a parameter round trip on the live m1
   works, `mrr topic echo` on a silent topic returns within its --wait, and SIGINT to
   `mrr up` leaves none of its children running.

A lockstep run keeps both cores of this machine busy with SCHED_FIFO node processes: a
normally scheduled process then gets little CPU (`mrr topic hz` did not even discover the
bridge within 10 s), so the hz command of test 1 is started at the nodes' priority.
"""
import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from mrr_ftc_nodes.core.latency import LatencyConfig
from test.rosutil import domain_for

CLI = [sys.executable, "-m", "mrr_sim_bridge.tools.cli"]


def _env(offset: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain_for(offset)), PYTHONUNBUFFERED="1",
                ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def _mrr(env, *args, timeout=60.0, fifo=False):
    return subprocess.run([*CLI, *args], env=env, capture_output=True, text=True,
                          timeout=timeout, preexec_fn=_as_nodes if fifo else None)


def _as_nodes() -> None:
    """In a child before exec: scheduled as the node processes are, where permitted, as
    ``chrt -f`` does (inherited by the processes it starts)."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(LatencyConfig().rt_priority))
    except PermissionError:
        pass


def _read_until(proc, pattern: str, timeout: float, seen: list[str]) -> re.Match:
    """Lines of ``proc``'s stdout (kept in ``seen``) until one matches ``pattern``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        match = re.search(pattern, line)
        if match:
            return match
    raise AssertionError(f"no line matching {pattern!r} within {timeout} s:\n{''.join(seen)}")


def _pids(started_line: str) -> dict[str, int]:
    return {name: int(pid) for name, pid in re.findall(r"(\w+) \(pid (\d+)\)", started_line)}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_mrr_up_runs_a_short_scenario_to_done_with_every_module_live(tmp_path):
    env = _env(87)
    run = tmp_path / "run"
    seen: list[str] = []
    up = subprocess.Popen([*CLI, "up", "paper_sec5", "--set", "duration=10", "--out",
                           str(run)], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    try:
        _read_until(up, r"live m1,m2,m3 .* running", 90.0, seen)
        hz = _mrr(env, "topic", "hz", "/mrr/m1/encoder", "--duration", "3", timeout=60.0,
                  fifo=True)
        rest, _ = up.communicate(timeout=120.0)
    finally:
        if up.poll() is None:
            up.send_signal(signal.SIGINT)
            up.wait(timeout=30)
    out = "".join(seen) + rest
    assert up.returncode == 0, out
    assert "done: 10001 of 10001 steps" in out
    summary = json.loads((run / "bridge_summary.json").read_text())
    assert sorted(summary["live"]) == ["m1", "m2", "m3"]
    for m in ("m1", "m2", "m3"):
        assert summary["counters"][m]["accepted"] >= 0.99 * summary["steps"]
        assert json.loads((run / "state" / f"{m}.state.json").read_text())["module"] == m
        assert (run / "state" / f"{m}.fault_events.jsonl").exists()
        assert "ready, threshold" in (run / "logs" / f"{m}.log").read_text()
    # the scenario's faults at 7 s (m1) reached the fault-event log of m1 only
    events = (run / "state" / "m1.fault_events.jsonl").read_text().splitlines()
    assert [json.loads(e)["event"] for e in events] == ["fault_raised"]
    assert (run / "state" / "m2.fault_events.jsonl").read_text() == ""

    assert hz.returncode == 0, hz.stderr
    rate = float(re.findall(r"average rate: ([\d.]+)", hz.stdout)[-1])
    # the encoder stream comes once per lockstep step: the bridge's own steps/s (over the
    # whole run, which varies by some 20 % on a shared machine)
    assert 0.5 * summary["steps_per_s"] < rate < 1.6 * summary["steps_per_s"], (rate, summary)


def test_mrr_up_only_starts_the_listed_and_sigint_leaves_no_child(tmp_path):
    env = _env(88)
    seen: list[str] = []
    up = subprocess.Popen([*CLI, "up", "paper_sec5", "--only", "m1", "--out",
                           str(tmp_path / "run")], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True)
    try:
        started = _read_until(up, r"^started .*", 60.0, seen).group(0)
        pids = _pids(started)
        assert set(pids) == {"m1", "sim_bridge"}
        _read_until(up, r"mrr module m3 --params-file", 10.0, seen)  # how to run the rest
        _read_until(up, r"waiting", 60.0, seen)                       # the bridge is up

        nodes = _mrr(env, "node", "list")                    # default settings
        assert nodes.returncode == 0, nodes.stderr
        listed = set(nodes.stdout.split())
        assert {"/mrr/sim_bridge", "/mrr/m1/joint_module"} <= listed, nodes.stdout
        assert not listed & {"/mrr/m2/joint_module", "/mrr/m3/joint_module"}

        t0 = time.monotonic()
        get = _mrr(env, "param", "get", "m1", "detector.threshold")
        startup = time.monotonic() - t0          # a CLI command's start-up and discovery
        assert get.returncode == 0, get.stderr
        assert float(get.stdout) == pytest.approx(0.0098, abs=5e-4)  # the shipped one
        put = _mrr(env, "param", "set", "/mrr/m1/joint_module", "detector.threshold",
                   "0.05")
        assert put.returncode == 0, put.stderr
        assert float(_mrr(env, "param", "get", "m1", "detector.threshold").stdout) == 0.05
        bad = _mrr(env, "param", "set", "m1", "detector.threshold", "-1")
        assert bad.returncode == 2 and "detector.threshold" in bad.stderr, bad.stderr
        names = _mrr(env, "param", "list", "m1").stdout.split()
        assert "detector.threshold" in names and "state_file" in names

        t0 = time.monotonic()         # a publisher, but no message: the bridge waits
        echo = _mrr(env, "topic", "echo", "/mrr/m1/encoder", "--wait", "3")
        took = time.monotonic() - t0
        assert echo.returncode == 1 and "no message within 3 s" in echo.stderr
        assert took < startup + 3.0 + 2.0, (took, startup)

        info = _mrr(env, "topic", "info", "/mrr/m1/command").stdout
        assert "Publisher count: 1" in info and "/mrr/m1/joint_module" in info
        assert "/mrr/sim_bridge: reliable, transient_local" in info
        node = _mrr(env, "node", "info", "sim_bridge").stdout
        assert "/joint_states: sensor_msgs/msg/JointState" in node
        assert "/mrr/m1/command: sensor_msgs/msg/JointState" in node

        up.send_signal(signal.SIGINT)
        rest, _ = up.communicate(timeout=30.0)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait()
    assert up.returncode == 130, "".join(seen) + rest
    assert [name for name, pid in pids.items() if _alive(pid)] == []
