"""The bounded teardown of the `mrr` tools (mrr_sim_bridge/tools/teardown.py): a teardown
that blocks ends the process with the command's own status, or, while it holds the
interpreter lock, with faulthandler's traceback and status 1; one that returns leaves the
process alone. Each case runs in a process of its own (the watchdogs end the process)."""
import subprocess
import sys
import textwrap
import time

import pytest

from mrr_sim_bridge.tools import teardown

PRELUDE = textwrap.dedent("""\
    import re, sys, threading, time
    from mrr_sim_bridge.tools import teardown
    print("answer", flush=True)
    """)


def run(body: str, timeout: float = 30.0) -> tuple[int, str, str, float]:
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", PRELUDE + textwrap.dedent(body)],
                          capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr, time.monotonic() - start


def test_a_blocked_teardown_ends_the_process_with_the_commands_status():
    # blocked in a wait that releases the interpreter lock, as a C call that releases it
    code, out, err, took = run("""
        teardown.bounded(3, lambda: None, lambda: threading.Event().wait(), seconds=0.5)
        print("never reached")
        """)
    assert code == 3, err
    assert out == "answer\n"
    assert "the ROS teardown did not finish within 0.5 s; exiting without it" in err
    assert took < 0.5 + teardown.BACKSTOP_S


def test_a_teardown_holding_the_interpreter_lock_is_ended_by_faulthandler_with_its_traceback():
    # a regular expression that backtracks for minutes holds the lock the whole time
    code, out, err, took = run("""
        def hold():
            re.match(r"(a+)+$", "a" * 40 + "b")
        teardown.bounded(0, hold, seconds=0.3)
        print("never reached")
        """)
    assert code == 1
    assert out == "answer\n"
    assert "Timeout" in err and "in hold" in err     # where it hung, for the report
    assert took < 20.0


@pytest.mark.parametrize("steps", [0, 2])
def test_a_teardown_that_returns_leaves_the_process_alone(steps):
    # past both deadlines (the waits here are the assertion: nothing may fire late)
    code, out, err, _ = run(f"""
        done = []
        teardown.bounded(5, *[lambda: done.append(1)] * {steps}, seconds=0.2)
        assert len(done) == {steps}
        time.sleep(0.2 + teardown.BACKSTOP_S + 0.5)
        print("still here")
        """)
    assert code == 0, err
    assert out == "answer\nstill here\n"
    assert err == ""
