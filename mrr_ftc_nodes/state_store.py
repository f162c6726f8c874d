"""Durable files of a module: its state snapshot and its fault-event log.

* :func:`write_state` replaces the state file atomically (temporary file in the same folder,
  fsync, rename), so a module killed mid-write leaves the previous snapshot intact.
* :class:`EventLog` appends one JSON object per line and flushes and fsyncs each line, so
  the event of a detection survives a SIGKILL right after it; :func:`read_events` reads
  such a log back.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def write_state(path: str | Path, state: dict) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(state, fh)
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


class EventLog:
    """Append-only JSON-lines log, flushed to disk at every line."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("a")

    def append(self, record: dict) -> None:
        self._fh.write(json.dumps(record) + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def read_events(path: str | Path | None) -> list[dict]:
    """The records of an event log written by :class:`EventLog` (none if there is no file)."""
    if path is None or not Path(path).is_file():
        return []
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
