"""Runs shared by the scenario tests: the shipped Section V file at 1 kHz, offline, is the
reference of several modules (the paper's targets, the message-loss bounds), so it is
simulated once per test session; its users only read it."""
import pytest

from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.scenario_files import load_scenario_raw


@pytest.fixture(scope="session")
def paper_sec5_run():
    """``runner.run`` of ``paper_sec5`` as shipped (thresholds file included), no plots."""
    return runner.run(scenario.from_dict(load_scenario_raw("paper_sec5", [])), plots=False)
