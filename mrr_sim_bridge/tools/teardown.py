"""A bounded ROS teardown for the ``mrr`` tools: a short-lived command that has done its work
must exit, whatever its DDS participant's deletion does.

Seen once in ``test_readme_commands.py``: ``mrr node info m1`` printed its whole answer and
then never exited, until the test killed it (README, Failure handling). The answer is
printed before the teardown (``destroy_node``, ``rclpy.try_shutdown``, which deletes the
participant and joins its threads), so the hang was there.

:func:`bounded` runs the teardown steps under two watchdogs:

* a Python timer thread that, after ``seconds``, says so on stderr and ends the process with
  the command's own exit status (``os._exit``: the work is done and its output flushed). It
  can only run while the stuck call has released the interpreter lock;
* :mod:`faulthandler`'s watchdog, a C thread that needs no interpreter lock, ``BACKSTOP_S``
  later: it writes every thread's Python traceback to stderr (where the teardown hung) and
  ends the process with status 1.

The other processes see a participant that vanished like a killed one: they drop it when its
lease expires, as after a SIGKILL (README, Failure handling).
"""
from __future__ import annotations

import faulthandler
import os
import sys
import threading
from collections.abc import Callable

TEARDOWN_S = 5.0    # longest teardown before the process exits without it [s]
BACKSTOP_S = 3.0    # the faulthandler watchdog this much later [s]


def bounded(code: int, *steps: Callable[[], object], seconds: float = TEARDOWN_S) -> None:
    """Run ``steps`` in order; if they have not all returned within ``seconds``, end the
    process with status ``code`` (see the module docstring). What the command printed is
    flushed first: neither watchdog's exit flushes Python's buffers."""
    sys.stdout.flush()
    sys.stderr.flush()

    def give_up() -> None:
        print(f"mrr: the ROS teardown did not finish within {seconds:g} s; exiting without "
              "it", file=sys.stderr, flush=True)
        os._exit(code)

    timer = threading.Timer(seconds, give_up)
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(seconds + BACKSTOP_S, exit=True)
    try:
        for step in steps:
            step()
    finally:
        faulthandler.cancel_dump_traceback_later()
        timer.cancel()
