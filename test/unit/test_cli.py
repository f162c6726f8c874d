"""The mrr command: user errors are one line and exit status 2, overrides work."""
import json
import os

import pytest

from mrr_ftc_nodes.core.params import ConfigError
from mrr_sim_bridge import scenario_files
from mrr_sim_bridge.tools import cli, demo


def test_missing_file_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["scenario", str(tmp_path / "nope.yaml"), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mrr: error: ") and "no such file" in err and "Traceback" not in err


def test_bad_override_value_names_the_field(tmp_path, capsys):
    code = cli.main(["scenario", "paper_sec5", "--out", str(tmp_path), "--set",
                     "modules.*.observer.k1=-2"])
    assert code == 2
    assert "modules[0].observer.k1" in capsys.readouterr().err


def test_apply_overrides_on_lists_and_removal():
    raw = {"a": 1, "modules": [{"x": {}}, {"x": {}}]}
    scenario_files.apply_overrides(raw, ["modules.*.x.y=2", "modules.1.x.z=[1, 2]", "a=null"])
    assert raw == {"modules": [{"x": {"y": 2}}, {"x": {"y": 2, "z": [1, 2]}}]}
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        scenario_files.apply_overrides(raw, ["novalue"])
    with pytest.raises(ConfigError, match="no list item '7'"):
        scenario_files.apply_overrides(raw, ["modules.7.x=1"])


def test_scenario_with_an_evaluation_block_runs_the_baseline(tmp_path, capsys):
    code = cli.main(["scenario", "paper_sec6", "--out", str(tmp_path), "--no-plots", "--quiet",
                     "--set", "duration=0.5", "--set", "evaluation.controller=pid"])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["controller"] == "pid" and metrics["detector"] == "ours"


def test_broken_yaml_is_one_line_with_its_place(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nduration: [1,\n")
    assert cli.main(["scenario", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == f"mrr: error: {bad}: not valid YAML at line 3, column 1: expected the node " \
                  "content, but found '<stream end>'\n"


def test_params_names_are_looked_up_under_config_params_without_ament(monkeypatch):
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    found = scenario_files.resolve_config("paper_sec5", "params")
    assert found.parts[-3:] == ("config", "params", "paper_sec5.yaml") and found.is_file()
    with pytest.raises(ConfigError, match=r"nope\.yaml in .*config/params\)"):
        scenario_files.resolve_config("nope", "params")


def test_a_run_puts_its_own_nodes_on_the_domain_of_the_processes_it_starts(monkeypatch):
    """`mrr demo` / `mrr up` without ROS_DOMAIN_ID set: the monitor of the run (a node of
    this process) must be on the fresh domain its children get, on loopback."""
    monkeypatch.setattr(os, "environ", {"PATH": "/usr/bin"})
    env = demo.ros_env()
    assert 1 <= int(env["ROS_DOMAIN_ID"]) <= 90
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        assert os.environ[key] == env[key]
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    monkeypatch.setattr(os, "environ", {"ROS_DOMAIN_ID": "42"})
    assert demo.ros_env()["ROS_DOMAIN_ID"] == "42" == os.environ["ROS_DOMAIN_ID"]
