"""SIGKILL stress: real joint_module processes killed one at a time and restarted, under a
lockstep bridge; does the bridge ever report a HEALTHY module lost?

    .venv/bin/python bench/bench_kill.py [--kills 30] [--modules 3] [--transport default]
        [--profile FILE] [--cli-starts] [--signal KILL|INT] [--max-load L] [--json FILE]

The bridge runs in this process (lockstep, brake policy, Section V modules, a scenario far
longer than the run); every module is its own process (``python -m
mrr_ftc_nodes.joint_module_node``, the demo's command with a state file). One cycle per kill:

1. wait ``--gap`` s with every module attached (with ``--cli-starts``: start one short-lived
   ROS process, ``python -m mrr_ftc_nodes.cli node list`` / ``topic list`` / ``topic echo``,
   and wait until it has exited, so its start and stop fall in the gap);
2. SIGKILL the next module in rotation, wait until the bridge reports it lost;
3. start it again with the same command, wait until the bridge re-attached it (a 'live'
   reconfiguration acted upon: 'release' or 'attach').

Every 'lost' reconfiguration that is not the notice of a kill is a HEALTHY module reported
lost (goal 0); each is printed with its time relative to the last kill and what was going
on. Printed at the end: kills done, healthy losses, SIGKILL -> notice latency (goal
<= 250 ms), restart -> re-attach time, steps/s (before the first kill and over the run),
missed steps, and how long the bridge kept a killed module's encoder reader matched
(the DDS participant lease).

Transport: ``--transport`` sets FASTDDS_BUILTIN_TRANSPORTS (DEFAULT is left unset, UDPv4,
SHM) in this process before rclpy.init and so in every child. Note: with
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, rmw_fastrtps (Jazzy) disables the builtin
transports and installs its own SHM + UDPv4 pair, so the variable has no effect there; the
run prints whether shared memory is really in use (the bridge process maps other processes'
SHM ports). ``--profile`` replaces the project's Fast DDS profile (UDPv4 on loopback, no
shared memory) for every process, e.g. with one that leaves shared memory on, to compare.

Each healthy loss also says whether it is explained by CPU starvation (the lost module's
main thread, which asserts its liveliness, or the bridge's threads, which receive it, were
runnable but waiting for a CPU >= STARVED_MS over the lease before the notice, from
/proc/<pid>/task/*/schedstat), how far the lockstep got and whom it awaited meanwhile, and
the last change of any module's command writers the bridge saw. The run is fault-free
(Section V with its calibrated thresholds for 3 modules at 1 kHz), so every fault flag in
the modules' event log is printed as a false one (goal 0). ``--signal INT`` stops
modules cleanly instead of SIGKILL; ``--max-load`` first waits for a quieter machine (it
is shared: the load average during the run is printed). A ROS domain with other nodes on
it is refused, and the run is aborted if foreign nodes join it.

After the run the shared-memory files owned by the processes this run SIGKILLed (their
own segment and ports, recorded from /proc/locks before each kill) are removed if nobody
holds them any more (``--keep-shm`` keeps them); nothing else in /dev/shm is touched.

Bounded: ``--wall-limit`` s at most; each wait has its own timeout. Asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import rclpy
import yaml
from bench_lockstep import chain_raw, sec5_raw
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from mrr_ftc_nodes import protocol
from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.lean_loop import STALL_WARN_S, LeanLoop
from mrr_ftc_nodes.share import configure_dds
from mrr_ftc_nodes.state_store import read_events
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.bridge_node import BridgeNode
from mrr_sim_bridge.tools.demo import module_command

ROOT = Path(__file__).resolve().parents[1]
TRANSPORTS = {"default": None, "udp": "UDPv4", "shm": "SHM"}
NOTICE_GOAL_S = 0.25
# A healthy loss counts as explained by CPU starvation when, over the lease before the
# notice, the lost module's main thread (which asserts its liveliness) or the bridge
# process's threads (which receive the assertions) were runnable but waiting for a CPU at
# least this long in total (or half the window, when it had to be widened to the nearest
# samples): the lease is 200 ms and the module asserts every 50 ms.
STARVED_MS = 100
CLI_COMMANDS = (("node", "list", "--wait", "0.5"),
                ("topic", "list", "--wait", "0.5"),
                ("topic", "echo", "/mrr/m1/fault", "--count", "1"))


# ---------------------------------------------------------------------- shared memory
def _shm_inodes() -> dict[int, str]:
    out = {}
    with os.scandir("/dev/shm") as it:
        for e in it:
            if e.name.startswith("fastrtps_"):
                try:
                    out[e.inode()] = e.name
                except OSError:
                    pass
    return out


def _locked_inodes(pid: int | None = None) -> set[int]:
    """Inodes of files flock'ed (by ``pid``, or by anyone)."""
    out = set()
    try:
        with open("/proc/locks") as f:
            for line in f:
                parts = line.split()
                if len(parts) < 6 or parts[1] != "FLOCK":
                    continue
                if pid is not None and parts[4] != str(pid):
                    continue
                try:
                    out.add(int(parts[5].split(":")[2]))
                except (IndexError, ValueError):
                    pass
    except OSError:
        pass
    return out


def owned_shm(pid: int) -> list[tuple[str, int]]:
    """Fast DDS files of ``pid``'s own (its segment and listening ports): (name, inode of the
    ``_el`` lock file it holds)."""
    inodes = _shm_inodes()
    return [(inodes[i][:-3], i) for i in _locked_inodes(pid)
            if i in inodes and inodes[i].endswith("_el")]


def remove_zombies(owned: list[tuple[str, int]]) -> tuple[int, int]:
    """Remove recorded files whose lock file is still the same one and held by nobody;
    returns (recorded files still there, files removed)."""
    locked, left, removed = _locked_inodes(), 0, 0
    for name, inode in owned:
        lock = Path("/dev/shm") / f"{name}_el"
        try:
            if lock.stat().st_ino != inode:
                continue
        except OSError:
            continue
        left += 1
        if inode in locked:
            continue
        for path in (Path("/dev/shm") / name, lock):
            try:
                path.unlink()
                removed += 1
            except OSError:
                pass
    return left, removed


def shm_peer_ports() -> int:
    """Other processes' Fast DDS SHM ports mapped by this process (>0: SHM in use)."""
    own = _locked_inodes(os.getpid())
    mapped = set()
    with open("/proc/self/maps") as f:
        for line in f:
            path = line.split()[-1]
            if path.startswith("/dev/shm/fastrtps_port"):
                mapped.add(path)
    peers = 0
    for path in mapped:
        try:
            lock = os.stat(path + "_el").st_ino
        except OSError:
            peers += 1
            continue
        peers += lock not in own
    return peers


# ---------------------------------------------------------------------- CPU starvation
def _schedstat(path: str) -> tuple[int, int]:
    """(ns on a CPU, ns runnable but waiting for one) of a thread."""
    try:
        with open(path) as f:
            run, wait, _ = f.read().split()
        return int(run), int(wait)
    except (OSError, ValueError):
        return 0, 0


def sched_sample(pid: int) -> tuple[int, int, int, int]:
    """(run, wait) of the main thread and (run, wait) summed over all threads [ns]."""
    main = _schedstat(f"/proc/{pid}/task/{pid}/schedstat")
    run = wait = 0
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        tids = []
    for tid in tids:
        r, w = _schedstat(f"/proc/{pid}/task/{tid}/schedstat")
        run, wait = run + r, wait + w
    return main[0], main[1], run, wait


# ---------------------------------------------------------------------- records
@dataclass
class Kill:
    module: str
    pid: int
    t_kill: float
    t_notice: float | None = None
    silence_s: float | None = None      # bridge's notice_latency_s (since its last command)
    t_restart: float | None = None
    t_live: float | None = None         # 'live' notice of the new process
    t_attached: float | None = None     # seen acted upon ('release'/'attach')
    t_unmatched: float | None = None    # the dead process's encoder reader gone

    @property
    def notice_s(self):
        return None if self.t_notice is None else self.t_notice - self.t_kill

    @property
    def reattach_s(self):
        return None if self.t_attached is None else self.t_attached - self.t_restart


@dataclass
class FalseLoss:
    module: str
    kind: str                           # 'neighbour' | 'restarting' (the restarted module
    #                                     itself, lost again before it was re-attached)
    wall_time: float
    after_kill_s: float | None          # since the last SIGKILL (any module)
    after_attach_s: float | None        # since the last re-attachment of a killed module
    during: str                         # what the bench was doing
    silence_s: float | None             # bridge's notice_latency_s
    # CPU over the 200 ms before the notice (the lease), from /proc/<pid>/task/*/schedstat,
    # per process ('bridge' = this one): ms on a CPU and ms runnable but waiting for one,
    # of the main thread (rclpy: where a module asserts its liveliness) and of all threads
    cpu_ms: dict = field(default_factory=dict)
    bench_loop_gap_ms: float | None = None   # longest pause of this process's spin loop
    writer_event: str = ""              # the last change of any module's command writers

    @property
    def cpu_known(self) -> bool:
        """CPU figures cover at least half the lease (the sampler runs every 40 ms)."""
        return self.cpu_ms.get("bridge", {}).get("window_ms", 0) >= 100

    @property
    def starved(self) -> bool:
        lost, bridge = self.cpu_ms.get(self.module, {}), self.cpu_ms.get("bridge", {})
        limit = max(STARVED_MS, 0.5 * bridge.get("window_ms", 0))   # a widened window
        return (lost.get("main_wait", 0) >= limit or bridge.get("all_wait", 0) >= limit)


@dataclass
class Run:
    kills: list[Kill] = field(default_factory=list)
    false_losses: list[FalseLoss] = field(default_factory=list)
    cli_runs: int = 0
    not_noticed: int = 0
    not_reattached: int = 0


# ---------------------------------------------------------------------- the domain
class ForeignDomain(RuntimeError):
    """Another engineer's (or test's) ROS nodes on this ROS_DOMAIN_ID: figures worthless."""


def foreign_nodes(node, modules) -> list[str]:
    """Nodes on the domain that are neither ours nor this bench's CLI processes (a module
    process shows a short-lived ``/joint_module_args`` node while it starts)."""
    ours = {("sim_bridge", protocol.NAMESPACE_ROOT), (node.get_name(), node.get_namespace())}
    ours |= {("joint_module", protocol.namespace(m)) for m in modules}
    return [f"{ns.rstrip('/')}/{name}" for name, ns in node.get_node_names_and_namespaces()
            if (name, ns) not in ours and not name.startswith(("mrr_cli_", "joint_module"))]


def domain_in_use(wait_s: float = 1.5) -> list[str]:
    """ROS nodes already on this domain (discovery given ``wait_s``)."""
    rclpy.init()
    try:
        probe = rclpy.create_node("bench_kill_probe")
        end = time.monotonic() + wait_s
        while time.monotonic() < end:
            rclpy.spin_once(probe, timeout_sec=0.05)
        found = foreign_nodes(probe, ())
        probe.destroy_node()
        return found
    finally:
        rclpy.try_shutdown()


# ---------------------------------------------------------------------- the bench
class Bench:
    def __init__(self, args, folder: Path):
        self.args, self.folder = args, folder
        # Section V with its calibrated thresholds (armed at once), so that every fault
        # flag of this fault-free run counts; other sizes and rates learn theirs (auto)
        sec5 = args.modules == 3 and args.rate == 1000.0
        raw = (sec5_raw(args.duration) if sec5
               else chain_raw(args.modules, args.duration, args.rate))
        self.thresholds = "calibrated (Section V)" if sec5 else "auto (commissioning 8 s)"
        scen_file = folder / "scenario.yaml"
        scen_file.write_text(yaml.safe_dump(raw))
        self.scen = scen = scenario_mod.load(scen_file)
        params = folder / "params.yaml"
        params.write_text(scenario_mod.params_file_text(scen, str(scen_file)))
        self.commands = {m: [*module_command(m, params, folder / "state"),
                             "--log-level", "warn"] for m in scen.names}
        self.env = dict(os.environ)
        self.log = (folder / "processes.log").open("ab")
        self.procs: dict[str, subprocess.Popen] = {}
        self.all_procs: list[subprocess.Popen] = []
        self.owned: list[tuple[str, int]] = []
        self.run = Run()
        self.activity = "starting"
        self._seen = 0
        self._counts: dict[str, int] = {}
        self._writers: dict[str, int] = {}
        # (time, module, before, after): command writers the bridge's graph sees; a dead
        # process's writer goes at its participant lease, a restarted one's comes at discovery
        self.writer_events: list[tuple[float, str, int, int]] = []
        self._next_count_poll = 0.0
        self._next_foreign_poll = 0.0
        self._pending_unmatch: dict[str, list[Kill]] = {m: [] for m in scen.names}
        self._sched: list[tuple[float, dict]] = []      # (time, {name: sched_sample})
        self._next_sched = 0.0
        self._loop: list[float] = []                     # spin loop timestamps
        self.loads: list[float] = []                     # 1-minute load average, sampled
        for m in scen.names:
            self.start(m)
        rclpy.init()
        self.bridge = BridgeNode(scenario=scen, parameter_overrides=[
            Parameter("mode", value="lockstep"), Parameter("detach_policy", value="brake"),
            Parameter("start_timeout", value=60.0)])
        # as the bridge's main(): once the node and its DDS threads exist
        self.latency = latency.apply(self.bridge.latency,
                                     main_thread=self.bridge.latency_main_thread)
        self.core = self.bridge.core
        rclpy.logging.set_logger_level(self.bridge.get_logger().name,
                                       rclpy.logging.LoggingSeverity.ERROR)
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(self.bridge)
        self.deadline = time.monotonic() + args.wall_limit

    # -- processes
    def start(self, module: str) -> subprocess.Popen:
        proc = subprocess.Popen(self.commands[module], env=self.env, stdout=self.log,
                                stderr=subprocess.STDOUT)
        latency.start_at_fifo(proc.pid)         # as the demo does
        self.procs[module] = proc
        self.all_procs.append(proc)
        return proc

    def print_start_failure(self) -> None:
        """What a start that never completed leaves to read: the lockstep state, each
        module process's state, and the tail of their common log."""
        core = self.core
        print(f"  lockstep step {core.k}, phase {core.phase.value}, live {sorted(core.live)}, "
              f"on probation {sorted(core.probation)}, awaiting {sorted(core.awaiting)}; "
              + ", ".join(f"{m}: {'running' if p.poll() is None else f'exit {p.returncode}'}"
                          for m, p in self.procs.items()), flush=True)
        self.log.flush()
        tail = (self.folder / "processes.log").read_bytes()[-4000:].decode(errors="replace")
        print("  module processes' log (last 4,000 bytes):\n" + tail, flush=True)

    def close(self) -> None:
        try:
            self.ex.shutdown()
            self.bridge.destroy_node()
        finally:
            rclpy.try_shutdown()
            for p in self.all_procs:
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
            for p in self.all_procs:
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            self.log.close()

    # -- spinning and watching
    def spin(self, until, timeout: float) -> bool:
        """Run the bridge on its lean loop (as its main() does) until ``until()`` or the
        timeout; whether ``until()`` held."""
        end = min(time.monotonic() + timeout, self.deadline)
        reached = [False]

        def stop() -> bool:
            self.watch()
            reached[0] = bool(until())
            return reached[0] or time.monotonic() >= end

        LeanLoop(self.bridge, self.bridge.lean_group, self.ex).run(stop=stop)
        return reached[0]

    def sample_cpu(self, now: float, force: bool = False) -> None:
        self._loop.append(now)
        if len(self._loop) > 8000:
            del self._loop[:4000]
        if now < self._next_sched and not force:
            return
        self._next_sched = now + 0.04
        sample = {m: sched_sample(p.pid) for m, p in self.procs.items() if p.poll() is None}
        sample["bridge"] = sched_sample(os.getpid())
        sample["_lockstep"] = (self.core.k, tuple(sorted(self.core.awaiting)))
        self._sched.append((now, sample))
        self.loads.append(os.getloadavg()[0])
        while self._sched and now - self._sched[0][0] > 10.0:   # a suspect's record comes late
            self._sched.pop(0)

    def cpu_before(self, t_end: float, window: float = 0.2) -> tuple[dict, float | None]:
        """CPU figures per process over [t_end - window, t_end] and the longest loop gap."""
        if not self._sched:
            return {}, None
        t0 = t_end - window
        # the samples around the window (it widens when this process itself did not get to
        # sample, which is a sign of starvation too)
        before = [e for e in self._sched if e[0] <= t0 + 0.02]
        after = [e for e in self._sched if e[0] >= t_end - 0.02]
        first = before[-1] if before else self._sched[0]
        last = after[0] if after else self._sched[-1]
        out = {}
        for name, b in last[1].items():
            a = first[1].get(name)
            if a is None or last[0] <= first[0] or name == "_lockstep":
                continue
            d = [(y - x) / 1e6 for x, y in zip(a, b, strict=True)]
            out[name] = {"window_ms": round(1e3 * (last[0] - first[0])),
                         "main_run": round(d[0], 1), "main_wait": round(d[1], 1),
                         "all_run": round(d[2], 1), "all_wait": round(d[3], 1)}
        inside = [e[1]["_lockstep"] for e in self._sched if first[0] <= e[0] <= last[0]]
        if inside:
            awaited: dict[str, int] = {}
            for _, names in inside:
                for n in names:
                    awaited[n] = awaited.get(n, 0) + 1
            out["_lockstep"] = {"steps": inside[-1][0] - inside[0][0], "samples": len(inside),
                                "awaited": awaited}
        loop = [t for t in self._loop if t0 - 0.05 <= t <= t_end + 0.01]
        gap = max((b - a for a, b in zip(loop, loop[1:], strict=False)), default=None)
        return out, None if gap is None else 1e3 * gap

    def watch(self) -> None:
        """Classify new reconfigurations; poll the encoder readers' match counts."""
        recs = self.core.reconfigurations
        self.sample_cpu(time.monotonic(), force=self._seen < len(recs))
        while self._seen < len(recs):
            rec = recs[self._seen]
            self._seen += 1
            if rec.kind != "lost":
                continue
            kill = self._open_kill(rec.module, rec.wall)
            if kill is not None:
                kill.t_notice, kill.silence_s = rec.wall, rec.notice_latency_s
                continue
            last = self.run.kills[-1] if self.run.kills else None
            restarting = (last is not None and last.module == rec.module
                          and last.t_attached is None)
            after = None if last is None else rec.wall - last.t_kill
            attached = [k.t_attached for k in self.run.kills if k.t_attached is not None]
            since = rec.wall - attached[-1] if attached else None
            fl = FalseLoss(rec.module, "restarting" if restarting else "neighbour",
                           rec.wall_time, after, since, self.activity, rec.notice_latency_s)
            fl.cpu_ms, fl.bench_loop_gap_ms = self.cpu_before(rec.wall)
            before = [e for e in self.writer_events if e[0] <= rec.wall + 0.02]
            if before:
                t, m, a, b = before[-1]
                fl.writer_event = f"{m} {a}->{b} {1e3 * (rec.wall - t):.0f} ms before"
            self.run.false_losses.append(fl)
            print(f"    HEALTHY {rec.module} reported lost ({fl.kind}; {self.activity}; "
                  + (f"{1e3 * after:.0f} ms after the last SIGKILL; " if after is not None
                     else "")
                  + (f"{1e3 * since:.0f} ms after the last re-attachment; " if since is not None
                     else "")
                  + (f"{1e3 * rec.notice_latency_s:.0f} ms after its last command)"
                     if rec.notice_latency_s is not None else "never answered)"),
                  flush=True)
            print(f"      {cpu_text(fl)}", flush=True)
        now = time.monotonic()
        if now >= self._next_count_poll:
            self._next_count_poll = now + 0.02
            for m in self.scen.names:
                w = self.bridge.count_publishers(protocol.topic(m, protocol.COMMAND))
                if w != self._writers.get(m, w):
                    self.writer_events.append((now, m, self._writers[m], w))
                self._writers[m] = w
                n = self.bridge.count_subscribers(protocol.topic(m, protocol.ENCODER))
                before = self._counts.get(m, n)
                self._counts[m] = n
                for _ in range(max(0, before - n)):     # a reader gone: the oldest dead one
                    if self._pending_unmatch[m]:
                        self._pending_unmatch[m].pop(0).t_unmatched = now
        if now >= self._next_foreign_poll:
            self._next_foreign_poll = now + 0.5
            foreign = foreign_nodes(self.bridge, self.scen.names)
            foreign += [protocol.topic(m, protocol.ENCODER) for m in self.scen.names
                        if self.bridge.count_publishers(protocol.topic(m, protocol.ENCODER)) > 1]
            if foreign:
                raise ForeignDomain(", ".join(foreign))

    def _open_kill(self, module: str, wall: float) -> Kill | None:
        for k in reversed(self.run.kills):
            if k.module == module:
                return k if k.t_notice is None and wall >= k.t_kill else None
        return None

    def attached_again(self, kill: Kill) -> bool:
        for rec in reversed(self.core.reconfigurations):
            if rec.module == kill.module and rec.wall >= kill.t_restart:
                if rec.kind == "live" and rec.action in ("release", "attach"):
                    if kill.t_live is None:
                        kill.t_live = rec.wall
                    return True
        return False

    def all_attached(self) -> bool:
        core = self.core
        return (core.phase.value in ("idle", "awaiting") and core.live == set(self.scen.names)
                and not core.probation and not any(core.locked.values()))

    # -- the cycle
    def cli_start(self, i: int) -> None:
        cmd = [sys.executable, "-m", "mrr_ftc_nodes.cli", *CLI_COMMANDS[i % len(CLI_COMMANDS)]]
        self.activity = f"cli '{' '.join(CLI_COMMANDS[i % len(CLI_COMMANDS)])}'"
        proc = subprocess.Popen(cmd, env=self.env, stdout=subprocess.DEVNULL, stderr=self.log)
        self.all_procs.append(proc)
        if not self.spin(lambda: proc.poll() is not None, timeout=15.0):
            proc.send_signal(signal.SIGINT)
            self.spin(lambda: proc.poll() is not None, timeout=5.0)
        self.run.cli_runs += 1
        self.activity = "gap after a cli process"
        self.spin(lambda: False, timeout=0.5)

    def kill_cycle(self, i: int) -> None:
        args = self.args
        module = self.scen.names[i % len(self.scen.names)]
        self.activity = "gap"
        self.spin(self.all_attached, timeout=10.0)
        if args.cli_starts:
            self.cli_start(i)
        self.activity = "gap"
        self.spin(lambda: False, timeout=args.gap)
        proc = self.procs[module]
        self.owned += owned_shm(proc.pid)
        self.activity = f"waiting for the notice of {module}'s kill"
        os.kill(proc.pid, signal.SIGKILL if args.signal == "KILL" else signal.SIGINT)
        kill = Kill(module, proc.pid, time.monotonic())
        self.run.kills.append(kill)
        self._pending_unmatch[module].append(kill)
        if not self.spin(lambda: proc.poll() is not None, timeout=10.0):
            proc.kill()
        proc.wait(timeout=5)
        if not self.spin(lambda: kill.t_notice is not None, timeout=5.0):
            self.run.not_noticed += 1
        self.activity = f"{module} restarting"
        kill.t_restart = time.monotonic()
        self.start(module)
        if self.spin(lambda: self.attached_again(kill), timeout=args.attach_timeout):
            kill.t_attached = time.monotonic()
        else:
            self.run.not_reattached += 1
        notice = ("not noticed" if kill.notice_s is None
                  else f"noticed {1e3 * kill.notice_s:.0f} ms")
        back = ("NOT re-attached" if kill.reattach_s is None
                else f"re-attached {kill.reattach_s:.2f} s after the restart")
        neighbours = sum(f.kind == "neighbour" for f in self.run.false_losses)
        print(f"  kill {i + 1:3d}: {module} {notice}, {back} "
              f"(step {self.core.k}; healthy losses so far: {neighbours} neighbours, "
              f"{len(self.run.false_losses) - neighbours} restarting)", flush=True)


def cpu_text(fl: FalseLoss) -> str:
    """The lost module's and the bridge's CPU over the lease before the notice."""
    parts = []
    for name in (fl.module, "bridge"):
        c = fl.cpu_ms.get(name)
        if c:
            parts.append(f"{name} main thread {c['main_run']:g} ms on CPU / {c['main_wait']:g} "
                         f"ms waiting for one, all threads {c['all_run']:g} / "
                         f"{c['all_wait']:g} ms")
    gap = ("" if fl.bench_loop_gap_ms is None
           else f"; bridge loop paused up to {fl.bench_loop_gap_ms:.0f} ms")
    lock = fl.cpu_ms.get("_lockstep")
    if lock:
        waits = ", ".join(f"{m} {n}/{lock['samples']}" for m, n in sorted(lock["awaited"].items()))
        gap += f"; lockstep {lock['steps']} steps, awaiting {waits or 'nobody'}"
    window = fl.cpu_ms.get("bridge", {}).get("window_ms", 0)
    verdict = ("STARVED" if fl.starved else "not starved" if fl.cpu_known
               else "CPU figures unknown (counted as not starved)")
    if fl.writer_event:
        gap += f"; last command-writer change: {fl.writer_event}"
    return (f"{verdict}: over the {window} ms before the notice: " + "; ".join(parts) + gap)


def _stats(values, scale=1.0, fmt="{:.0f}"):
    values = [v * scale for v in values if v is not None]
    if not values:
        return "-"
    return (f"min {fmt.format(min(values))}, median {fmt.format(statistics.median(values))}, "
            f"max {fmt.format(max(values))} (n={len(values)})")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=30, help="SIGKILLs (0: throughput only)")
    parser.add_argument("--modules", type=int, default=3, help="module processes (>= 2)")
    parser.add_argument("--signal", choices=("KILL", "INT"), default="KILL",
                        help="how a module is stopped (INT: a clean stop, for comparison)")
    parser.add_argument("--rate", type=float, default=1000.0, help="control rate [Hz]")
    parser.add_argument("--duration", type=float, default=3600.0,
                        help="scenario length [simulated s]; the run stops after the kills")
    parser.add_argument("--transport", choices=sorted(TRANSPORTS), default="default",
                        help="FASTDDS_BUILTIN_TRANSPORTS for every process (see above)")
    parser.add_argument("--profile", help="Fast DDS XML profile for every process "
                        "(default: the project's config/fastdds_profile.xml)")
    parser.add_argument("--cli-starts", action="store_true",
                        help="start and stop a short-lived ROS CLI process before each kill")
    parser.add_argument("--warmup", type=float, default=5.0,
                        help="wall s with every module attached before the first kill "
                        "(steps/s undisturbed are measured there)")
    parser.add_argument("--gap", type=float, default=1.0, help="wall s between cycles")
    parser.add_argument("--attach-timeout", type=float, default=30.0)
    parser.add_argument("--wall-limit", type=float, default=900.0, help="stop after [s]")
    parser.add_argument("--keep-shm", action="store_true",
                        help="keep the killed processes' shared-memory files")
    parser.add_argument("--max-load", type=float, default=0.0,
                        help="first wait (up to --load-wait s) until the 1-minute load average "
                        "is at most this (the machine is shared; 0: do not wait)")
    parser.add_argument("--load-wait", type=float, default=600.0)
    parser.add_argument("--json", help="write the figures and every kill to this file")
    args = parser.parse_args()
    if args.modules < 2:
        parser.error("--modules: at least 2")

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 90))
    value = TRANSPORTS[args.transport]
    if value is None:
        os.environ.pop("FASTDDS_BUILTIN_TRANSPORTS", None)
    else:
        os.environ["FASTDDS_BUILTIN_TRANSPORTS"] = value
    if args.profile:
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(Path(args.profile).resolve())
        os.environ.pop("FASTDDS_DEFAULT_PROFILES_FILE", None)
    profile = configure_dds()
    print(f"bench_kill: {args.modules} module processes, lockstep {args.rate:g} Hz, "
          f"{args.kills} kills (SIG{args.signal}), domain {os.environ['ROS_DOMAIN_ID']}, "
          f"FASTDDS_BUILTIN_TRANSPORTS="
          f"{os.environ.get('FASTDDS_BUILTIN_TRANSPORTS', '(unset)')}, profile "
          f"{Path(profile).name if profile else '(none)'}"
          f"{', cli starts' if args.cli_starts else ''}; load average "
          f"{' '.join(f'{x:.1f}' for x in os.getloadavg())}", flush=True)

    if args.max_load > 0.0:
        end = time.monotonic() + args.load_wait
        while os.getloadavg()[0] > args.max_load and time.monotonic() < end:
            time.sleep(5.0)
    busy = domain_in_use()
    if busy:
        print(f"ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']} is in use ({', '.join(busy[:5])}): "
              "pick another one", flush=True)
        return 3
    t_begin = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="bench_kill_") as tmp:
        bench = Bench(args, Path(tmp))
        core = bench.core
        try:
            if not bench.spin(lambda: core.k > 200 and bench.all_attached(), timeout=60.0):
                print("the modules never all answered: giving up", flush=True)
                bench.print_start_failure()
                return 1
            shm_peers = shm_peer_ports()
            bench.activity = "warm-up"
            k0, w0 = core.k, time.monotonic()
            bench.spin(lambda: False, timeout=args.warmup)
            undisturbed = (core.k - k0) / (time.monotonic() - w0)
            print(f"  undisturbed: {undisturbed:.0f} steps/s; shared memory "
                  f"{'IN USE' if shm_peers else 'not used'} by the bridge "
                  f"({shm_peers} peer SHM ports mapped)", flush=True)
            k1, w1 = core.k, time.monotonic()
            for i in range(args.kills):
                if time.monotonic() >= bench.deadline:
                    print("  wall limit reached", flush=True)
                    break
                bench.kill_cycle(i)
            bench.activity = "after the last kill"
            bench.spin(lambda: False, timeout=1.0)
            wall = time.monotonic() - w1
            overall = (core.k - k1) / wall if wall > 0 else 0.0
            summary = core.summary()
        except ForeignDomain as exc:
            print(f"ABORTED: other ROS nodes joined domain {os.environ['ROS_DOMAIN_ID']} "
                  f"({exc}); the figures would be worthless", flush=True)
            summary = None
        finally:
            bench.close()
            left, removed = (0, 0) if args.keep_shm else remove_zombies(bench.owned)
            flags = [e for e in read_events(Path(tmp) / "state" / "fault_events.jsonl")
                     if e.get("event") == "fault_raised"]
            # the lean loop's warnings of a loop held past half the lease (lean_loop.py)
            stalls = [line for line in (Path(tmp) / "processes.log").read_text(
                errors="replace").splitlines() if "of wall time" in line]
    if summary is None:
        return 3

    run = bench.run
    kills = run.kills
    missed = {m: c["missed"] for m, c in summary["counters"].items()}
    unmatched = [k.t_unmatched - k.t_kill for k in kills if k.t_unmatched is not None]
    print(f"kills done: {len(kills)} (rotating {', '.join(bench.scen.names)}); not noticed "
          f"{run.not_noticed}; not re-attached {run.not_reattached}"
          + (f"; cli processes started {run.cli_runs}" if args.cli_starts else ""))
    neighbours = [f for f in run.false_losses if f.kind == "neighbour"]
    print(f"HEALTHY neighbours reported lost: {len(neighbours)} (goal 0; "
          f"{sum(not f.starved for f in neighbours)} of them not explained by CPU starvation); "
          f"restarted modules lost again before re-attachment: "
          f"{len(run.false_losses) - len(neighbours)}")
    for fl in run.false_losses:
        after = ("" if fl.after_kill_s is None
                 else f", {1e3 * fl.after_kill_s:.0f} ms after the last kill")
        since = ("" if fl.after_attach_s is None
                 else f", {1e3 * fl.after_attach_s:.0f} ms after the last re-attachment")
        silent = ("" if fl.silence_s is None
                  else f", {1e3 * fl.silence_s:.0f} ms after its last command")
        print(f"  {fl.kind} {fl.module} at "
              f"{time.strftime('%H:%M:%S', time.localtime(fl.wall_time))} during "
              f"{fl.during}{after}{since}{silent}\n    {cpu_text(fl)}")
    print(f"fault flags raised (a fault-free run; thresholds {bench.thresholds}; goal 0): "
          f"{len(flags)}" + "".join(f"\n  {e['module']} at t_sim {e['t']:.3f} s: "
                                    f"{e['class']}, {e['evidence']}" for e in flags))
    print(f"processes' warnings of a loop held over {1e3 * STALL_WARN_S:.0f} ms: {len(stalls)}")
    for line in stalls[:20]:
        print(f"  {line}")
    late = sum(1 for k in kills if k.notice_s is not None and k.notice_s > NOTICE_GOAL_S)
    print(f"SIGKILL -> bridge notice [ms]: {_stats([k.notice_s for k in kills], 1e3)}; "
          f"{late} above {1e3 * NOTICE_GOAL_S:.0f} ms")
    print(f"  last command -> notice [ms]: {_stats([k.silence_s for k in kills], 1e3)}")
    print(f"restart -> re-attached [s]: {_stats([k.reattach_s for k in kills], 1, '{:.2f}')}")
    print(f"killed reader unmatched by the bridge after [s]: "
          f"{_stats(unmatched, 1, '{:.1f}')}; {len(kills) - len(unmatched)} still matched "
          f"at the end (participant lease)")
    print(f"steps/s: {undisturbed:.0f} undisturbed, {overall:.0f} over the kill phase "
          f"({core.k} steps); missed steps {sum(missed.values())} "
          f"({', '.join(f'{m} {v}' for m, v in missed.items())})")
    loads = bench.loads or [0.0]
    print(f"wall {time.monotonic() - t_begin:.0f} s; 1-minute load average during the run "
          f"{min(loads):.1f}-{max(loads):.1f} (median {statistics.median(loads):.1f}); "
          f"SHM of the killed processes: "
          f"{len(bench.owned)} segments/ports, {left} left behind, {removed} files removed")
    if args.json:
        Path(args.json).write_text(json.dumps({
            "args": vars(args), "shm_peer_ports": shm_peers,
            "load_min_median_max": [min(loads), statistics.median(loads), max(loads)],
            "steps_per_s_undisturbed": undisturbed, "steps_per_s_kill_phase": overall,
            "missed": missed, "kills": [{**asdict(k), "notice_s": k.notice_s,
                                         "reattach_s": k.reattach_s} for k in kills],
            "false_losses": [{**asdict(f), "starved": f.starved, "cpu_known": f.cpu_known}
                             for f in run.false_losses],
            "not_noticed": run.not_noticed, "not_reattached": run.not_reattached,
            "cli_runs": run.cli_runs, "stall_warnings": stalls, "fault_flags": flags,
            "reconfigurations": summary["reconfigurations"]},
            indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
