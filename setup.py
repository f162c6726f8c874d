"""ament_python package mrr_ftc.

`colcon build` honours setup.cfg and puts the executables in lib/mrr_ftc/ for `ros2 run`;
a plain `pip install .` (the project venv) puts them in <venv>/bin and still installs the
ament index marker and package.xml, so ament_index_python finds the package once
AMENT_PREFIX_PATH points at the venv.
"""
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "mrr_ftc"


def _tree(folder):
    """data_files entries that reproduce `folder` under share/<pkg>/."""
    entries = {}
    for path in sorted(Path(folder).rglob("*")):
        if path.is_file():
            entries.setdefault(str(Path("share", PACKAGE, path.parent)), []).append(str(path))
    return sorted(entries.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["mrr_ftc_nodes", "mrr_ftc_nodes.*",
                                    "mrr_sim_bridge", "mrr_sim_bridge.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", ["launch/mrr_up.launch.py"]),
        *_tree("config"),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="mrr_ftc maintainers",
    maintainer_email="maintainers@mrr-ftc.org",
    description="Decentralised fault-tolerant control and fault detection for modular robots",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "mrr = mrr_sim_bridge.tools.cli:main",
            "joint_module = mrr_ftc_nodes.joint_module_node:main",
            "sim_bridge = mrr_sim_bridge.bridge_node:main",
        ],
    },
)
