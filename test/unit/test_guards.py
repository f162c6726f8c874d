"""Architecture guards: the core and physics are ROS-free, and a module sees only its own data."""
import ast
import inspect
import subprocess
import sys
from pathlib import Path

from mrr_ftc_nodes.core import module as module_mod
from mrr_ftc_nodes.core.module import JointModuleCore
from mrr_sim_bridge import runner, scenario

ROOT = Path(__file__).resolve().parents[2]
ROS_PACKAGES = {"rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "diagnostic_msgs",
                "rosgraph_msgs", "builtin_interfaces", "rcl_interfaces", "ament_index_python"}
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")      # any other message/service package
ROS_FREE = [*sorted((ROOT / "mrr_ftc_nodes/core").glob("*.py")),
            *sorted((ROOT / "mrr_sim_bridge/physics").glob("*.py")),
            ROOT / "mrr_sim_bridge/runner.py", ROOT / "mrr_sim_bridge/scenario.py",
            ROOT / "mrr_sim_bridge/report.py", ROOT / "mrr_sim_bridge/calibration.py"]


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    roots = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
    return roots


def is_ros_package(root: str) -> bool:
    return root in ROS_PACKAGES or root.startswith(("rcl_", "rmw")) or root.endswith(ROS_SUFFIXES)


def test_core_and_physics_import_no_ros_package():
    """Any import counts, at module top or inside a function (the project's own import rules
    are in test_import_graph.py)."""
    offenders = {str(p.relative_to(ROOT)): {r for r in imported_roots(p) if is_ros_package(r)}
                 for p in ROS_FREE}
    assert {k: v for k, v in offenders.items() if v} == {}


def test_offline_stack_runs_without_loading_rclpy():
    code = ("import sys; import mrr_sim_bridge.runner, mrr_sim_bridge.calibration, "
            "mrr_ftc_nodes.core.module; "
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS_PACKAGES!r}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_module_core_api_takes_only_its_own_measurement():
    # applied: the command its own drive applied (the encoder's effort), nothing of another
    assert list(inspect.signature(JointModuleCore.step).parameters) == [
        "self", "t", "q", "qdot", "tau_s", "applied"]
    # nothing in the core module file names another module, the plant or the scenario
    assert not imported_roots(Path(module_mod.__file__)) & {"mrr_sim_bridge"}


def test_each_module_output_is_a_function_of_its_own_input_stream(monkeypatch):
    """Record every module's inputs and outputs in a closed loop of 1.5 s, then replay each
    module's own inputs into a fresh core: the outputs must be identical. Any hidden path
    between modules (shared state, another module's signal) would break the equality."""
    raw = scenario.load_raw(ROOT / "config/scenarios/paper_sec5.yaml")
    raw["duration"] = 1.5
    raw["events"] = [{"t": 0.7, "module": "m2", "actuator_effectiveness": 0.5}]
    scen = scenario.from_dict(raw)
    log: dict[int, list] = {}
    original = JointModuleCore.step

    def recording_step(self, t, q, qdot, tau_s, applied=None):
        out = original(self, t, q, qdot, tau_s, applied)
        log.setdefault(id(self), []).append(((t, q, qdot, tau_s, applied), out))
        return out

    monkeypatch.setattr(JointModuleCore, "step", recording_step)
    result = runner.run(scen)
    monkeypatch.setattr(JointModuleCore, "step", original)
    assert len(log) == 3
    for core, setup in zip(result.cores, scen.modules, strict=True):
        fresh = JointModuleCore(setup.config, setup.trajectory, scen.control_period)
        for inputs, out in log[id(core)]:
            assert fresh.step(*inputs) == out
    # and the inputs a module got are its own sensor's: its q follows its own trajectory
    for core, setup in zip(result.cores, scen.modules, strict=True):
        t, q = log[id(core)][-1][0][:2]
        assert abs(q - setup.trajectory(t)[0]) < 1e-3
