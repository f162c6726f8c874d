"""Statuses (:class:`~mrr_ftc_nodes.core.status.Status`) -> ``/diagnostics`` messages.

The one place a ``diagnostic_msgs/DiagnosticArray`` is built, for the module nodes and the
bridge alike: each status becomes a ``DiagnosticStatus`` with its name, hardware_id, level,
message and key/values (values shown with ``str``).
"""
from __future__ import annotations

from collections.abc import Iterable

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from mrr_ftc_nodes.core.status import Status


def to_msg(status: Status) -> DiagnosticStatus:
    return DiagnosticStatus(level=bytes([status.level]), name=status.name,
                            message=status.message, hardware_id=status.hardware_id,
                            values=[KeyValue(key=str(k), value=str(v))
                                    for k, v in status.values.items()])


def diagnostic_array(statuses: Iterable[Status], stamp: Time) -> DiagnosticArray:
    msg = DiagnosticArray(status=[to_msg(s) for s in statuses])
    msg.header.stamp = stamp
    return msg
