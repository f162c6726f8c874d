"""Desired trajectories: the paper's two forms and the general sum of sines."""
import math

import numpy as np
import pytest

from mrr_ftc_nodes.core import trajectory
from mrr_ftc_nodes.core.params import ConfigError


@pytest.mark.parametrize("traj", [trajectory.paper_sec5(), trajectory.paper_sec6(0.2),
                                  trajectory.SineTrajectory(((0.3, 2.0, 0.5),), offset=0.1)],
                         ids=["sec5", "sec6", "general"])
def test_derivatives_match_finite_differences(traj):
    h = 1e-5
    for t in np.linspace(0.0, 10.0, 17):
        q, qd, qdd = traj(t)
        assert qd == pytest.approx((traj(t + h)[0] - traj(t - h)[0]) / (2 * h), abs=1e-6)
        assert qdd == pytest.approx((traj(t + h)[1] - traj(t - h)[1]) / (2 * h), abs=1e-5)


def test_paper_forms():
    t = 1.3
    assert trajectory.paper_sec5()(t)[0] == pytest.approx(math.sin(t) - 0.5 * math.sin(2 * t))
    a, w = 0.2, 8.0 / (2 * math.pi)
    assert trajectory.paper_sec6(a)(t)[0] == pytest.approx(
        a * (math.sin(w * t) - 0.5 * math.sin(2 * w * t)))
    spec = trajectory.from_spec({"type": "sines", "terms": [[1.0, 1.0], [-0.5, 2.0]]})
    assert spec(t) == pytest.approx(trajectory.paper_sec5()(t))


@pytest.mark.parametrize("spec, message", [
    ({"type": "ramp"}, "trajectory.type: must be one of"),
    ({"type": "sines"}, "trajectory.terms: required"),
    ({"type": "sines", "terms": [[1.0]]}, "trajectory.terms[0]: expected [amplitude, omega]"),
    ({"type": "sines", "terms": [[1.0, -2.0]]}, "trajectory.terms[0][1]: omega must be >= 0"),
    ({"type": "paper_sec6", "amplitude": "big"}, "trajectory.amplitude: expected a finite"),
    ({"type": "paper_sec5", "terms": []}, "trajectory.terms: not a setting of type paper_sec5"),
])
def test_bad_specs_name_the_field(spec, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        trajectory.from_spec(spec)


@pytest.mark.parametrize("spec", [
    {"type": "paper_sec5"}, {"type": "paper_sec6", "amplitude": 0.3},
    {"type": "sines", "terms": [[0.3, 2.0, 0.5], [0.1, 1.0]], "offset": 0.2},
], ids=lambda s: s["type"])
def test_node_parameters_give_the_scenarios_trajectory(spec):
    """A scenario's trajectory spec -> the node's trajectory.* parameters -> the same q_d."""
    config = trajectory.TrajectoryConfig(**{
        k: tuple(v) if isinstance(v, list) else v
        for k, v in trajectory.spec_parameters(spec).items()})
    for t in (0.0, 0.7, 3.1):
        assert config.build()(t) == trajectory.from_spec(spec)(t)
