"""Names and choices shared by the whole stack, written once (ROS-free).

A module's name is also its ROS namespace ``/mrr/<name>``, so it follows the ROS name rules,
kept short. The bridge's stepping modes and detach policies are listed here, not in the
bridge, so that ``mrr_ftc_nodes`` (the CLI) can offer them without importing the simulator.
The topic names (used through :mod:`mrr_ftc_nodes.protocol`) are here so that ROS-free code,
the recordings of offline runs, spells them the same way.
"""
from __future__ import annotations

import re

MODULE_NAME_PATTERN = "^[a-z][a-z0-9_]{0,31}$"
MODULE_NAME = re.compile(MODULE_NAME_PATTERN)

MODES = ("lockstep", "realtime")             # bridge: how steps are paced
POLICIES = ("brake", "limp", "detach")       # bridge: joint of a module that is not live

NAMESPACE_ROOT = "/mrr"
ENCODER = "encoder"
TORQUE = "torque"
COMMAND = "command"
FAULT = "fault"
RESIDUAL = "residual"
DIAGNOSTICS = "/diagnostics"
RESIDUAL_FIELDS = ("residual", "threshold", "k_hat", "q_d", "q", "tau_c", "tau_s", "fault")


def namespace(module: str) -> str:
    return f"{NAMESPACE_ROOT}/{module}"


def topic(module: str, name: str) -> str:
    """Absolute topic name of one of a module's streams (for the bridge and the tools)."""
    return f"{namespace(module)}/{name}"
