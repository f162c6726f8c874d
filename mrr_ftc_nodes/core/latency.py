"""Process settings for a live (realtime) run: scheduling priority and the garbage collector.

Both nodes declare :class:`LatencyConfig` as their ``latency.*`` parameters and their
``main()`` applies it once the node is built (:func:`apply`), before the loop runs; a node
built in-process (tests, composition) changes nothing of its host process. The lockstep
bridge without ``lockstep_fifo`` and the CLI's CPU-bound helpers (the demo's monitor,
``mrr record``) apply it to their DDS threads only (``main_thread=False``): their DDS threads
block, and at FIFO take in the messages on time.

* ``rt_priority`` > 0 (default 50, as ros2_control's control node uses): ``SCHED_FIFO`` at
  that priority for every thread of the process, the DDS transport's receive threads
  included, but Fast DDS's timed-event and asynchronous-writer threads
  (NORMAL_POLICY_THREADS) (Linux; needs root or ``CAP_SYS_NICE``/``RLIMIT_RTPRIO``). A
  node woken by its samples then runs before the ordinary processes of the machine instead
  of waiting for a time slice: on a loaded machine a module starved by the scheduler past
  its 200 ms liveliness lease was reported lost and its joint braked. Every FIFO thread of
  the stack blocks between its pieces of work (the loops in their wait sets, the receive
  threads on their sockets), so it cannot starve the others; the kernel's RT throttling
  (``sched_rt_runtime_us``) bounds it anyway. Refused by the OS: reported (a warning), the
  node runs on with the normal policy.
* ``gc_freeze`` (default on): ``gc.freeze()`` after start-up moves every object allocated
  so far to a permanent generation, so later collections scan only what the loop allocates (the ROS
  type support and the node itself are large); with ``gc_threshold`` the young-generation
  threshold (700 by default) is raised so that collections are rarer.

* a **lockstep bridge** with ``lockstep_fifo`` (the demo's) runs its stepping thread at that
  priority too, and leaves a share of the machine to every other process with a
  :class:`Pacer` (``lockstep_yield``): a lockstep
  run is CPU-bound by design (it steps as fast as the modules answer), and without the pause
  a FIFO loop takes both cores from every ordinary process (a CLI command's start-up takes
  many times as long). At the normal policy the loop loses the CPU to the FIFO threads of
  its own run at its wake-ups and steps markedly slower (figures: the README's benchmarks).

ROS-free: plain ``os``, ``gc`` and ``time`` calls; the outcome is returned as text for the log.
"""
from __future__ import annotations

import gc
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

from mrr_ftc_nodes.core.schema import setting

# Threads kept at the normal policy whatever rt_priority says; what they run may wait.
# * Fast DDS's asynchronous writer thread ("dds.asyn.<n>.<m>": it sends the discovery
#   traffic). Its flow-controller loop tries the writers' locks and tries again while one is
#   held: at FIFO, when a participant appeared or left, it spun on a core (perf: trylock and
#   GUID compares in FlowControllerImpl::run), the lock's holder presumably waiting for a CPU
#   behind it, for up to about a second (until the kernel's RT throttling); healthy modules
#   so starved were reported lost (bench_kill.py: 44 in 30 kills, 0 at the normal policy).
# * Fast DDS's timed-event thread ("dds.ev.<n>": heartbeats, lease checks, repair delays).
#   Every write on a reliable writer signals it, and at FIFO each of those wake-ups preempted
#   the writing thread, or whatever normal-policy thread ran on the other core (the lockstep
#   bridge with 3 modules: about 27 wake-ups of it per step, and 33 involuntary switches of
#   the loop; at the normal policy 5 and 7). A lease
#   checked late reports a silent module late, never a healthy one lost: the assertions are
#   taken in by the receive threads ("dds.udp.<port>", kept at FIFO) and sent by the writing
#   thread itself (a manual-by-topic assertion sends its heartbeat from the asserting call).
NORMAL_POLICY_THREADS = ("dds.ev.", "dds.asyn.")


@dataclass(frozen=True)
class LatencyConfig:
    """Latency settings of one node process (applied once at start)."""

    rt_priority: int = setting(
        50, "SCHED_FIFO priority of every thread of the node's process but the DDS "
        "timed-event and asynchronous-writer threads, 0 = normal scheduling (Linux; needs "
        "root or CAP_SYS_NICE, else a warning) [-]", ge=0, le=99, read_only=True)
    gc_freeze: bool = setting(
        True, "gc.freeze() once started: later garbage collections scan only what the loop "
        "allocates [-]", read_only=True)
    gc_threshold: int = setting(
        0, "young-generation threshold of the garbage collector, 0 = Python's default (700) "
        "[allocations]", ge=0, le=10_000_000, read_only=True)
    timer_slack_ns: int = setting(
        0, "timer slack of every thread of the node's process, how late the kernel may end "
        "a timed wait to merge wake-ups; 0 = the system's (50 us); a SCHED_FIFO thread has "
        "none whatever is set (Linux) [ns]", ge=0, le=1_000_000, read_only=True)


def thread_name(tid: int) -> str:
    """The name of thread ``tid`` of this process (``/proc/self/task/<tid>/comm``), "" if
    it ended or cannot be read."""
    try:
        with open(f"/proc/self/task/{tid}/comm") as f:
            return f.read().strip()
    except OSError:
        return ""


def set_fifo(priority: int, *, main_thread: bool = True) -> int:
    """SCHED_FIFO at ``priority`` for every thread of this process now but those named in
    NORMAL_POLICY_THREADS (and the main one unless ``main_thread``); those are set to the
    normal policy, which a process started at FIFO by :func:`start_at_fifo` would otherwise
    give them. Returns the number of threads set to FIFO.
    With ``SCHED_RESET_ON_FORK`` neither child processes nor threads started later inherit
    it (a process started from here, e.g. a CLI command's Python start-up, must not run at
    the nodes' priority): call it once the node and its DDS threads exist."""
    param = os.sched_param(priority)
    policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
    normal = os.sched_param(0)
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    if not main_thread:
        tids = [t for t in tids if t not in (0, os.getpid())]
        os.sched_setscheduler(0, os.SCHED_OTHER, normal)       # always permitted
    done = 0
    for tid in tids:
        try:
            if thread_name(tid).startswith(NORMAL_POLICY_THREADS):
                os.sched_setscheduler(tid, os.SCHED_OTHER, normal)
            else:
                os.sched_setscheduler(tid, policy, param)
                done += 1
        except ProcessLookupError:
            continue          # the thread ended meanwhile
    return done


def set_timer_slack(ns: int) -> int:
    """Timer slack ``ns`` for every thread of this process now (``/proc/<tid>/timerslack_ns``,
    which needs CAP_SYS_NICE; threads started later inherit their creator's); the number of
    threads set, 0 when refused."""
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return 0
    done = 0
    for tid in tids:
        try:
            with open(f"/proc/{tid}/timerslack_ns", "w") as f:
                f.write(str(int(ns)))
            done += 1
        except FileNotFoundError:
            continue          # the thread ended meanwhile
        except OSError:
            return done
    return done


def start_at_fifo(pid: int, priority: int = LatencyConfig().rt_priority) -> bool:
    """SCHED_FIFO at ``priority`` for the node process ``pid`` that this one has just started
    (only its main thread exists then; the threads it starts inherit it until its ``main()``
    applies its own settings): its start-up, the Python imports and the discovery, is not
    starved by the FIFO threads of a lockstep run (a module restarted during a run was
    attached several times later at the normal policy). False when the system refuses or
    ``priority`` is 0."""
    if priority <= 0:
        return False
    try:
        os.sched_setscheduler(pid, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError, AttributeError):
        return False
    return True


def apply(config: LatencyConfig, *, main_thread: bool = True) -> list[str]:
    """Apply ``config`` to this process (``rt_priority`` to the main thread too unless
    ``main_thread`` is false); one line per setting that was asked for."""
    out = []
    if config.rt_priority > 0:
        try:
            threads = set_fifo(config.rt_priority, main_thread=main_thread)
            out.append(f"latency.rt_priority: SCHED_FIFO at priority {config.rt_priority} "
                       f"({threads} threads{'' if main_thread else ', not the main one'})")
        except (PermissionError, OSError, AttributeError) as exc:
            out.append(f"latency.rt_priority: SCHED_FIFO refused by the system ({exc}); "
                       "running with the normal policy")
    if config.timer_slack_ns > 0:
        threads = set_timer_slack(config.timer_slack_ns)
        out.append(f"latency.timer_slack_ns: {config.timer_slack_ns} ns ({threads} threads)"
                   if threads else "latency.timer_slack_ns: refused by the system; the "
                   "default slack stays")
    if config.gc_threshold > 0:
        _, second, third = gc.get_threshold()
        gc.set_threshold(config.gc_threshold, second, third)
        out.append(f"latency.gc_threshold: {config.gc_threshold}")
    if config.gc_freeze:
        gc.collect()
        gc.freeze()
        out.append(f"latency.gc_freeze: {gc.get_freeze_count()} objects frozen")
    return out


PACER_SLICE_S = 0.01    # a Pacer's stepping slice: short against the 200 ms liveliness lease


class Pacer:
    """Leaves ``share`` of the wall time to other processes: :meth:`pace`, called between
    two steps of a CPU-bound loop, sleeps ``PACER_SLICE_S * share / (1 - share)`` once the
    loop has run ``PACER_SLICE_S`` since its last pause. While the loop sleeps its modules
    have answered and wait too, so both cores are free. ``share`` 0: never sleeps."""

    def __init__(self, share: float, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        if not 0.0 <= share < 1.0:
            raise ValueError(f"share: must be in [0, 1), got {share!r}")
        self.pause_s = PACER_SLICE_S * share / (1.0 - share)
        self._clock, self._sleep = clock, sleep
        self._since: float | None = None
        self.paused_s = 0.0          # total time slept

    def pace(self) -> None:
        if self.pause_s <= 0.0:
            return
        now = self._clock()
        if self._since is None:
            self._since = now
        elif now - self._since >= PACER_SLICE_S:
            self._sleep(self.pause_s)
            self.paused_s += self.pause_s
            self._since = self._clock()
