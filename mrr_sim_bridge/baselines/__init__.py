r"""Baselines for the evaluation (offline only): controllers and fault detectors to compare
the decentralised scheme with, and the closed loop that runs any of them.

Everything here is evaluation code. The centralised baselines see the whole chain — every
joint's state and command and a model built from the hardware list — which no module of the
decentralised scheme can; they live in ``mrr_sim_bridge`` and nothing in
``mrr_ftc_nodes.core`` imports them.

Files: :mod:`.method` (which controller and detector a run uses), :mod:`.controllers`,
:mod:`.detectors`, :mod:`.simulation` (the closed loop with a baseline plugged in, on
:mod:`mrr_sim_bridge.closed_loop`). The centralised rigid-body model they share is
:class:`mrr_sim_bridge.physics.chain_model.ChainModel`.

:func:`.simulation.simulate` runs one scenario with one controller and any set of
detectors at once (they are passive, so all of them watch the same closed loop) and returns
the time series as arrays (:class:`Trace`). :func:`.simulation.run` runs a scenario with an
``evaluation`` block (``mrr scenario X --set evaluation.controller=pid``): it writes the
usual ``metrics.json``, time series and plots with the chosen detector's residual and flag
in the ``residual`` and ``fault`` channels.
"""

from mrr_sim_bridge.baselines.controllers import (
    ComputedTorque,
    HeldCommand,
    PIDController,
    default_integral_gain,
    frozen_config,
    nominal_friction,
)
from mrr_sim_bridge.baselines.detectors import (
    CLEAR_AFTER_S,
    MomentumObserver,
    PaperObserver,
    alarm_episodes,
    armed_mask,
    latched_flag,
)
from mrr_sim_bridge.baselines.method import (
    CONTROLLERS,
    DEFAULT_GMO_GAIN,
    DETECTORS,
    UNITS,
    Method,
)
from mrr_sim_bridge.baselines.simulation import Trace, build_cores, run, simulate
from mrr_sim_bridge.physics.chain_model import ChainModel

__all__ = [
    "CLEAR_AFTER_S", "CONTROLLERS", "DEFAULT_GMO_GAIN", "DETECTORS", "UNITS", "ChainModel",
    "ComputedTorque", "HeldCommand", "Method", "MomentumObserver", "PIDController",
    "PaperObserver", "Trace", "alarm_episodes", "armed_mask", "build_cores",
    "default_integral_gain", "frozen_config", "latched_flag", "nominal_friction", "run",
    "simulate",
]
