"""Names and choices shared by the whole stack, written once (ROS-free).

A module's name is also its ROS namespace ``/mrr/<name>``, so it follows the ROS name rules,
kept short. The bridge's stepping modes and detach policies are listed here, not in the
bridge, so that ``mrr_ftc_nodes`` (the CLI) can offer them without importing the simulator.
"""
from __future__ import annotations

import re

MODULE_NAME_PATTERN = "^[a-z][a-z0-9_]{0,31}$"
MODULE_NAME = re.compile(MODULE_NAME_PATTERN)

MODES = ("lockstep", "realtime")             # bridge: how steps are paced
POLICIES = ("brake", "limp", "detach")       # bridge: joint of a module that is not live
