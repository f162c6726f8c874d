"""The sim_bridge and one joint_module per module, as ``mrr up`` starts them (full ROS 2
install; the project venv has no ``launch`` package, use ``mrr up`` there).

    ros2 launch mrr_ftc mrr_up.launch.py                                  # Section V, m1..m3
    ros2 launch mrr_ftc mrr_up.launch.py modules:=m1,m2 run_dir:=/tmp/run  # run m3 by hand
    ros2 launch mrr_ftc mrr_up.launch.py robot_state_publisher:=true       # TF for RViz

Arguments: ``scenario`` and ``params_file`` (paths; default the installed Section V files),
``modules`` (comma separated: the modules started here; the bridge waits for every module
of the scenario), ``mode`` (lockstep | realtime), ``detach_policy`` (brake | limp |
detach), ``run_dir`` (each module's state file and fault-event log go to
``<run_dir>/state/``), ``robot_state_publisher`` (true: also start it with the chain's URDF,
for TF in RViz; the bridge publishes ``/joint_states`` and ``/robot_description``). The
launch ends when the bridge has finished the scenario (``exit_on_done``).

Checked in the project's tests as far as the venv allows: the file compiles, names only
executables of setup.py's entry points and only parameters the nodes declare. It has not
been run here (no ``launch``/``launch_ros`` wheels).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription
from mrr_sim_bridge import scenario as scenario_mod
from mrr_sim_bridge.physics.urdf import build_urdf

PACKAGE = "mrr_ftc"


def _nodes(context):
    share = get_package_share_directory(PACKAGE)

    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    scenario = arg("scenario") or os.path.join(share, "config/scenarios/paper_sec5.yaml")
    params_file = arg("params_file") or os.path.join(share, "config/params/paper_sec5.yaml")
    state = os.path.join(os.path.abspath(arg("run_dir")), "state")
    os.makedirs(state, exist_ok=True)
    bridge = Node(package=PACKAGE, executable="sim_bridge", name="sim_bridge", namespace="/mrr",
                  output="screen",
                  parameters=[{"scenario": scenario, "mode": arg("mode"),
                               "detach_policy": arg("detach_policy"), "exit_on_done": True}])
    actions = [bridge, RegisterEventHandler(OnProcessExit(
        target_action=bridge, on_exit=[EmitEvent(event=Shutdown(reason="scenario done"))]))]
    for module in [m.strip() for m in arg("modules").split(",") if m.strip()]:
        actions.append(Node(
            package=PACKAGE, executable="joint_module", name="joint_module",
            namespace=f"/mrr/{module}", output="screen",
            parameters=[params_file,
                        {"module": module, "use_sim_time": True,
                         "state_file": os.path.join(state, f"{module}.state.json"),
                         "event_log": os.path.join(state, f"{module}.fault_events.jsonl")}]))
    if arg("robot_state_publisher").lower() == "true":
        scen = scenario_mod.load(scenario)
        urdf = build_urdf([m.hardware for m in scen.modules], scen.payload_mass, visual=True)
        actions.append(Node(package="robot_state_publisher", executable="robot_state_publisher",
                            output="screen",
                            parameters=[{"robot_description": urdf, "use_sim_time": True}]))
    return actions


ARGUMENTS = (   # name, default, description
    ("scenario", "", "scenario YAML (default: Section V, installed)"),
    ("params_file", "", "joint_module params file (default: Section V)"),
    ("modules", "m1,m2,m3", "modules started here, comma separated"),
    ("mode", "lockstep", "lockstep | realtime"),
    ("detach_policy", "brake", "brake | limp | detach"),
    ("run_dir", "results/launch", "state files and fault-event logs in run_dir/state"),
    ("robot_state_publisher", "false", "true: start robot_state_publisher (TF for RViz)"),
)


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in ARGUMENTS),
        OpaqueFunction(function=_nodes),
    ])
