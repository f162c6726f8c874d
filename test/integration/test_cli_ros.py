"""`mrr fault` and `mrr payload` end to end: the CLI process sets the running bridge's
run-time parameters, the change reaches the plant at the next step, and refused values give
a non-zero exit status with the reason."""
import subprocess
import sys

from test.rosutil import domain_for, idle_bridge, ros_context, spin_until


def run_cli(ex, *args):
    """Run `mrr ARGS` while this process spins the bridge; (exit status, stdout, stderr)."""
    proc = subprocess.Popen([sys.executable, "-m", "mrr_sim_bridge.tools.cli", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert spin_until(ex, lambda: proc.poll() is not None, timeout=60.0), "mrr did not end"
    out, err = proc.communicate()
    return proc.returncode, out, err


def test_mrr_fault_and_payload_reach_the_running_bridge(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(16)))
    with ros_context() as (ctx, ex):
        bridge = idle_bridge(ctx)     # no module nodes: it steps the braked chain at once
        ex.add_node(bridge)
        try:
            assert spin_until(ex, lambda: bridge.core.k > 10, timeout=30.0)
            code, out, err = run_cli(ex, "fault", "m1", "0.5")
            assert code == 0, err
            assert "fault.m1 = 0.5 set on /mrr/sim_bridge" in out
            assert spin_until(ex, lambda: bridge.core.k_true["m1"] == 0.5, timeout=5.0)
            assert bridge.core.k_true["m2"] == bridge.core.k_true["m3"] == 1.0

            code, out, err = run_cli(ex, "payload", "2.0")
            assert code == 0, err
            assert spin_until(ex, lambda: bridge.core.payload_mass == 2.0, timeout=5.0)

            code, _, err = run_cli(ex, "fault", "m1", "1.5")      # refused by the CLI
            assert code == 2 and "effectiveness: must be in [0, 1], got 1.5" in err
            code, _, err = run_cli(ex, "fault", "m9", "0.5")      # refused by the bridge
            assert code == 2 and "fault.m9 refused by /mrr/sim_bridge: no such parameter" in err
            assert bridge.core.k_true["m1"] == 0.5
        finally:
            bridge.destroy_node()


def test_a_cli_command_whose_ros_teardown_hangs_still_exits_with_its_answer(monkeypatch):
    # the hang seen once in test_readme_commands.py (`mrr node info` printed its answer and
    # never exited), forced here: rclpy's shutdown blocks for ever in the CLI process
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(17)))
    script = ("import sys, threading, rclpy\n"
              "rclpy.try_shutdown = lambda *a, **k: threading.Event().wait()\n"
              "from mrr_sim_bridge.tools import cli\n"
              "sys.exit(cli.main(['topic', 'list', '--wait', '0.5']))\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=60.0)
    assert proc.returncode == 0, proc.stderr
    assert "/rosout" in proc.stdout.split()          # its answer: this graph's topics
    assert "the ROS teardown did not finish within 5 s; exiting without it" in proc.stderr
