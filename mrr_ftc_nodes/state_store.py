"""Durable files of a module: its state snapshot and its fault-event log.

* :func:`write_state` replaces the state file atomically (temporary file in the same folder,
  fsync, rename), so a module killed mid-write leaves the previous snapshot intact.
* :class:`EventLog` appends one JSON object per line and flushes and fsyncs each line, so
  the event of a detection survives a SIGKILL right after it; :func:`read_events` reads
  such a log back.
* :class:`DurableWriter` does both for a module node in a thread of its own, in the order
  they were handed in, so the control loop never waits for the disk: an fsync takes a few
  hundred ms on a busy disk (another process writing a recording), and a module blocked
  that long misses its liveliness lease and is reported lost. A flag change is handed in
  as one job (its event line, then the snapshot) with a callback run once both are on
  disk: the node announces the flag from there, so a kill right after the announcement
  still finds the flag on disk.
"""
from __future__ import annotations

import json
import os
import tempfile
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path


def write_state(path: str | Path, state: dict | str) -> None:
    """Replace ``path`` with ``state`` (a mapping, or its JSON text) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = state if isinstance(state, str) else json.dumps(state)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_state(path: str | Path) -> dict | None:
    """The saved state, None if there is none; ValueError if the file is not valid JSON."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not a valid state file ({exc})") from exc


class DurableWriter:
    """The state file and event log of one module (either may be None), written in order by
    a thread of its own (see the module docstring). ``error`` holds the reason of the last
    failed write ('' once a later write succeeds), for the module's diagnostics."""

    def __init__(self, state_path: str | Path | None, event_path: str | Path | None):
        self.state_path = None if state_path is None else Path(state_path)
        self.events = None if event_path is None else EventLog(event_path)
        self.error = ""
        self._jobs: deque[tuple[str | None, str | None, Callable[[], None] | None]] = deque()
        self._cond = threading.Condition()
        self._busy = False
        self._closed = False
        self._thread = threading.Thread(target=self._work, daemon=True,
                                        name=f"durable:{self.state_path or event_path}")
        self._thread.start()

    def submit(self, state: dict | None = None, event: dict | None = None,
               then: Callable[[], None] | None = None) -> None:
        """Append ``event`` to the log, then replace the state file with ``state``, then call
        ``then`` (in the writer thread, also when a write failed: the flag must not stay
        unannounced). Returns at once; the JSON text is made here, so later changes of the
        objects handed in are not written."""
        job = (None if state is None or self.state_path is None else json.dumps(state),
               None if event is None or self.events is None else json.dumps(event), then)
        with self._cond:
            if self._closed:
                raise RuntimeError("DurableWriter: submit after close")
            self._jobs.append(job)
            self._cond.notify()

    def flush(self, timeout: float | None = None) -> bool:
        """Wait until every job handed in is done; False if ``timeout`` ran out first."""
        with self._cond:
            return self._cond.wait_for(lambda: not self._jobs and not self._busy, timeout)

    def close(self, timeout: float = 5.0) -> bool:
        """Flush, then end the thread and close the log; False if the jobs did not finish
        within ``timeout`` (what is left is not written)."""
        done = self.flush(timeout)
        with self._cond:
            self._closed = True
            self._cond.notify()
        if done:
            self._thread.join()
            if self.events is not None:
                self.events.close()
        return done

    def _work(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._jobs or self._closed)
                if not self._jobs:
                    return
                state, event, then = self._jobs.popleft()
                self._busy = True
            try:
                if event is not None:
                    self._attempt(self.events.path, self.events.append, event)
                if state is not None:
                    self._attempt(self.state_path, write_state, self.state_path, state)
                if then is not None:
                    then()
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _attempt(self, path: Path, write: Callable, *args) -> None:
        try:
            write(*args)
        except OSError as exc:
            self.error = f"{path}: {exc}"
        else:
            self.error = ""


class EventLog:
    """Append-only JSON-lines log, flushed to disk at every line."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("a")

    def append(self, text: str) -> None:
        """Append one record, already encoded as one line of JSON text."""
        self._fh.write(text + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def read_events(path: str | Path | None) -> list[dict]:
    """The records of an event log written by :class:`EventLog` (none if there is no file)."""
    if path is None or not Path(path).is_file():
        return []
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
