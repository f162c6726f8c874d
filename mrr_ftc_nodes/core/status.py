"""What a part of the stack reports about its health, ROS-free: :class:`Status`.

The levels are those of ``diagnostic_msgs/DiagnosticStatus`` as plain integers;
:mod:`mrr_ftc_nodes.diagnostics` turns statuses into ``/diagnostics`` messages.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

OK, WARN, ERROR, STALE = 0, 1, 2, 3


@dataclass(frozen=True)
class Status:
    """One concern's health: level, one-line message and named values (shown as text).

    ``name`` and ``hardware_id`` are set by whoever publishes it (:meth:`named`)."""

    level: int
    message: str
    values: Mapping[str, Any] = field(default_factory=dict)
    name: str = ""
    hardware_id: str = ""

    def named(self, name: str, hardware_id: str) -> Status:
        return dataclasses.replace(self, name=name, hardware_id=hardware_id)
