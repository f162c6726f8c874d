"""The settings of one joint_module node besides its core's: rate, trajectory, state files.

:class:`NodeConfig` is a schema group like those of :mod:`mrr_ftc_nodes.core.params`; a node
is configured by both, flattened to ROS parameters (``control_rate``, ``trajectory.type``,
``controller.k_d``, ...). :func:`build_node_setup` validates a complete set of values -- each
setting, each group's own rules and the rules over the control rate
(:func:`~mrr_ftc_nodes.core.params.check_rates`) -- and returns what the node runs with.
ROS-free, so the rules are the same for a params file, ``ros2 param set`` and a scenario.
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from mrr_ftc_nodes.core import params, schema
from mrr_ftc_nodes.core.latency import LatencyConfig
from mrr_ftc_nodes.core.params import ModuleConfig
from mrr_ftc_nodes.core.schema import setting
from mrr_ftc_nodes.core.trajectory import SineTrajectory, TrajectoryConfig


@dataclass(frozen=True)
class NodeConfig:
    """Node-level settings that are not part of the core's :class:`ModuleConfig`."""

    control_rate: float = setting(1000.0, "module control rate, sets the adaptation step [Hz]",
                                  gt=0.0, le=100000.0)
    trajectory: TrajectoryConfig = TrajectoryConfig()
    state_file: str = setting("", "JSON snapshot of the learned and detected state, resumed "
                              "at start ('' = off)")
    state_period: float = setting(1.0, "how often the snapshot is written, and at every flag "
                                  "change [s]", gt=0.0)
    event_log: str = setting("", "JSON-lines log of every fault-flag change ('' = off)")
    latency: LatencyConfig = LatencyConfig()
    record_period: float = setting(
        0.0, "the residual record (the module's view of a step, for recorders and plots) is "
        "published at the first step at least this much simulated time after the previous "
        "one; 0 = every step (lockstep recording), e.g. 0.01 for a live run [s]",
        ge=0.0, le=60.0)


NODE_SPECS = params.parameter_specs(NodeConfig)
NODE_PARAMS = {s.name: s for s in NODE_SPECS}     # name -> spec, in declaration order


@dataclass(frozen=True)
class NodeSetup:
    """A validated configuration of a module node: its core's and its own settings, the
    trajectory they give, and the warnings of the marginal (not refused) rules."""

    module: ModuleConfig
    node: NodeConfig
    trajectory: SineTrajectory
    warnings: tuple[str, ...] = ()

    @property
    def control_period(self) -> float:
        return 1.0 / self.node.control_rate


def build_node_setup(values: Mapping[str, Any], path: str = "") -> NodeSetup:
    """Flat ``{parameter: value}`` (every module and node setting) -> :class:`NodeSetup`;
    ConfigError names the first setting or rule that refuses them."""
    nested = schema.unflatten(values)
    module = params.build_module_config(
        {g: nested[g] for g in params.GROUPS if g in nested}, path)
    node = schema.build_group(NodeConfig, {k: v for k, v in nested.items()
                                           if k not in params.GROUPS}, path)
    warnings = params.check_rates(module, node.control_rate, path)
    trajectory = node.trajectory.build(schema.sub_path(path, "trajectory"))
    return NodeSetup(module, node, trajectory, warnings)
