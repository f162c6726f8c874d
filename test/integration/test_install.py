"""The package as ROS 2 tools see it: colcon build puts the executables where `ros2 run`
looks, and the venv install is found by ament_index_python."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory

from test.rosutil import domain_for

ROOT = Path(__file__).resolve().parents[2]
PACKAGE_FILES = ["package.xml", "setup.py", "setup.cfg", "resource", "mrr_ftc_nodes", "launch",
                 "mrr_sim_bridge", "config", "README.md"]


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.exists():
        pytest.fail("colcon is not installed in this venv (requirements.txt pins it)")
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / "mrr_ftc"
    src.mkdir(parents=True)
    for name in PACKAGE_FILES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, src / name)
    subprocess.run([str(colcon), "build"], cwd=ws, check=True, capture_output=True,
                   timeout=300)
    return ws / "install" / "mrr_ftc"


def test_colcon_build_installs_the_executables_for_ros2_run(colcon_install):
    lib = colcon_install / "lib" / "mrr_ftc"
    assert {p.name for p in lib.iterdir()} >= {"joint_module", "sim_bridge", "mrr"}
    assert (colcon_install / "share/mrr_ftc/package.xml").exists()
    assert (colcon_install / "share/ament_index/resource_index/packages/mrr_ftc").exists()
    assert (colcon_install / "share/mrr_ftc/config/scenarios/paper_sec5.yaml").exists()
    assert (colcon_install / "share/mrr_ftc/launch/mrr_up.launch.py").exists()


def test_colcon_built_joint_module_refuses_a_bad_parameter(colcon_install):
    site = next(colcon_install.glob("lib/python3*/site-packages"))
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run([str(colcon_install / "lib/mrr_ftc/joint_module"), "--ros-args",
                          "-p", "module:=m1", "-p", "observer.k1:=-1.0"],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "observer.k1: must be > 0, got -1.0" in out.stderr
    assert "Traceback" not in out.stderr


def test_colcon_built_sim_bridge_takes_a_scenario_name(colcon_install):
    """`ros2 run mrr_ftc sim_bridge --ros-args -p scenario:=paper_sec6` after `source
    install/setup.bash` (which sets AMENT_PREFIX_PATH to the install prefix)."""
    site = next(colcon_install.glob("lib/python3*/site-packages"))
    prefixes = os.pathsep.join([str(colcon_install),
                                os.environ.get("AMENT_PREFIX_PATH", sys.prefix)])
    env = dict(os.environ, PYTHONPATH=str(site), AMENT_PREFIX_PATH=prefixes,
               ROS_DOMAIN_ID=str(domain_for(86)), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    out = subprocess.run([str(colcon_install / "lib/mrr_ftc/sim_bridge"), "--ros-args",
                          "-p", "scenario:=paper_sec6", "-p", "duration:=0.02",
                          "-p", "exit_on_done:=true", "-p", "start_timeout:=0.01"],
                         env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "scenario 'paper_sec6'" in out.stderr and "done: 21 steps" in out.stderr


def test_venv_install_is_found_by_ament_index():
    if not os.environ.get("AMENT_PREFIX_PATH"):
        pytest.skip("AMENT_PREFIX_PATH not set: run through `make test`")
    share = Path(get_package_share_directory("mrr_ftc"))
    assert (share / "package.xml").exists()
    assert (share / "config/params/paper_sec5.yaml").exists()
    mrr = Path(sys.executable).parent / "mrr"
    out = subprocess.run([str(mrr), "scenario", "no_such_scenario", "--out", "/tmp/x"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "mrr: error: no_such_scenario: no such file" in out.stderr
