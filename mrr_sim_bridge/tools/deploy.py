"""``mrr deploy DEPLOYMENT``: a deployment description run on this machine, each host in a
network namespace of its own (root only), the sim_bridge and every joint_module process in
the namespace of the host the description puts it on.

:class:`DeployRun` is a context manager: entering it makes the namespaces and links
(:class:`~mrr_sim_bridge.tools.netns.Network`), writes the run's scenario and params files
and starts the module processes and then the bridge (lockstep by default, ``exit_on_done``,
its summary written to ``<out>/summary.json``); leaving it, on success, failure, Ctrl-C or
SIGTERM (:func:`termination_as_exception`), stops every process it started (SIGINT, then
SIGKILL after 5 s, by PID) and deletes every namespace. The children also get SIGKILL from
the kernel if the deploying process dies (``PR_SET_PDEATHSIG``), and the namespaces of a
deploying process that is gone are removed at the next start
(:func:`~mrr_sim_bridge.tools.netns.remove_stale`).

Every process gets its host's variables (:meth:`Deployment.host_environment`: domain,
discovery range, static peers, its own address for the Fast DDS profile) and no profile
file of the caller's: UDPv4 between hosts, no shared memory. A partition is
:meth:`DeployRun.set_link` (the host's switch port down, then up); :func:`partition_report`
reads the bridge's reconfiguration records against the times of the cuts.
"""
from __future__ import annotations

import contextlib
import ctypes
import json
import os
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

from mrr_ftc_nodes.core.params import ConfigError
from mrr_ftc_nodes.share import DDS_PROFILE_VARIABLES
from mrr_ftc_nodes.state_store import read_events
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.tools import netns
from mrr_sim_bridge.tools.demo import bridge_command, module_command, write_inputs
from mrr_sim_bridge.tools.deployment import BRIDGE, Deployment

STARTED = "starting with live modules"        # the bridge's log line when stepping starts
STOP_WAIT_S = 5.0
LOG_TAIL_LINES = 40       # of the bridge's log in the error when it fails (CI shows it)
PR_SET_PDEATHSIG = 1
STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


class Terminated(Exception):
    """SIGTERM (or SIGHUP) received: unwinds like Ctrl-C so that everything is torn down."""


@contextlib.contextmanager
def termination_as_exception():
    """Within the block SIGTERM and SIGHUP raise :class:`Terminated` (main thread only)."""
    def handler(signum, _frame):
        raise Terminated(signal.Signals(signum).name)

    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _die_with_parent() -> None:           # runs in the child between fork and exec
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


@dataclass
class Cut:
    """A partition of one host: its link down at ``down`` and up again at ``up`` (time.time())."""

    host: str
    down: float
    up: float | None = None


@dataclass
class DeployRun:
    """See the module docstring. ``bridge_params``: extra ``-p name:=value`` of the bridge."""

    deployment: Deployment
    scenario_raw: dict
    out: Path
    mode: str = "lockstep"
    policy: str = "brake"
    domain_id: int | None = None
    bridge_params: dict = field(default_factory=dict)
    tag: str | None = None
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    cuts: list[Cut] = field(default_factory=list)

    def __post_init__(self):
        self.out = Path(self.out)
        self.scenario = scenario_mod.from_dict(self.scenario_raw)
        self.deployment.check_scenario(self.scenario.names, f"scenario '{self.scenario.name}'")
        if self.domain_id is None:
            self.domain_id = self.deployment.domain_id
        if self.domain_id is None:
            self.domain_id = int(os.environ.get("ROS_DOMAIN_ID") or 1 + os.getpid() % 90)
        self.network: netns.Network | None = None
        self.summary_file = self.out / "summary.json"

    # ------------------------------------------------------------------ set-up, tear-down
    def __enter__(self) -> DeployRun:
        reason = netns.can_create()
        if reason:
            raise PermissionError(f"mrr deploy: {reason}")
        netns.remove_stale()
        hosts = {h.name: h.address for h in self.deployment.hosts}
        self.network = netns.Network(hosts, self.deployment.subnet.prefixlen, self.tag,
                                     static_arp=self.deployment.static_arp)
        try:
            self.network.__enter__()
            self.scen_file, self.params_file = write_inputs(self.scenario_raw, self.out)
            self.logs, self.state = self.out / "logs", self.out / "state"
            for folder in (self.logs, self.state):      # a new run starts from nothing
                shutil.rmtree(folder, ignore_errors=True)
                folder.mkdir(parents=True)
            self.summary_file.unlink(missing_ok=True)
            self.start_modules()
            self.start_bridge()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Stop every process started (by PID), then delete the namespaces; idempotent.
        Ctrl-C and SIGTERM wait meanwhile (a second one does not cut the tear-down short)."""
        held = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            self._close()
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)

    def _close(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_WAIT_S
        for proc in self.procs.values():
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if self.network is not None:
            self.network.close()

    # ------------------------------------------------------------------ processes
    def environment(self, host) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if k not in DDS_PROFILE_VARIABLES
               and k not in ("ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY")}
        env |= self.deployment.host_environment(host, self.domain_id)
        env["PYTHONUNBUFFERED"] = "1"
        return env

    def _start(self, name: str, host, cmd: list[str]) -> subprocess.Popen:
        log = (self.logs / f"{name}.log").open("a")
        self.procs[name] = proc = subprocess.Popen(
            self.network.exec_prefix(host.name) + cmd, env=self.environment(host), stdout=log,
            stderr=subprocess.STDOUT, preexec_fn=_die_with_parent)
        log.close()
        return proc

    def start_modules(self) -> None:
        for module, host in self.deployment.modules.items():
            folder = self.state / host.name
            folder.mkdir(parents=True, exist_ok=True)
            self._start(module, host, module_command(module, self.params_file, folder))

    def start_bridge(self) -> None:
        cmd = bridge_command(self.scen_file.resolve(), self.policy, self.mode)
        params = {"exit_on_done": "true", "summary_file": str(self.summary_file.resolve())}
        params |= {k: str(v) for k, v in self.bridge_params.items()}
        for key, value in params.items():
            cmd += ["-p", f"{key}:={value}"]
        self._start(BRIDGE, self.deployment.bridge_host, cmd)

    def bridge_log(self) -> str:
        return (self.logs / f"{BRIDGE}.log").read_text(errors="replace")

    def bridge_log_tail(self, lines: int = LOG_TAIL_LINES) -> str:
        """The last ``lines`` lines of the bridge's log (where a traceback ends up)."""
        return "\n".join(self.bridge_log().splitlines()[-lines:])

    def _bridge_failed(self, what: str) -> RuntimeError:
        return RuntimeError(f"{what}; see {self.logs / BRIDGE}.log, which ends:\n"
                            f"{self.bridge_log_tail()}")

    def _check_bridge(self) -> None:
        code = self.procs[BRIDGE].poll()
        if code not in (None, 0):
            raise self._bridge_failed(f"sim_bridge exited with {code}")

    def wait_started(self, timeout: float = 60.0, poll: float = 0.02) -> float:
        """Wait until the bridge steps (its log says so); the time.time() it was seen."""
        deadline = time.monotonic() + timeout
        while STARTED not in self.bridge_log():
            self._check_bridge()
            if time.monotonic() > deadline:
                raise TimeoutError(f"the bridge did not start stepping within {timeout:g} s; "
                                   f"see {self.logs}")
            time.sleep(poll)        # polls a file written by another process
        return time.time()

    def wait_bridge_until(self, wall_time: float) -> bool:
        """Wait until time.time() reaches ``wall_time`` or the bridge exits (True)."""
        try:
            self.procs[BRIDGE].wait(timeout=max(0.0, wall_time - time.time()))
        except subprocess.TimeoutExpired:
            return False
        return True

    def wait_done(self, timeout: float = 600.0) -> dict:
        """Wait for the bridge to finish the run and exit; its summary."""
        try:
            code = self.procs[BRIDGE].wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            raise TimeoutError(f"the run did not finish within {timeout:g} s wall; see "
                               f"{self.logs}") from None
        if code != 0 or not self.summary_file.is_file():
            raise self._bridge_failed(f"sim_bridge exited with {code} without a summary")
        return json.loads(self.summary_file.read_text())

    # ------------------------------------------------------------------ partitions, results
    def set_link(self, host: str, up: bool) -> float:
        """The host's link up or down; the time.time() right after the change."""
        self.deployment.host(host)
        self.network.set_link(host, up)
        now = time.time()
        if not up:
            self.cuts.append(Cut(host, now))
        else:
            for cut in reversed(self.cuts):
                if cut.host == host and cut.up is None:
                    cut.up = now
                    break
        return now

    def fault_events(self) -> dict[str, list[dict]]:
        """Each module's fault events (raised/cleared), from the event log of its host."""
        out = {m: [] for m in self.deployment.modules}
        for host in self.deployment.hosts:
            for event in read_events(self.state / host.name / "fault_events.jsonl"):
                out.setdefault(event["module"], []).append(event)
        return out


def partition_report(deployment: Deployment, summary: dict, cuts: list[Cut]) -> dict:
    """Per cut and module behind it: wall time from the cut to the bridge's 'lost' notice
    and the action taken, and from the heal to its 'live' notice; plus the 'lost' notices of
    modules no cut explains (a healthy module reported lost)."""
    records = summary["reconfigurations"]
    rows, explained = [], set()
    for cut in cuts:
        host = deployment.host(cut.host)
        behind = (list(deployment.modules) if BRIDGE in host.runs
                  else [m for m in host.runs if m != BRIDGE])
        end = cut.up if cut.up is not None else float("inf")
        for module in behind:
            lost = next((r for r in records if r["module"] == module and r["kind"] == "lost"
                         and cut.down <= r["wall_time"]), None)
            live = next((r for r in records if r["module"] == module and r["kind"] == "live"
                         and cut.up is not None and r["wall_time"] >= cut.up), None)
            if lost is not None:
                explained.add(id(lost))
            rows.append({"host": cut.host, "module": module,
                         "notice_s": None if lost is None else lost["wall_time"] - cut.down,
                         "action": None if lost is None else lost["action"],
                         "lost_before_heal": lost is not None and lost["wall_time"] < end,
                         "reattach_s": None if live is None else live["wall_time"] - cut.up,
                         "reattach_action": None if live is None else live["action"]})
    false_losses = [r for r in records if r["kind"] == "lost" and id(r) not in explained]
    return {"cuts": rows, "false_losses": false_losses}


# ---------------------------------------------------------------------- the CLI command
def parse_partition(text: str) -> tuple[str, float, float]:
    """``HOST@AT+FOR``: down AT wall seconds after the bridge started stepping, for FOR."""
    host, sep, rest = text.partition("@")
    at, plus, length = rest.partition("+")
    try:
        at_s, for_s = float(at), float(length)
    except ValueError:
        at_s = for_s = -1.0
    if not sep or not plus or not host or at_s < 0.0 or not 0.0 < for_s <= 60.0:
        raise ConfigError(f"--partition {text}: expected HOST@AT+FOR with AT >= 0 and "
                          "0 < FOR <= 60 wall seconds, e.g. j3@1+0.5")
    return host, at_s, for_s


def run_cli(deployment: Deployment, scenario_raw: dict, out: Path, *, mode: str, policy: str,
            partitions: list[tuple[str, float, float]], timeout: float,
            echo=print) -> int:
    """What ``mrr deploy`` does: print the plan, run, apply the partitions, print results."""
    for host, _, _ in partitions:
        deployment.host(host)
    with termination_as_exception(), DeployRun(deployment, scenario_raw, out, mode=mode,
                                               policy=policy) as run:
        for h in deployment.hosts:
            env = deployment.host_environment(h, run.domain_id)
            echo(f"host {h.name:8} {h.address:15} netns {run.network.names[h.name]:22} "
                 f"runs {', '.join(h.runs)}; " + " ".join(f"{k}={v}" for k, v in env.items()))
        t0 = run.wait_started()
        echo(f"sim_bridge stepping ({mode}); logs in {run.logs}")
        plan = sorted([(at, "down", host) for host, at, _ in partitions]
                      + [(at + length, "up", host) for host, at, length in partitions])
        for at, what, host in plan:
            if run.wait_bridge_until(t0 + at):
                break                           # the run ended first
            run.set_link(host, what == "up")
            echo(f"[wall +{time.time() - t0:6.3f} s] link of host {host} {what}")
        summary = run.wait_done(timeout)
        echo(f"done: {summary['steps']} steps ({summary['sim_time_s']:.3f} s simulated) in "
             f"{summary['wall_time_s']:.2f} s wall = {summary['steps_per_s'] or 0:.0f} "
             "steps/s")
        for module, c in summary["counters"].items():
            echo(f"  {module} (host {deployment.modules[module].name}): "
                 + ", ".join(f"{k} {v}" for k, v in c.items()))
        for r in summary["reconfigurations"]:
            echo(f"  {r['module']} {r['kind']} at t_sim {r['sim_t']:.3f} s: {r['action']}")
        report = partition_report(deployment, summary, run.cuts)
        for row in report["cuts"]:
            notice = "never" if row["notice_s"] is None else f"{1e3 * row['notice_s']:.0f} ms"
            back = ("never" if row["reattach_s"] is None
                    else f"{1e3 * row['reattach_s']:.0f} ms")
            echo(f"  partition of {row['host']}: {row['module']} lost after {notice} "
                 f"({row['action']}), live again {back} after the heal")
        for module, events in run.fault_events().items():
            for e in events:
                echo(f"  {module}: {e.get('event')} at t_sim {e.get('t')}")
        echo(f"wrote {run.summary_file}")
    return 0
