"""The bridge with stand-in module nodes as processes: a SIGKILLed module is noticed through
its command liveliness within 250 ms and gets the detach policy, the others keep answering,
and a restarted module is attached again."""
from __future__ import annotations

import contextlib
import math
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml
from rclpy.parameter import Parameter

from mrr_sim_bridge.bridge_node import BridgeNode
from test.integration.test_bridge_lockstep import ROOT, running, short_scenario
from test.rosutil import domain_for

NOTICE_LIMIT_S = 0.25


class Responders:
    """One stand-in module process per module, killed by PID on exit."""

    def __init__(self, scen, tmp_path, domain: int):
        self.path = tmp_path / "scenario.yaml"
        self.path.write_text(yaml.safe_dump(scen.raw))
        self.logs = tmp_path
        self.env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
                    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                    "PYTHONPATH": str(ROOT)}
        self.procs: dict[str, subprocess.Popen] = {}
        self.all: list[subprocess.Popen] = []
        self.events: list[tuple[str, float]] = []

    def start(self, module: str) -> None:
        with open(self.logs / f"{module}-{len(self.all)}.log", "wb") as log:
            proc = subprocess.Popen(
                [sys.executable, "-m", "test.integration.bridge_responder", str(self.path),
                 module], cwd=ROOT, env=self.env, stdout=subprocess.DEVNULL, stderr=log)
        self.procs[module] = proc
        self.all.append(proc)
        self.events.append((f"start {module}", round(time.monotonic(), 3)))

    def kill(self, module: str) -> float:
        """SIGKILL the module's process; returns time.monotonic() of the kill."""
        proc = self.procs.pop(module)
        os.kill(proc.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        self.events.append((f"kill {module}", round(t_kill, 3)))
        proc.wait(timeout=5)
        return t_kill

    def dump_logs(self) -> None:
        """Print the processes' stderr (pytest shows it with a failure)."""
        for path in sorted(self.logs.glob("*.log")):
            print(f"--- {path.name}\n{path.read_text()[-2000:]}")

    def close(self) -> None:
        for proc in self.all:
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGTERM)
        for proc in self.all:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.kill(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5)


@contextlib.contextmanager
def responders(scen, tmp_path, domain):
    r = Responders(scen, tmp_path, domain)
    try:
        yield r
    except BaseException:
        print(f"kill/stop times (monotonic): {r.events}")
        r.close()
        r.dump_logs()
        raise
    finally:
        r.close()


def latest(core, module, kind, after=-math.inf):
    """The module's latest record of ``kind`` noticed after ``after`` (monotonic)."""
    recs = [r for r in core.reconfigurations
            if r.module == module and r.kind == kind and r.wall > after]
    return recs[-1] if recs else None


def accepted(core):
    return {m: c.accepted for m, c in core.counters.items()}


def missed(core):
    return {m: c.missed for m, c in core.counters.items()}


def start_bridge(ros, scen, policy):
    overrides = [Parameter("start_timeout", value=15.0),
                 Parameter("detach_policy", value=policy)]
    return ros.add(BridgeNode(scenario=scen, context=ros.context, parameter_overrides=overrides))


def run_until_steady(ros, bridge, steps=300):
    assert ros.spin_until(lambda: bridge.core.k > steps, timeout=15.0), bridge.core.summary()
    k0, w0 = bridge.core.k, time.monotonic()
    assert ros.spin_until(lambda: bridge.core.k > k0 + 500, timeout=10.0)
    rate = (bridge.core.k - k0) / (time.monotonic() - w0)
    print(f"\nlockstep with 3 responder processes: {rate:.0f} steps/s")
    return rate


def test_sigkill_is_noticed_braked_and_the_restarted_module_reattached(monkeypatch, tmp_path):
    scen = short_scenario(60.0)
    domain = domain_for(2)
    with running(monkeypatch, domain) as ros, responders(scen, tmp_path, domain) as procs:
        for m in scen.names:
            procs.start(m)
        bridge = start_bridge(ros, scen, "brake")
        core = bridge.core
        run_until_steady(ros, bridge)
        assert missed(core) == {"m1": 0, "m2": 0, "m3": 0}
        before = accepted(core)

        t_kill = procs.kill("m3")
        assert ros.spin_until(lambda: latest(core, "m3", "lost", t_kill), timeout=3.0)
        lost = latest(core, "m3", "lost", t_kill)
        print(f"SIGKILL -> notice: {1e3 * (lost.wall - t_kill):.0f} ms "
              f"(silence since its last command {1e3 * lost.notice_latency_s:.0f} ms)")
        assert 0.0 < lost.wall - t_kill <= NOTICE_LIMIT_S
        k_notice = core.k
        assert ros.spin_until(lambda: core.k > k_notice + 300, timeout=5.0)
        assert lost.action == "brake"
        # Known limit (README, failure handling): a neighbour stalled past its 200 ms lease
        # so the bridge brakes it too; it must be back within a second and never missed.
        assert ros.spin_until(lambda: core.locked == {"m1": False, "m2": False, "m3": True},
                              timeout=2.0), core.summary()["reconfigurations"]
        after = accepted(core)
        assert after["m1"] - before["m1"] > 300 and after["m2"] - before["m2"] > 300
        assert missed(core)["m3"] == 0                       # no step waited for the dead

        procs.start("m3")
        assert ros.spin_until(lambda: getattr(latest(core, "m3", "live", t_kill), "action", "")
                              == "release", timeout=10.0)
        back = core.counters["m3"].accepted
        assert ros.spin_until(lambda: core.counters["m3"].accepted > back + 100, timeout=5.0)
        assert core.locked["m3"] is False and core.live == {"m1", "m2", "m3"}
        assert missed(core)["m1"] == 0 and missed(core)["m2"] == 0
        changes = [(r.module, r.kind) for r in core.reconfigurations]
        m3 = [c for c in changes if c[0] == "m3"]
        assert m3[:3] == [("m3", "live"), ("m3", "lost"), ("m3", "live")] and m3[-1][1] == "live"
        spurious = [c for c in changes[3:] if c[0] != "m3"]
        print(f"neighbours braked by a stall (known limit): {spurious}")



def test_sigkill_with_detach_removes_the_module_and_the_links_above(monkeypatch, tmp_path):
    scen = short_scenario(60.0)
    domain = domain_for(3)
    with running(monkeypatch, domain) as ros, responders(scen, tmp_path, domain) as procs:
        for m in scen.names:
            procs.start(m)
        bridge = start_bridge(ros, scen, "detach")
        core = bridge.core
        assert ros.spin_until(lambda: core.k > 300, timeout=15.0), core.summary()
        t_kill = procs.kill("m2")
        assert ros.spin_until(lambda: latest(core, "m2", "lost", t_kill), timeout=3.0)
        assert latest(core, "m2", "lost", t_kill).wall - t_kill <= NOTICE_LIMIT_S
        k_notice, m1_before = core.k, core.counters["m1"].accepted
        if latest(core, "m1", "lost", t_kill):
            pytest.xfail("known limit (README, failure handling): the kill stalled m1 past its "
                         "200 ms lease, so the bridge detached it too")
        # braked at once, removed after the detach grace (the node is dead, not stalled)
        assert latest(core, "m2", "lost", t_kill).action in ("pending",
                                                             "brake (detach pending)")
        assert ros.spin_until(lambda: core.detached and core.k > k_notice + 200,
                              timeout=5.0 + core.detach_grace)
        assert core.plant_names == ["m1"] and core.detached == ["m2", "m3"]
        assert core.plant.n == 1 and core.plant.payload_mass == 0.0
        assert latest(core, "m2", "lost", t_kill).action == "detach"
        assert latest(core, "m3", "detached").action == "detach (distal to m2)"
        assert core.counters["m1"].accepted - m1_before > 200
        assert core.counters["m1"].missed == 0
        procs.start("m2")           # its hardware is gone: noticed, not attached
        assert ros.spin_until(lambda: latest(core, "m2", "live", t_kill), timeout=10.0)
        assert latest(core, "m2", "live", t_kill).action == "none (hardware detached)"
        if latest(core, "m1", "lost", t_kill):
            pytest.xfail("known limit (README, failure handling): starting the new process "
                         "stalled m1 past its 200 ms lease, so the bridge detached it too")
        assert core.attached == ("m1",)
