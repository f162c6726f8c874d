"""Latency settings of a node process: applied when asked for, reported either way."""
import gc
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mrr_ftc_nodes.core import latency
from mrr_ftc_nodes.core.latency import LatencyConfig, apply

ROOT = Path(__file__).resolve().parents[2]


def test_nothing_is_changed_when_nothing_is_asked_for():
    before = gc.get_threshold(), gc.get_freeze_count()
    assert apply(LatencyConfig(rt_priority=0, gc_freeze=False)) == []
    assert (gc.get_threshold(), gc.get_freeze_count()) == before


def test_gc_settings_are_applied_and_reported():
    before = gc.get_threshold()
    try:
        lines = apply(LatencyConfig(rt_priority=0, gc_freeze=True, gc_threshold=50_000))
        assert gc.get_threshold()[0] == 50_000 and gc.get_freeze_count() > 0
        assert lines[0] == "latency.gc_threshold: 50000"
        assert lines[1].startswith("latency.gc_freeze: ") and "objects frozen" in lines[1]
    finally:
        gc.unfreeze()
        gc.set_threshold(*before)


# a fresh process with a second thread, so that "every thread" means more than one
_PRELUDE = ("import os; from mrr_ftc_nodes.core.latency import LatencyConfig, apply; "
            "import threading, time; threading.Thread(target=time.sleep, args=(2,)).start(); ")


def run_lines(code: str) -> list[str]:
    """What ``_PRELUDE + code`` prints, line by line."""
    return subprocess.run([sys.executable, "-c", _PRELUDE + code], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout.splitlines()


def test_rt_priority_is_applied_or_its_refusal_reported():
    out = run_lines(
        "print(apply(LatencyConfig(rt_priority=5, gc_freeze=False))[0]); "
        "print(all(os.sched_getscheduler(int(t)) & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO "
        "for t in os.listdir('/proc/self/task'))); "
        "import subprocess, sys; print(subprocess.run([sys.executable, '-c', "
        "'import os; print(os.sched_getscheduler(0))'], capture_output=True, "
        "text=True).stdout.strip())")
    if out[1] == "True":
        assert out[0] == "latency.rt_priority: SCHED_FIFO at priority 5 (2 threads)"
        assert out[2] == str(os.SCHED_OTHER)          # a child process starts normal
    else:
        assert "SCHED_FIFO refused by the system" in out[0]


def test_timer_slack_is_set_on_every_thread_or_its_refusal_reported():
    out = run_lines(
        "print(apply(LatencyConfig(rt_priority=0, gc_freeze=False, timer_slack_ns=1000))[0]); "
        "print(sorted({open(f'/proc/{t}/timerslack_ns').read().strip() "
        "for t in os.listdir('/proc/self/task')}))")
    if "refused" in out[0]:
        pytest.skip("timer slack of the process's threads refused here")
    assert out == ["latency.timer_slack_ns: 1000 ns (2 threads)", "['1000']"]


def test_rt_priority_can_leave_the_main_thread_alone():
    out = run_lines(
        "print(apply(LatencyConfig(rt_priority=5, gc_freeze=False), main_thread=False)[0]); "
        "policy = lambda t: os.sched_getscheduler(int(t)) & ~os.SCHED_RESET_ON_FORK; "
        "others = [t for t in os.listdir('/proc/self/task') if int(t) != os.getpid()]; "
        "print(policy(os.getpid()) == os.SCHED_OTHER, "
        "all(policy(t) == os.SCHED_FIFO for t in others))")
    if "refused" in out[0]:
        pytest.skip("SCHED_FIFO refused here")
    assert out[0] == ("latency.rt_priority: SCHED_FIFO at priority 5 "
                      "(1 threads, not the main one)")
    assert out[1] == "True True"


def test_the_dds_event_thread_is_kept_at_the_normal_policy():
    """Fast DDS names its timed-event thread dds.ev.<n> and its asynchronous writer thread
    dds.asyn.<n>.<m>: both stay at the normal policy, every other thread goes to FIFO."""
    out = subprocess.run([sys.executable, "-c", (
        "import ctypes, os, threading, time\n"
        "from mrr_ftc_nodes.core.latency import LatencyConfig, apply\n"
        "named = threading.Event()\n"
        "def event_thread():\n"
        "    ctypes.CDLL(None).prctl(15, b'dds.ev.0', 0, 0, 0)\n"     # PR_SET_NAME
        "    named.set(); time.sleep(2)\n"
        "def receive_thread():\n"
        "    ctypes.CDLL(None).prctl(15, b'dds.udp.7400', 0, 0, 0)\n"
        "    named.set(); time.sleep(2)\n"
        "def writer_thread():\n"
        "    ctypes.CDLL(None).prctl(15, b'dds.asyn.0.0', 0, 0, 0)\n"
        "    named.set(); time.sleep(2)\n"
        "for target in (event_thread, receive_thread, writer_thread):\n"
        "    named.clear(); threading.Thread(target=target).start(); named.wait(5)\n"
        "line = apply(LatencyConfig(rt_priority=5, gc_freeze=False))[0]\n"
        "print(line)\n"
        "for t in sorted(os.listdir('/proc/self/task')):\n"
        "    name = open(f'/proc/self/task/{t}/comm').read().strip()\n"
        "    fifo = os.sched_getscheduler(int(t)) & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO\n"
        "    print(name, fifo)\n")],
        cwd=ROOT, capture_output=True, text=True, check=True).stdout.splitlines()
    if "refused" in out[0]:
        pytest.skip("SCHED_FIFO refused here")
    assert out[0] == "latency.rt_priority: SCHED_FIFO at priority 5 (2 threads)"
    policies = dict(line.rsplit(" ", 1) for line in out[1:])
    assert policies == {"python": "True", "dds.ev.0": "False", "dds.udp.7400": "True",
                        "dds.asyn.0.0": "False"}


def test_a_node_process_is_started_at_fifo_and_its_later_threads_inherit_it():
    """What the launchers (mrr up, mrr demo, the soak) do to each node process they start."""
    child = subprocess.Popen(
        [sys.executable, "-c", "import os, sys, threading, time\n"
         "sys.stdin.readline()\n"          # wait until the parent has set the policy
         "t = threading.Thread(target=time.sleep, args=(0.5,)); t.start()\n"
         "print(os.sched_getscheduler(0), os.sched_getscheduler(t.native_id))"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        started = latency.start_at_fifo(child.pid, 5)
        out, _ = child.communicate("go\n", timeout=20)
    finally:
        if child.poll() is None:
            child.kill()
    if not started:
        pytest.skip("SCHED_FIFO refused here")
    assert out.split() == [str(os.SCHED_FIFO)] * 2
    assert latency.start_at_fifo(os.getpid(), 0) is False        # 0: asked for nothing
    assert os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK == os.SCHED_OTHER


def test_a_process_started_at_fifo_leaves_it_on_its_main_thread_when_asked():
    """mrr up starts the lockstep bridge at FIFO (start_at_fifo); without lockstep_fifo its
    main() applies main_thread=False, which must put the stepping thread back to normal."""
    out = run_lines(
        "os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5)); "
        "print(apply(LatencyConfig(rt_priority=5, gc_freeze=False), main_thread=False)[0]); "
        "print(os.sched_getscheduler(0) == os.SCHED_OTHER)")
    assert out[1] == "True", out


class FakeClock:
    def __init__(self):
        self.now = 0.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


def test_a_pacer_leaves_its_share_of_the_wall_time_to_other_processes():
    clock = FakeClock()
    pacer = latency.Pacer(0.2, clock=clock, sleep=clock.sleep)
    for _ in range(10_000):          # 10 s of 1 ms steps
        pacer.pace()
        clock.now += 1e-3
    slept = sum(clock.sleeps)
    assert slept / clock.now == pytest.approx(0.2, abs=0.01)
    # in pauses of one slice's share, never longer than the slice itself
    assert max(clock.sleeps) == pytest.approx(latency.PACER_SLICE_S * 0.25)
    assert pacer.paused_s == pytest.approx(slept)


def test_a_pacer_with_no_share_never_sleeps_and_a_bad_share_is_refused():
    clock = FakeClock()
    pacer = latency.Pacer(0.0, clock=clock, sleep=clock.sleep)
    for _ in range(1000):
        pacer.pace()
        clock.now += 1e-3
    assert clock.sleeps == []
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(ValueError, match="share"):
            latency.Pacer(bad)
