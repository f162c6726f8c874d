"""Host-side tools around the simulation: the ``mrr`` command (cli), ROS graph tools standing in
for the ros2 CLI (ros_graph), the demo, the soak harness, and the recorder that turns the
modules' residual streams into a run's metrics (step_recorder). Nothing robot-side imports
these."""
