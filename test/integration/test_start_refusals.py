"""Plausible mistakes at start-up, as a user makes them: each is one line naming the problem
(and the closest declared parameter, the right folder), exit status 2, no traceback; both
nodes, started as processes through `mrr` and their own entry points."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from test.rosutil import domain_for

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[2]


def run(args, cwd, timeout=60):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(domain_for(85)))
    env.pop("AMENT_PREFIX_PATH", None)        # an activated venv alone: names still found
    return subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)


TYPOS = ("/mrr/m1/joint_module:\n  ros__parameters:\n    detector: {threshhold: 0.02}\n"
         "    contrl_rate: 500.0\n")
BROKEN = "/mrr/m1/joint_module:\n  ros__parameters:\n    detector: {threshold: 0.02\n"


@pytest.mark.parametrize("args, message", [
    (["module", "m1", "--params-file", "typos.yaml"],
     "joint_module: error: contrl_rate: not a parameter of /mrr/m1/joint_module (did you "
     "mean `control_rate`?); detector.threshhold: not a parameter of /mrr/m1/joint_module "
     "(did you mean `detector.threshold`?)"),
    (["module", "m1", "--ros-args", "-p", "detector.threshhold:=0.1"],
     "joint_module: error: detector.threshhold: not a parameter of /mrr/m1/joint_module "
     "(did you mean `detector.threshold`?)"),
    (["module", "m9", "--params-file", "paper_sec5"],
     "config/params/paper_sec5.yaml: no section for /mrr/m9/joint_module (the file has "
     "/mrr/m1/joint_module, /mrr/m2/joint_module, /mrr/m3/joint_module)"),
    (["module", "m1", "--params-file", "broken.yaml"],
     "joint_module: error: broken.yaml: not valid YAML at line 4, column 1"),
    (["module", "m1", "--params-file", "nope"],
     "mrr: error: nope: no such file (also looked for nope and nope.yaml in "),
    (["module", "m1", "--params-file", str(ROOT / "config/scenarios/paper_sec5.yaml")],
     "paper_sec5.yaml: 'name' is not a node section (expected `/<namespace>/<node>: "
     "{ros__parameters: {...}}`); a scenario file goes to the sim_bridge"),
    (["bridge", "--scenario", "paper_sec6", "--ros-args", "-p", "exit_on_don:=true"],
     "sim_bridge: error: exit_on_don: not a parameter of /mrr/sim_bridge (did you mean "
     "`exit_on_done`?)"),
], ids=["params-file-typos", "ros-args-typo", "module-not-in-file", "broken-yaml",
        "missing-file", "scenario-as-params", "bridge-typo"])
def test_mrr_refuses_at_start_up_in_one_line(args, message, tmp_path):
    (tmp_path / "typos.yaml").write_text(TYPOS)
    (tmp_path / "broken.yaml").write_text(BROKEN)
    out = run([str(BIN / "mrr"), *args], tmp_path)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""
    if "no such file" in message:
        assert "config/params" in out.stderr      # the folder params files are looked in


def test_node_entry_points_take_names_and_refuse_a_scenario_params_file(tmp_path):
    """The executables `ros2 run` starts: a scenario name for the bridge is found as `mrr
    bridge` finds it; a params file rcl would choke on is refused before rcl reads it."""
    out = run([sys.executable, "-m", "mrr_sim_bridge.bridge_node", "--ros-args", "-p",
               "scenario:=paper_sec6", "-p", "duration:=0.05", "-p", "exit_on_done:=true",
               "-p", "wait_for_modules:=['m1']", "-p", "start_timeout:=0.01"], tmp_path)
    assert out.returncode == 0, out.stderr
    assert "scenario 'paper_sec6'" in out.stderr and "done: 51 steps" in out.stderr
    out = run([sys.executable, "-m", "mrr_ftc_nodes.joint_module_node", "--ros-args", "-p",
               "module:=m1", "--params-file", str(ROOT / "config/scenarios/paper_sec6.yaml")],
              tmp_path)
    assert out.returncode == 2 and "is not a node section" in out.stderr
    assert "Traceback" not in out.stderr and "RCLError" not in out.stderr
