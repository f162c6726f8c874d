"""Soak (issue: reliability): 3 simulated minutes of lockstep, the sim_bridge and three
joint_module processes, fault-free with the payload toggled every minute.

No step is missed or answered late by any module, no fault event is logged, tracking stays
within the 2 mrad of the Section V targets, every process exits cleanly, and no process's
resident memory grows by more than MEMORY_GROWTH_BOUND between the end of the warm-up (first
20 % of the run) and the last 20 % of the run. The bound is about 30 times the growth
measured over 10 minutes (at most 0.07 MiB; README, "Failure handling") and below what a
per-step leak of 100 bytes (1.8 MB over the 18,000 steps) would add, so such a leak fails.
bench/bench_soak.py runs longer (10 or 60 minutes, at 1 kHz).
"""
from mrr_sim_bridge.tools.soak import default_plan, format_figures, run_soak
from test.rosutil import domain_for

MEMORY_GROWTH_BOUND = 1.5 * 1024 * 1024     # bytes per process over the run
MINUTES = 3.0


def test_three_minutes_of_lockstep_with_three_module_processes(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_for(12)))
    result = run_soak(default_plan(minutes=MINUTES, timeout_s=900.0, sample_period_s=0.25),
                      tmp_path)
    print(format_figures(result))
    summary = result.summary
    names = ("m1", "m2", "m3")
    assert summary["steps"] == summary["steps_planned"] == round(60 * MINUTES * 100) + 1
    for name in names:
        counters = summary["counters"][name]
        assert counters["accepted"] == summary["steps"], counters
        assert counters["missed"] == counters["late"] == counters["wrong_stamp"] == 0
        assert counters["invalid"] == counters["duplicate"] == 0
        assert summary["tracking"][name]["max_abs_rad"] <= 2e-3
    assert [(r["module"], r["kind"], r["step"]) for r in summary["reconfigurations"]] == \
        [(name, "live", 0) for name in names], "a module was lost or re-attached"
    assert result.events == [], "fault events in a fault-free run"
    assert result.exit_codes == {"sim_bridge": 0, "m1": 0, "m2": 0, "m3": 0}
    for process, memory in result.memory.items():
        assert memory["samples"] >= 60, (process, memory)
        assert memory["growth"] <= MEMORY_GROWTH_BOUND, (process, memory)
