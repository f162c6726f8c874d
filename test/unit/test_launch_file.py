"""launch/mrr_up.launch.py as far as this platform can check it (no `launch`/`launch_ros`
wheels, so it is never run here): it compiles, every Node of this package names an
executable of setup.py's entry points, and every parameter it gives a node is one that node
declares."""
import ast
import py_compile
import re
from pathlib import Path

from mrr_ftc_nodes.joint_module_node import MODULE_SPEC, SPECS
from mrr_sim_bridge.bridge_params import PARAMETERS

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "launch" / "mrr_up.launch.py"
ALWAYS_DECLARED = {"use_sim_time"}          # every rclpy node


def _nodes() -> list[dict]:
    """Each ``Node(...)`` call: its literal keyword values and its parameter-dict keys."""
    tree = ast.parse(LAUNCH.read_text())
    constants = {t.id: a.value.value for a in tree.body if isinstance(a, ast.Assign)
                 and isinstance(a.value, ast.Constant) for t in a.targets}

    def literal(value):
        return value.value if isinstance(value, ast.Constant) else constants.get(value.id)

    out = []
    for call in ast.walk(tree):
        if not (isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Node"):
            continue
        kw = {k.arg: k.value for k in call.keywords}
        keys = {key.value for p in ast.walk(kw["parameters"]) if isinstance(p, ast.Dict)
                for key in p.keys if isinstance(key, ast.Constant)}
        out.append({"package": literal(kw["package"]), "executable": literal(kw["executable"]),
                    "parameters": keys})
    return out


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / "launch.pyc"), doraise=True)


def test_launch_file_names_installed_executables_and_declared_parameters():
    entry_points = set(re.findall(r'"(\w+) = [\w.]+:main"', (ROOT / "setup.py").read_text()))
    declared = {"joint_module": {s.name for s in (MODULE_SPEC, *SPECS)} | ALWAYS_DECLARED,
                "sim_bridge": {s.name for s in PARAMETERS} | ALWAYS_DECLARED}
    ours = [n for n in _nodes() if n["package"] == "mrr_ftc"]
    assert {n["executable"] for n in ours} == {"joint_module", "sim_bridge"}
    for node in ours:
        assert node["executable"] in entry_points
        unknown = node["parameters"] - declared[node["executable"]]
        assert not unknown, f"{node['executable']} does not declare {unknown}"
        assert node["parameters"], "no parameters found: the check would pass vacuously"


def test_setup_installs_the_launch_file():
    assert '"launch/mrr_up.launch.py"' in (ROOT / "setup.py").read_text()
