"""The bridge's ROS-free core: step state machine against runner.run, command verdicts and
counters, misses, policies (brake, limp, detach), run-time changes, live-set bookkeeping."""
from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mrr_ftc_nodes.core.module import JointModuleCore
from mrr_ftc_nodes.core.timebase import to_ns as stamp_key_of
from mrr_sim_bridge import runner, scenario
from mrr_sim_bridge.bridge_core import FIRST_STEP_TIMEOUT_S, BridgeCore
from mrr_sim_bridge.bridge_params import (
    PARAMETERS,
    SENSOR_FAULTS,
    check_choice,
    runtime_parameters,
)
from mrr_sim_bridge.bridge_records import COUNTER_FIELDS, Phase, Verdict
from mrr_sim_bridge.live_set import LiveSet

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "config/scenarios/paper_sec5.yaml"
ROS_PACKAGES = ("rclpy", "std_msgs", "sensor_msgs", "geometry_msgs", "builtin_interfaces",
                "rcl_interfaces", "rosgraph_msgs", "diagnostic_msgs")


def scen(duration=0.05, **changes) -> scenario.Scenario:
    raw = scenario.load_raw(SCENARIO)
    raw["duration"] = duration
    raw.update(changes)
    return scenario.from_dict(raw)


def make_core(s=None, live=("m1", "m2", "m3"), **kwargs) -> BridgeCore:
    core = BridgeCore(s or scen(), record=True, **kwargs)
    for m in live:
        core.set_live(m, True, now=0.0)
    core.start(now=0.0)
    return core


def answer(core, step, cores=None, only=None, value=1.0):
    """Every attached module (or ``only``) answers the step (from its core if given)."""
    for smp in step.samples:
        if only is not None and smp.name not in only:
            continue
        tau = value
        if cores is not None:
            tau = cores[smp.name].step(step.t, smp.q, smp.qdot, smp.tau_s).tau_c
        assert core.offer_command(smp.name, step.key, [smp.name], [tau], now=0.0) \
            is Verdict.ACCEPTED


def run_all(core, cores=None):
    while (step := core.begin_step(now=0.0)) is not None:
        answer(core, step, cores)
        assert core.complete
        core.finish_step()


# ---------------------------------------------------------------------------- determinism
def test_lockstep_loop_equals_runner_run_exactly():
    s = scen(1.5, events=[{"t": 0.7, "module": "m2", "actuator_effectiveness": 0.4},
                          {"t": 0.9, "module": "m3", "torque_sensor_offset": 0.5},
                          {"t": 1.0, "payload_mass": 1.0}])
    reference = runner.run(s, plots=False)
    core = make_core(s)
    run_all(core, dict(zip(s.names, runner.build_cores(s), strict=True)))
    q = np.asarray(core.history["q"])
    for i, name in enumerate(s.names):
        assert np.array_equal(q[:, i], reference.recorder.series(name, "q"))
        assert np.array_equal(np.asarray(core.history["tau_c"])[:, i],
                              reference.recorder.series(name, "tau_c"))
        assert np.array_equal(np.asarray(core.history["k_true"])[:, i],
                              reference.recorder.series(name, "k_true"))
    assert core.phase is Phase.DONE and core.k == reference.recorder.size == 1501
    assert core.plant.payload_mass == 1.0
    assert core.sensor_faults == {"m3": {"torque_sensor_offset": 0.5}}
    rec = core.recorder()
    np.testing.assert_array_equal(rec.series("m1", "q_d"), reference.recorder.series("m1", "q_d"))


def test_duration_overrides_the_scenario_and_counts_steps_like_the_runner():
    core = make_core(scen(1.0), duration=0.02)
    run_all(core)
    assert core.n_steps == 21 and core.k == 21
    s = core.summary()
    assert s["steps"] == 21 and s["counters"]["m1"]["accepted"] == 21
    assert set(s["counters"]["m1"]) == set(COUNTER_FIELDS)


# ---------------------------------------------------------------------------- verdicts
def test_command_verdicts_and_counters():
    core = make_core()
    first = core.begin_step(now=0.0)
    answer(core, first)
    core.finish_step()
    step = core.begin_step(now=0.0)
    key = step.key
    offer = core.offer_command
    assert offer("m1", first.key, ["m1"], [1.0]) is Verdict.LATE
    assert offer("m1", key + 1, ["m1"], [1.0]) is Verdict.WRONG_STAMP      # off the grid
    assert offer("m1", key + 1_000_000, ["m1"], [1.0]) is Verdict.WRONG_STAMP  # future step
    assert offer("m1", key, ["m2"], [1.0]) is Verdict.INVALID
    assert offer("m1", key, ["m1"], [1.0, 2.0]) is Verdict.INVALID
    assert offer("m1", key, ["m1"], [math.nan]) is Verdict.INVALID
    assert offer("m1", key, ["m1"], [math.inf]) is Verdict.INVALID
    assert offer("m1", key, ["m1"], []) is Verdict.INVALID
    assert offer("m1", key, ["m1"], [2.5]) is Verdict.ACCEPTED
    assert offer("m1", key, ["m1"], [3.0]) is Verdict.DUPLICATE
    assert offer("nobody", key, ["nobody"], [1.0]) is Verdict.UNEXPECTED
    assert core.awaiting == {"m2", "m3"} and not core.complete
    c = core.counters["m1"].as_dict()
    assert c == {"accepted": 2, "late": 1, "wrong_stamp": 2, "invalid": 5, "missed": 0,
                 "duplicate": 1, "unexpected": 0, "dropped": 0, "measurements_dropped": 0}
    answer(core, step, only={"m2", "m3"})
    core.finish_step()
    assert core.history["tau_c"][-1] == [2.5, 1.0, 1.0]     # the first accepted one applies


def answer_unlost(core, step, cores):
    """Each module with a complete (encoder, torque) pair steps its core and answers."""
    verdicts = {}
    for smp in step.samples:
        if smp.encoder and smp.torque:                 # as a module node steps it
            tau = cores[smp.name].step(step.t, smp.q, smp.qdot, smp.tau_s, smp.applied).tau_c
            verdicts[smp.name] = core.offer_command(smp.name, step.key, [smp.name], [tau],
                                                    now=0.0)
    return verdicts


def test_injected_loss_is_the_runners_and_is_counted():
    loss = {"encoder": 0.1, "torque": 0.05, "command": 0.1, "seed": 3}
    s = scen(1.0, message_loss=loss,
             events=[{"t": 0.5, "module": "m1", "actuator_effectiveness": 0.5}])
    reference = runner.run(s, plots=False)
    core = make_core(s)
    cores = dict(zip(s.names, runner.build_cores(s), strict=True))
    unpublished = dict.fromkeys(s.names, 0)
    dropped = dict.fromkeys(s.names, 0)
    while (step := core.begin_step(now=0.0)) is not None:
        for smp in step.samples:
            unpublished[smp.name] += not (smp.encoder and smp.torque)
        for name, verdict in answer_unlost(core, step, cores).items():
            assert verdict in (Verdict.ACCEPTED, Verdict.DROPPED)
            dropped[name] += verdict is Verdict.DROPPED
        assert core.complete, "a module without a measurement must not be awaited"
        core.finish_step()
    for i, name in enumerate(s.names):
        assert np.array_equal(np.asarray(core.history["q"])[:, i],
                              reference.recorder.series(name, "q"))
        assert np.array_equal(np.asarray(core.history["tau_c"])[:, i],
                              reference.recorder.series(name, "tau_c"))
        c = core.counters[name]
        assert c.measurements_dropped == unpublished[name] and c.dropped == dropped[name]
        assert c.missed == 0
        steps = core.n_steps
        # P(encoder or torque lost) = 1 - 0.9 * 0.95 = 0.145; 5 sigma around it
        assert abs(c.measurements_dropped / steps - 0.145) < 5 * math.sqrt(0.145 * 0.855 / steps)
        assert 0 < c.dropped < c.accepted


def test_a_lost_command_holds_the_previous_one():
    s = scen(0.05, message_loss={"command": 1.0})
    core = make_core(s)
    step = core.begin_step(now=0.0)
    for smp in step.samples:
        assert core.offer_command(smp.name, step.key, [smp.name], [5.0], now=0.0) \
            is Verdict.DROPPED
    assert core.complete
    core.finish_step()
    assert core.history["tau_c"][-1] == [0.0, 0.0, 0.0]


def test_stamp_key_is_the_rounded_nanosecond():
    assert stamp_key_of(0.0) == 0
    assert stamp_key_of(0.001) == 1_000_000
    assert stamp_key_of(7 * 0.001) == 7_000_000
    assert stamp_key_of(123.456789) == 123_456_789_000


def test_commands_before_start_or_from_a_module_not_attached_are_unexpected():
    core = BridgeCore(scen(), record=True)
    core.set_live("m1", True, now=0.0)
    assert core.offer_command("m1", 0, ["m1"], [1.0]) is Verdict.UNEXPECTED   # waiting
    core.start(now=0.0)
    step = core.begin_step(now=0.0)
    assert step.samples[0].name == "m1" and len(step.samples) == 1
    assert core.offer_command("m2", step.key, ["m2"], [1.0]) is Verdict.UNEXPECTED
    assert core.counters["m2"].unexpected == 1


def test_the_first_step_waits_longer_for_late_matched_command_writers():
    core = make_core(step_timeout=0.5)
    step = core.begin_step(now=10.0)
    assert not core.expired(10.5) and not core.expired(10.0 + FIRST_STEP_TIMEOUT_S - 0.01)
    assert core.expired(10.0 + FIRST_STEP_TIMEOUT_S)
    answer(core, step)
    core.finish_step()
    core.begin_step(now=20.0)
    assert core.expired(20.5)                 # from step 1 on: step_timeout


def test_timeout_counts_a_miss_and_holds_the_last_command():
    core = make_core(step_timeout=0.5)
    step = core.begin_step(now=10.0)
    answer(core, step, value=2.0)
    core.finish_step()
    step = core.begin_step(now=11.0)
    answer(core, step, only={"m1", "m3"}, value=3.0)
    assert not core.complete and core.awaiting == {"m2"}
    assert not core.expired(11.4) and core.expired(11.5)
    core.finish_step()
    assert core.counters["m2"].missed == 1 and core.counters["m1"].missed == 0
    assert core.history["tau_c"][-1] == [3.0, 2.0, 3.0]
    # its late answer to that step is counted, not applied (lockstep)
    step = core.begin_step(now=12.0)
    assert core.offer_command("m2", stamp_key_of(core.dt), ["m2"], [9.0]) is Verdict.LATE
    answer(core, step, only={"m1", "m3"}, value=3.0)
    core.finish_step()
    assert core.history["tau_c"][-1] == [3.0, 2.0, 3.0]


def test_realtime_applies_a_late_command_as_the_latest():
    core = make_core(mode="realtime")
    step0 = core.begin_step(now=0.0)
    answer(core, step0, value=1.0)
    core.finish_step()
    core.begin_step(now=0.001)
    core.finish_step()                                      # the tick: nobody answered
    assert {m: c.missed for m, c in core.counters.items()} == {"m1": 1, "m2": 1, "m3": 1}
    core.begin_step(now=0.002)
    assert core.offer_command("m1", stamp_key_of(core.dt), ["m1"], [5.0]) is Verdict.LATE
    assert core.offer_command("m1", step0.key, ["m1"], [7.0]) is Verdict.LATE  # older: no
    core.finish_step()
    assert core.history["tau_c"][-1] == [5.0, 1.0, 1.0]


# ---------------------------------------------------------------------------- policies
def lose(core, module, now=1.0):
    rec = core.set_live(module, False, now=now, wall_time=100.0)
    assert rec is not None and rec.kind == "lost"
    return rec


def test_brake_locks_a_lost_module_and_releases_it_on_return():
    core = make_core()
    step = core.begin_step(now=0.0)
    answer(core, step, only={"m1", "m2"}, value=1.0)
    assert not core.complete
    rec = lose(core, "m3")
    assert core.complete                       # no longer awaited: the step completes
    assert rec.action == "pending"
    core.finish_step()
    assert rec.action == "brake" and rec.applied_step == 0 and core.locked["m3"] is True
    assert core.history["tau_c"][-1] == [1.0, 1.0, 0.0]
    assert core.counters["m3"].missed == 0
    step = core.begin_step(now=0.0)
    assert [s.name for s in step.samples] == ["m1", "m2"]
    answer(core, step)
    core.finish_step()
    q3 = core.plant.true_state()[0][2]
    for _ in range(5):
        answer(core, core.begin_step(now=0.0))
        core.finish_step()
    assert core.plant.true_state()[0][2] == q3 and core.plant.true_state()[1][2] == 0.0
    back = core.set_live("m3", True, now=2.0)
    # probation: its samples go out, it is not awaited, the brake holds until it answers
    step = core.begin_step(now=0.0)
    assert [s.name for s in step.samples] == ["m1", "m2", "m3"]
    # each sample says what was applied over the last period: nothing on the braked joint
    assert [s.applied for s in step.samples] == [1.0, 1.0, 0.0]
    assert core.awaiting == {"m1", "m2"} and core.locked["m3"] is True
    assert back.action == "pending"
    answer(core, step, only={"m1", "m2"})
    assert core.complete
    core.finish_step()
    step = core.begin_step(now=0.0)                  # its (late) answer to the last step ...
    assert core.offer_command("m3", stamp_key_of((step.k - 1) * core.dt), ["m3"],
                              [4.0]) is Verdict.LATE
    assert core.awaiting == {"m1", "m2"}
    answer(core, step, only={"m1", "m2"})
    core.finish_step()
    assert core.history["tau_c"][-1] == [1.0, 1.0, 0.0]      # not applied: still braked
    step = core.begin_step(now=0.0)                  # ... proves it gets them: released
    assert back.action == "release" and core.locked["m3"] is False

    assert core.awaiting == {"m1", "m2", "m3"} and not core.probation
    assert [s.applied for s in step.samples] == [1.0, 1.0, 0.0]     # still braked before
    answer(core, step, value=2.0)
    core.finish_step()
    assert core.history["tau_c"][-1] == [2.0, 2.0, 2.0]
    assert [s.applied for s in core.begin_step(now=0.0).samples] == [2.0, 2.0, 2.0]
    assert [r.kind for r in core.reconfigurations] == ["live"] * 3 + ["lost", "live"]


def test_a_module_on_probation_that_never_answers_does_not_stall_the_others():
    core = make_core(live=("m1", "m2"))
    answer(core, core.begin_step(now=0.0))
    core.finish_step()
    core.set_live("m3", True, now=1.0)
    for _ in range(5):
        step = core.begin_step(now=0.0)
        assert "m3" in {s.name for s in step.samples} and core.awaiting == {"m1", "m2"}
        answer(core, step, only={"m1", "m2"})
        core.finish_step()
    assert core.locked["m3"] is True and core.counters["m3"].missed == 0
    assert core.summary()["probation"] == ["m3"]


def test_limp_gives_zero_torque_and_leaves_the_joint_free():
    core = make_core(policy="limp")
    step = core.begin_step(now=0.0)
    answer(core, step, value=1.0)
    core.finish_step()
    lose(core, "m2")
    answer(core, core.begin_step(now=0.0), value=1.0)
    core.finish_step()
    assert core.locked == {"m1": False, "m2": False, "m3": False}
    assert core.history["tau_c"][-1] == [1.0, 0.0, 1.0]
    assert core.reconfigurations[-1].action == "limp"


def test_detach_rebuilds_the_chain_without_the_module_and_the_links_above():
    core = make_core(scen(0.5, payload_mass=1.5, events=[
        {"t": 0.001, "module": "m1", "actuator_effectiveness": 0.7}]), policy="detach",
        detach_grace=0.0)
    for _ in range(20):
        answer(core, core.begin_step(now=0.0))
        core.finish_step()
    q_before, v_before, _ = core.plant.true_state()
    step = core.begin_step(now=0.0)
    answer(core, step, only={"m1"})
    lose(core, "m2")
    assert core.complete          # m3's command is not awaited once m2's hardware goes
    core.finish_step()
    assert core.plant_names == ["m1"] and core.plant.n == 1
    assert core.detached == ["m2", "m3"]
    assert core.plant.payload_mass == 0.0
    assert core.plant.actuator_effectiveness == [0.7]
    kinds = {(r.module, r.kind): r.action for r in core.reconfigurations}
    assert kinds[("m2", "lost")] == "detach"
    assert kinds[("m3", "detached")] == "detach (distal to m2)"
    # the state of the remaining joint is carried over: one step away from where it was
    q_after = core.plant.true_state()[0][0]
    assert abs(q_after - q_before[0]) < 2 * core.dt * (abs(v_before[0]) + 1.0)
    step = core.begin_step(now=0.0)
    assert [s.name for s in step.samples] == ["m1"]
    assert core.offer_command("m3", step.key, ["m3"], [1.0]) is Verdict.UNEXPECTED
    assert core.set_live("m2", True, now=5.0).action == "none (hardware detached)"
    answer(core, step)
    core.finish_step()
    assert core.begin_step(now=0.0).samples[0].name == "m1" and core.attached == ("m1",)
    core.finish_step()
    run_all(core)                                          # the truncated chain runs on
    assert core.phase is Phase.DONE


def test_detach_brakes_first_and_removes_only_after_the_grace_or_once_the_node_left():
    core = make_core(policy="detach", detach_grace=1.0)
    answer(core, core.begin_step(now=0.0))
    core.finish_step(now=0.0)
    step = core.begin_step(now=0.0)
    answer(core, step, only={"m1", "m3"})
    lost = lose(core, "m2")
    core.finish_step(now=10.0)
    assert core.plant_names == ["m1", "m2", "m3"] and core.detached == []
    assert core.locked == {"m1": False, "m2": True, "m3": False}
    assert lost.action == "brake (detach pending)"
    # back within the grace (a stalled node, not a dead one): released, hardware kept
    core.set_live("m2", True, now=10.5)
    answer(core, core.begin_step(now=10.5))         # on probation: its command proves it
    core.finish_step(now=10.5)
    answer(core, core.begin_step(now=10.6))
    core.finish_step(now=10.6)
    assert core.locked == {"m1": False, "m2": False, "m3": False}
    assert core.reconfigurations[-1].action == "release" and core.detached == []
    # lost again, silent past the grace: removed with the links above
    answer(core, core.begin_step(now=11.0), only={"m1", "m3"})
    again = lose(core, "m2", now=11.0)
    core.finish_step(now=11.0)
    assert core.detached == []
    answer(core, core.begin_step(now=11.9), only={"m1"})
    core.finish_step(now=11.9)
    assert core.detached == []
    answer(core, core.begin_step(now=12.0), only={"m1"})
    core.finish_step(now=12.0)
    assert core.detached == ["m2", "m3"] and again.action == "detach"
    # a node known to have left the graph is removed at once
    other = make_core(policy="detach", detach_grace=5.0)
    answer(other, other.begin_step(now=0.0), only={"m1", "m2"})
    lose(other, "m3")
    other.set_gone("m3", True)
    other.finish_step(now=0.1)
    assert other.detached == ["m3"]


def test_detaching_the_base_module_leaves_no_plant_and_time_runs_on():
    core = make_core(policy="detach", detach_grace=0.0)
    core.begin_step(now=0.0)
    lose(core, "m1")
    core.finish_step()
    assert core.plant is None and core.detached == ["m1", "m2", "m3"]
    run_all(core)
    assert core.k == core.n_steps and core.locked == {}


def test_a_module_never_live_gets_the_policy_from_the_first_step():
    core = make_core(live=("m1", "m2"))
    answer(core, core.begin_step(now=0.0))
    core.finish_step()
    assert core.locked["m3"] is True
    assert core.reconfigurations[-1].kind == "absent"
    assert core.reconfigurations[-1].action == "brake"


def test_notice_latency_is_the_wall_time_since_the_last_command():
    core = make_core()
    step = core.begin_step(now=0.0)
    answer(core, step)
    core.finish_step()
    core.begin_step(now=0.0)
    assert core.offer_command("m3", step.key, ["m3"], [0.0], now=4.0) is Verdict.LATE
    assert lose(core, "m3", now=4.19).notice_latency_s == pytest.approx(0.19)


def test_a_loss_noticed_after_the_module_answered_is_only_suspected():
    core = make_core()
    step = core.begin_step(now=0.0)
    answer(core, step, only={"m1", "m2"})
    assert core.set_live("m2", False, now=0.2, wall_time=50.0) is None   # false alarm?
    assert core.suspects == {"m2"} and "m2" in core.live
    assert core.check_suspects(now=1.0) == []          # no grace before its next step
    answer(core, step, only={"m3"})
    core.finish_step()
    step = core.begin_step(now=1.0)
    assert core.awaiting == {"m1", "m2", "m3"}
    answer(core, step)                                  # it answers: alive after all
    assert not core.suspects and core.check_suspects(now=5.0) == []
    core.finish_step()
    assert [r.kind for r in core.reconfigurations] == ["live"] * 3 and not core.locked["m2"]
    # the same, but it does not answer: lost with the times of the first notice
    step = core.begin_step(now=2.0)
    answer(core, step, only={"m2"})
    core.set_live("m2", False, now=2.2, wall_time=60.0)
    answer(core, step, only={"m1", "m3"})
    core.finish_step()
    step = core.begin_step(now=2.5)
    answer(core, step, only={"m1", "m3"})
    assert core.check_suspects(now=2.59) == []
    (rec,) = core.check_suspects(now=2.6)
    assert (rec.module, rec.kind, rec.wall, rec.wall_time) == ("m2", "lost", 2.2, 60.0)
    assert core.complete and "m2" not in core.live
    core.finish_step()
    assert core.locked["m2"] is True
    # noticed live again before the grace ended: never lost
    step = core.begin_step(now=3.0)
    answer(core, step, only={"m1"})
    core.set_live("m1", False, now=3.1)
    assert core.set_live("m1", True, now=3.15) is None and not core.suspects


# ---------------------------------------------------------------------------- run-time
def test_runtime_fault_and_payload_apply_at_the_next_step():
    core = make_core()
    answer(core, core.begin_step(now=0.0))
    core.request_fault("m2", 0.25)
    core.request_payload(3.0)
    assert core.plant.actuator_effectiveness == [1.0, 1.0, 1.0]
    core.finish_step()
    core.begin_step(now=0.0)
    assert core.plant.actuator_effectiveness == [1.0, 0.25, 1.0]
    assert core.plant.payload_mass == 3.0 and core.k_true["m2"] == 0.25
    for bad in (("m9", 0.5), ("m1", 1.5), ("m1", -0.1), ("m1", True)):
        with pytest.raises(ValueError, match="fault"):
            core.request_fault(*bad)
    with pytest.raises(ValueError, match="payload_mass"):
        core.request_payload(-1.0)


def test_constructor_validates_its_settings():
    s = scen()
    for kwargs, match in (({"mode": "fast"}, "mode"), ({"policy": "drop"}, "detach_policy"),
                          ({"step_timeout": 0.0}, "step_timeout"),
                          ({"duration": -1.0}, "duration")):
        with pytest.raises(ValueError, match=match):
            BridgeCore(s, **kwargs)
    core = BridgeCore(s)
    with pytest.raises(RuntimeError):
        core.begin_step()
    with pytest.raises(ValueError, match="module"):
        core.set_live("m7", True)


# ---------------------------------------------------------------------------- live set
def counts(ls, writers, readers, now, local=0):
    ls.on_counts("m1", writers, local, {"encoder": readers, "torque": readers}, now=now)


def test_live_set_reports_a_remote_module_once_reachable_and_loses_it_at_once():
    ls = LiveSet(["m1"], settle_s=0.1)
    counts(ls, 1, 0, now=0.0)
    assert ls.alive["m1"] and ls.poll(0.1) == []           # streams not matched yet
    counts(ls, 1, 1, now=0.2)
    assert ls.poll(0.2) == [] and ls.poll(0.29) == []      # settling
    assert ls.poll(0.31) == [("m1", True)]
    ls.on_liveliness("m1", 1, 0, now=0.3)
    ls.on_liveliness("m1", 0, 1, now=5.0)                  # SIGKILL: lease expired
    assert ls.poll(5.0) == [("m1", False)]
    # restarted: a new writer; the dead reader is still matched, so wait for a second one
    counts(ls, 2, 1, now=6.0)
    ls.on_liveliness("m1", 1, 1, now=6.0)
    assert ls.poll(6.5) == []
    counts(ls, 2, 2, now=6.6)
    assert ls.poll(6.6) == [] and ls.poll(6.71) == [("m1", True)]


def test_live_set_stale_endpoints_leaving_lower_the_baseline():
    ls = LiveSet(["m1"], settle_s=0.0)
    counts(ls, 1, 1, now=0.0)
    assert ls.poll(0.0) == [("m1", True)]
    ls.on_liveliness("m1", 0, 1, now=1.0)
    assert ls.poll(1.0) == [("m1", False)]
    counts(ls, 0, 0, now=21.0)                             # participant lease: all gone
    counts(ls, 1, 0, now=30.0)                             # restarted, readers not yet
    ls.on_liveliness("m1", 1, 1, now=30.0)
    assert ls.poll(30.0) == []
    counts(ls, 1, 1, now=30.1)
    assert ls.poll(30.1) == [("m1", True)]


def test_live_set_a_writer_back_without_a_new_one_is_the_same_node_at_once():
    ls = LiveSet(["m1"], settle_s=0.1)
    counts(ls, 1, 1, now=0.0)
    assert ls.poll(0.2) == [("m1", True)]
    ls.on_liveliness("m1", 1, 0, now=0.2)
    ls.on_liveliness("m1", 0, 1, now=3.0)       # silent while the lockstep stalled
    assert ls.poll(3.0) == [("m1", False)]
    ls.on_liveliness("m1", 1, 0, now=3.1)       # its next liveliness announcement
    assert ls.poll(3.1) == [("m1", True)]


def test_live_set_ignores_liveliness_of_writers_in_the_own_participant():
    ls = LiveSet(["m1"], settle_s=0.0)
    counts(ls, 1, 1, now=0.0, local=1)
    assert ls.poll(0.0) == [("m1", True)]
    ls.on_liveliness("m1", 0, 1, now=1.0)          # FastDDS: 200 ms without a sample
    assert ls.poll(1.0) == []
    counts(ls, 0, 0, now=2.0)                      # node destroyed
    assert ls.poll(2.0) == [("m1", False)]


def test_live_set_falls_back_to_live_after_a_while():
    ls = LiveSet(["m1"], ready_fallback_s=1.0)
    counts(ls, 1, 0, now=0.0)
    assert ls.poll(0.9) == [] and ls.poll(1.0) == [("m1", True)]


# ---------------------------------------------------------------------------- schema
def test_parameter_schema():
    names = [p.name for p in PARAMETERS]
    assert len(names) == len(set(names))
    assert {"scenario", "mode", "detach_policy", "wait_for_modules", "start_timeout",
            "step_timeout", "duration", "realtime_factor"} <= set(names)
    for p in PARAMETERS:
        assert p.description.rstrip().endswith("]"), p.name     # unit in brackets
        if p.choices:
            assert check_choice(p, p.default) == ""
            assert "must be one of" in check_choice(p, "nonsense")
        if p.low is not None:
            assert isinstance(p.default, int | float) and p.low <= p.default <= p.high
    s = scen()
    runtime = {p.name: p for p in runtime_parameters(s)}
    sensors = {f"{key}.{m}" for key in SENSOR_FAULTS for m in ("m1", "m2", "m3")}
    assert set(runtime) == {"payload_mass", "fault.m1", "fault.m2", "fault.m3", *sensors}
    assert all(not p.read_only for p in runtime.values())
    assert (runtime["fault.m1"].low, runtime["fault.m1"].high) == (0.0, 1.0)


def test_bridge_core_imports_no_ros_package():
    code = ("import sys, mrr_sim_bridge.bridge_core; "
            f"print(sorted(m for m in sys.modules if m.split('.')[0] in {ROS_PACKAGES!r}))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def braked_interval_flags(max_gap: float, victim: str = "m3", at: float = 1.0,
                          s: scenario.Scenario | None = None, applied: bool = True
                          ) -> dict[str, list[float]]:
    """Section V in lockstep with the modules' cores; ``victim`` is braked for 0.3 s from
    ``at`` (lost: it gets no samples) and then answers again; the detections of every
    module."""
    return braked_run(max_gap, victim, at, s, applied=applied)[0]


def braked_run(max_gap: float, victim: str = "m3", at: float = 1.0,
               s: scenario.Scenario | None = None, *, length: float = 0.3,
               probation: int = 0, applied: bool = True,
               ) -> tuple[dict[str, list[float]], dict[str, JointModuleCore], BridgeCore]:
    """:func:`braked_interval_flags`, the modules' cores and the bridge's. ``length``: of the
    cut [s]; ``probation``: steps the victim, back, computes commands that do not reach the
    bridge (it stays on probation, its joint held); ``applied``: the cores get the command
    applied with each sample, as a module node does (the encoder's effort)."""
    s = s or scen(2.5, events=[])
    core = make_core(s)
    cores = {}
    for name, c in zip(s.names, runner.build_cores(s), strict=True):
        config = dataclasses.replace(c.config, input=dataclasses.replace(
            c.config.input, max_gap=max_gap))
        cores[name] = JointModuleCore(config, c.trajectory, c.control_period)
    back = None
    while (step := core.begin_step(now=0.0)) is not None:
        if abs(step.t - at) < 0.5e-3:
            lose(core, victim)
        if abs(step.t - at - length) < 0.5e-3:
            core.set_live(victim, True, now=0.0)
            back = step.k
        unheard = back is not None and step.k < back + probation
        for smp in step.samples:
            tau = cores[smp.name].step(step.t, smp.q, smp.qdot, smp.tau_s,
                                       smp.applied if applied else None).tau_c
            if not (unheard and smp.name == victim):
                core.offer_command(smp.name, step.key, [smp.name], [tau], now=0.0)
        core.finish_step()
    assert core.counters[victim].accepted < core.n_steps - 250      # it really was cut off
    # every flag: the residual detector's and the sensor signatures' (isolation)
    return ({name: sorted(set(c.detector.detections) | {t for t, _ in c.isolation.detections})
             for name, c in cores.items()}, cores, core)


@pytest.mark.parametrize(("victim", "at"), [("m1", 1.0), ("m3", 1.0), ("m3", 0.2),
                                           ("m3", 0.247), ("m1", 1.1), ("m1", 1.75),
                                           ("m2", 0.4), ("m2", 1.2)])
def test_braking_a_moving_joint_raises_no_fault_in_its_neighbours(victim, at):
    """The shipped Section V modules have friction brakes (actuator.brake_torque): a lost
    module's joint decelerates at a bounded torque, and the neighbours' detectors and sensor
    signatures stay quiet (a brake at 0.2 or 0.247 s was once read as a torque-sensor step
    of both neighbours; m1 braked at 1.1 or 1.75 s and m2 at 0.4 or 1.2 s made the distal
    modules' torque sensors and torque balance move together through the rotor coupling,
    at the brake or when the braked joint came to rest, and were read as a torque-sensor
    step until the step test required the jump to stand alone). With ideal locks
    (brake_torque 0) the one-step stop flags both."""
    flags = braked_interval_flags(0.1, victim, at=at, s=scen(at + 0.8, events=[]))
    assert all(flags[n] == [] for n in flags), flags
    if victim == "m3" and at == 1.0:
        raw = scenario.load_raw(SCENARIO)
        raw.update(duration=1.8, events=[])
        for m in raw["modules"]:
            m["actuator"]["brake_torque"] = 0.0
        ideal = braked_interval_flags(0.1, victim, at=1.0, s=scenario.from_dict(raw))
        assert ideal["m1"] != [] and ideal["m2"] != [], ideal


def test_a_braked_base_raises_no_fault_in_self_commissioned_neighbours():
    """Every module on ``threshold: auto``, commissioned, the base braked at 20 s: the distal
    modules' K_tau estimates read low by about their own bias (the rotor coupling of eq. 7
    changes), which their K_tau threshold, taken below their lowest commissioning estimate,
    allows for (below 1, it flagged m2 and m3 within 0.35 s)."""
    raw = scenario.load_raw(SCENARIO)
    raw.pop("thresholds_file")
    raw.update(duration=21.0, events=[])
    for m in raw["modules"]:
        m["detector"] = {"threshold": "auto"}
    flags, cores, _ = braked_run(0.1, "m1", at=20.0, s=scenario.from_dict(raw))
    assert all(not c.detector.commissioning for c in cores.values())
    assert cores["m3"].health.k_hat < 0.9 * cores["m1"].health.k_hat    # it did move
    assert all(flags[n] == [] for n in flags), flags


@pytest.mark.parametrize("applied", [True, False])
def test_a_module_braked_while_cut_off_raises_no_fault_when_it_answers_again(applied):
    """Whether its samples say what was applied (the bridge's encoder effort) or not (the
    gap in its samples' times is the evidence then)."""
    assert braked_interval_flags(max_gap=0.1, applied=applied)["m3"] == []
    if not applied:
        # the same run read as one long control period (the gap rule off) is a false fault
        assert braked_interval_flags(max_gap=3600.0, applied=False)["m3"] != []
    else:     # the samples' applied command alone tells the hand-over
        assert braked_interval_flags(max_gap=3600.0)["m3"] == []


def test_a_module_that_sees_its_joint_held_does_not_wind_up_through_a_long_probation():
    """The base module cut off at 0.773 s for 0.306 s; back, its first 34 commands do not
    reach the bridge, which keeps its joint braked meanwhile (probation; seen across network
    namespaces, test_netns_deployment). Blind to it, its start blend ran on against the
    braked joint: the first command applied at the release was 141 N m (24 N m when the
    blend started), and the jolt was flagged by m2 as a torque-sensor fault 5 ms later.
    Told by each sample that its command was not applied (the encoder's effort 0), it
    starts the hand-over again at each: no flag, no wound-up command."""
    s = scen(2.3, events=[])
    run = dict(victim="m1", at=0.773, length=0.306, s=s, probation=34)
    released = round((0.773 + 0.306) / s.control_period) + 34 + 1   # first applied step

    def applied_m1(bridge):          # m1's first applied command (0 before: braked)
        tau = np.asarray(bridge.history["tau_c"])[:, 0]
        assert tau[released - 1] == 0.0 != tau[released]
        return abs(tau[released])

    blind, _, bridge = braked_run(0.1, **run, applied=False)
    assert blind["m2"] != [] and applied_m1(bridge) > 100.0, blind
    flags, cores, bridge = braked_run(0.1, **run)
    assert all(flags[n] == [] for n in flags), flags
    assert not cores["m1"].held and bridge.locked["m1"] is False
    assert applied_m1(bridge) < 40.0


def test_response_times_are_measured_from_the_samples_to_the_accepted_command():
    core = make_core(live=("m1", "m2", "m3"))
    answers_ms = {"m1": 0.1, "m2": 0.4, "m3": 3.0}
    for k in range(10):
        begun = 10.0 * k
        step = core.begin_step(now=begun)
        for name, ms in answers_ms.items():
            core.offer_command(name, step.key, [name], [0.0], now=begun + ms * 1e-3)
        core.finish_step(now=begun + 5e-3)
    core.offer_command("m1", step.key, ["m1"], [0.0], now=99.0)   # not accepted: not counted
    s = core.summary(now=100.0)["response"]
    for name, ms in answers_ms.items():
        r = s[name]
        assert r["n"] == 10
        assert r["max_ms"] == pytest.approx(ms)
        # the histogram's resolution is 25 µs: the percentiles are the bin's upper edge
        assert ms <= r["p50_ms"] <= ms + 0.025 + 1e-9
        assert ms <= r["p99_9_ms"] <= ms + 0.025 + 1e-9


def test_a_module_on_probation_is_proven_by_an_answer_that_comes_between_steps():
    """Lockstep with every module lost runs on at once (nothing to await): the answers of a
    module back on probation then arrive between steps, or for a step already past. Such an
    answer proves it all the same (seen: a 600 s run where two modules, back after a stall,
    stayed on probation for good and every command was counted unexpected)."""
    core = make_core(live=("m1", "m2", "m3"))
    step = core.begin_step(now=0.0)
    answer(core, step)
    core.finish_step()
    for m in ("m1", "m2", "m3"):
        lose(core, m, now=1.0)
    core.set_live("m1", True, now=1.1)
    assert "m1" in core.probation
    first = core.begin_step(now=1.2)             # its samples go out to m1
    core.finish_step()                           # nobody awaited: the step ends at once
    for _ in range(5):
        core.begin_step(now=1.2)
        core.finish_step()
    assert core.phase is Phase.IDLE
    verdict = core.offer_command("m1", first.key, ["m1"], [0.0], now=1.3)
    assert verdict is Verdict.LATE, verdict     # not 'unexpected': it proves m1 is back
    step = core.begin_step(now=1.4)
    assert "m1" not in core.probation and core.awaiting == {"m1"}
    assert core.offer_command("m1", step.key, ["m1"], [0.0], now=1.5) is Verdict.ACCEPTED
