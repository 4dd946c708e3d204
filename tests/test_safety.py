"""The rig's safety functions acting (harness.safety): the heartbeat watchdog puts the plant in its safe state and
ends the run or waits for the heartbeats to return, the command-limit interlocks clamp or hold, and the e-stop keeps
every DUT command from the plant until it is released — on the supervisor alone and through whole lockstep runs,
where what reached the plant is read from the plant's input buffer step by step, independently of the counters."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest

from harness.plan.loader import PlanError, load_plan_data
from harness.robot import ROBOT_DIR, RobotError, load_robot
from harness.runner import Run, RunOptions
from harness.safety import CommandLimit, SafetySpec, SafetySupervisor, WatchdogTrip, parse_safety

MS = 1_000_000
NODE = {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static"}
MOTORS = ("u_cmd_1", "u_cmd_2", "u_cmd_3")


# --- the supervisor alone ---------------------------------------------------------------------------------------

def supervisor(limits=(), cycles=0, on_watchdog="end", inputs=None, safe=((0, -1.0),)):
    inputs = [0.0, 0.0] if inputs is None else inputs
    spec = SafetySpec(cycles, tuple(limit for limit, _ in limits))
    return SafetySupervisor(spec, list(limits), inputs, lambda: list(safe), MS, watchdog=cycles > 0,
                            on_watchdog=on_watchdog), inputs


def test_a_command_outside_its_range_or_rate_is_clamped_and_counted():
    guard, inputs = supervisor([(CommandLimit("a", -1.0, 1.0, 500.0), 0)])     # 0.5 per 1 ms step
    applied = []
    for n, command in enumerate([0.3, 2.0, 2.0, 2.0, -3.0, math.nan]):
        inputs[0] = command
        guard.step(n * MS, estop=False)
        applied.append(inputs[0])
    assert applied[:5] == pytest.approx([0.3, 0.8, 1.0, 1.0, 0.5])
    assert applied[5] == applied[4]                                   # not available: the plant keeps its command
    assert guard.counts.limit_violations == 5 and guard.counts.interlock_trips == 0   # 2.0 three times, -3, NaN


def test_a_limit_whose_action_is_the_safe_state_holds_the_plant_for_the_rest_of_the_run():
    guard, inputs = supervisor([(CommandLimit("a", maximum=1.0, action="safe_state"), 0)], safe=((0, 0.25), (1, 9.0)))
    for n, command in enumerate([0.5, 1.5, 0.5, 0.7]):
        inputs[0] = command
        guard.step(n * MS, estop=False)
    assert inputs == [0.25, 9.0] and guard.in_safe_state
    assert guard.counts.interlock_trips == 1 and guard.counts.limit_violations == 1


def test_the_watchdog_trips_after_its_cycles_without_a_fresh_heartbeat_and_rearms_on_the_next():
    guard, inputs = supervisor(cycles=3, on_watchdog="continue")
    held = []
    for n in range(12):
        if n < 4 or n >= 9:
            guard.heartbeat()
        inputs[0] = float(n)                 # the DUT keeps commanding
        guard.step(n * MS, estop=False)
        held.append(inputs[0])
    # last fresh heartbeat at step 3: steps 4, 5 wait, step 6 is 3 cycles on
    assert held == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, -1.0, -1.0, -1.0, 9.0, 10.0, 11.0]
    assert guard.counts.watchdog_trips == 1


def test_a_watchdog_that_ends_the_run_raises_naming_the_time():
    guard, _ = supervisor(cycles=2)
    guard.step(0, estop=False)
    guard.step(MS, estop=False)
    with pytest.raises(WatchdogTrip, match=r"t = 0\.002 s"):
        guard.step(2 * MS, estop=False)


def test_the_estop_holds_what_the_plant_had_and_counts_the_commands_it_blocked():
    guard, inputs = supervisor(safe=((0, 0.5),))
    out = []
    for n, (command, stopped) in enumerate([(0.1, False), (0.2, True), (0.3, True), (0.5, True), (0.6, False)]):
        inputs[0] = command
        guard.step(n * MS, estop=stopped)
        out.append(inputs[0])
    assert out == [0.1, 0.5, 0.5, 0.5, 0.6]
    assert guard.counts.estops == 1 and guard.counts.commands_blocked == 2     # 0.2 and 0.3; 0.5 equals the hold


@pytest.mark.parametrize("table, key", [
    ({"limits": {"u": {"min": 1.0, "max": 0.5}}}, "safety.limits.u.max"),
    ({"limits": {"u": {"rate": -1.0}}}, "safety.limits.u.rate"),
    ({"limits": {"u": {"max": 1.0, "action": "ignore"}}}, "safety.limits.u.action"),
    ({"limits": {"u": {}}}, "safety.limits.u"),
    ({"limits": {"u": {"max": "big"}}}, "safety.limits.u.max"),
    ({"watchdog_cycles": -1}, "safety.watchdog_cycles"),
    ({"watchdog": 3}, "safety.watchdog"),
])
def test_a_bad_safety_table_is_refused_naming_its_key(table, key):
    def fail(where, why):
        raise RobotError(f"robot.toml: {where}: {why}")

    with pytest.raises(RobotError, match="^" + re.escape(f"robot.toml: {key}: ")):
        parse_safety(table, fail)


def test_the_tendrils_description_guards_its_motors():
    spec = load_robot(ROBOT_DIR / "tendril.toml").safety
    assert spec.watchdog_cycles == 5 and {limit.signal for limit in spec.limits} == set(MOTORS)


# --- through lockstep runs --------------------------------------------------------------------------------------

class Inputs:
    """Records the plant's inputs as the plant stepped with them, and the watchdog's view, each step."""

    def __init__(self):
        self.rows, self.names = [], []

    def stepped(self, run, n, t_ns):
        self.names = run.binding.input_names
        self.rows.append(list(run.binding.inputs))

    def motors(self) -> np.ndarray:
        return np.asarray(self.rows)[:, [self.names.index(name) for name in MOTORS]]


def run(extra: dict, goal: dict, duration: float = 1.0):
    data = {"plan": {"name": "safety", "plant": "tendril", "duration": duration, "seed": 4}, "operator": goal,
            "dut": NODE, **extra}
    inputs = Inputs()
    record = Run(load_plan_data(data, "inline.toml"), RunOptions(), observers=(inputs,)).execute()
    assert record.verdict_error is None
    return record, inputs


CIRCLE = {"goal": "circumnutation", "bend": 0.5, "period": 1.0}      # commands that change every step


def test_lost_heartbeats_trip_the_watchdog_and_the_plant_holds_until_they_return():
    silence = {"fault": [{"message": "Heartbeat", "kind": "silence", "start": 0.4, "end": 0.6}],
               "safety": {"on_watchdog": "continue"}}
    record, inputs = run(silence, CIRCLE)
    motors = inputs.motors()
    assert record.safety["safety.watchdog_trips"] == 1
    # the last heartbeat before the silence (DUT step 399) reaches the rig in step 400; 5 cycles on it trips
    still = np.flatnonzero(np.all(np.diff(motors[300:], axis=0) == 0, axis=1)) + 301
    assert still[0] == 406                                        # inputs of step 405 on equal those of 406
    assert np.all(motors[406:600] == motors[406])                 # held while the DUT goes on commanding a circle
    assert np.all(np.any(np.diff(motors[602:], axis=0) != 0, axis=1))   # back under the DUT once heartbeats return


def test_a_watchdog_trip_ends_the_run_when_the_plan_says_so_and_the_run_is_judged():
    silence = {"fault": [{"message": "Heartbeat", "kind": "silence", "start": 0.4}],
               "expect": [{"metric": "safety.watchdog_trips", "op": "==", "value": 1, "id": "REQ-SAF-WD"}]}
    record, inputs = run(silence, CIRCLE)
    assert record.ended.startswith("the heartbeat watchdog tripped at t = 0.40") and 404 <= record.step_count <= 406
    from harness.result import build_result

    result = build_result(load_plan_data({"plan": {"name": "safety", "plant": "tendril", "duration": 1.0, "seed": 4},
                                          "operator": CIRCLE, "dut": NODE, **silence}, "inline.toml"),
                          RunOptions(), record)
    assert result.verdict == "pass" and result.reason.startswith("ended early: the heartbeat watchdog")


def test_a_goal_step_faster_than_the_motors_is_clamped_to_their_rate():
    record, inputs = run({}, {"goal": "hold", "theta": [1.0, 0.0], "at": 0.3}, duration=0.5)
    motors = inputs.motors()
    assert record.safety["safety.limit_violations"] >= 1
    assert np.abs(np.diff(motors, axis=0)).max() <= 4.0 * 1e-3 + 1e-12     # 4 m/s over 1 ms
    assert motors[-1, 0] > 0.01                                            # and it still got there


def test_a_limit_with_the_safe_state_action_holds_the_plant(tmp_path, monkeypatch):
    description = (ROBOT_DIR / "tendril.toml").read_text().replace('action = "clamp"', 'action = "safe_state"')
    description = description.replace('"../', f'"{ROBOT_DIR.parent}/')      # its mapping and sensors, from here
    (tmp_path / "tendril.toml").write_text(description)
    monkeypatch.setenv("HARNESS_ROBOT_PATH", str(tmp_path))
    record, inputs = run({}, {"goal": "hold", "theta": [1.0, 0.0], "at": 0.3}, duration=0.5)
    motors = inputs.motors()
    assert record.safety["safety.interlock_trips"] == 1
    assert np.all(motors[301:] == motors[301]) and abs(motors[-1, 0]) < 0.004   # held near where the motors were


def test_the_plans_estop_keeps_every_command_from_the_plant_until_it_is_released():
    record, inputs = run({"safety": {"estop": [{"at": 0.4, "release": 0.7}]}}, CIRCLE)
    motors = inputs.motors()
    assert record.safety["safety.estops"] == 1 and record.safety["safety.commands_blocked"] > 0
    assert np.all(motors[400:700] == motors[400])
    assert np.any(motors[700:] != motors[400])


def test_plan_errors_name_the_safety_key():
    base = {"plan": {"name": "x", "plant": "tendril", "duration": 1.0}, "dut": NODE}
    with pytest.raises(PlanError, match=r"safety: estop\[1\] \(at 0\.4\) starts before"):
        load_plan_data({**base, "safety": {"estop": [{"at": 0.2, "release": 0.5}, {"at": 0.4}]}}, "p.toml")
    with pytest.raises(PlanError, match=r"safety\.on_watchdog"):
        load_plan_data({**base, "safety": {"on_watchdog": "panic"}}, "p.toml")
    with pytest.raises(PlanError, match=r"expect\[0\]\.metric: 'timing\.lateness_p99'.*real-time plan"):
        load_plan_data({**base, "expect": [{"metric": "timing.lateness_p99", "op": "<", "value": 1e-3}]}, "p.toml")


def test_a_run_the_watchdog_ended_fails_when_its_plan_does_not_expect_the_trip():
    from harness.result import build_result

    data = {"plan": {"name": "safety", "plant": "tendril", "duration": 1.0, "seed": 4}, "operator": CIRCLE,
            "dut": NODE, "fault": [{"message": "Heartbeat", "kind": "silence", "start": 0.4}],
            "expect": [{"metric": "mo.false_alarms", "op": "==", "value": 0}]}
    loaded = load_plan_data(data, "inline.toml")
    result = build_result(loaded, RunOptions(), Run(loaded, RunOptions()).execute())
    assert result.verdict == "fail" and "the plan expects no watchdog trip" in result.reason


def test_without_a_watchdog_a_plan_cannot_expect_its_trips(tmp_path, monkeypatch):
    description = (ROBOT_DIR / "tendril.toml").read_text().replace("watchdog_cycles = 5", "watchdog_cycles = 0")
    (tmp_path / "tendril.toml").write_text(description.replace('"../', f'"{ROBOT_DIR.parent}/'))
    monkeypatch.setenv("HARNESS_ROBOT_PATH", str(tmp_path))
    with pytest.raises(PlanError, match=r"expect\[0\]\.metric: no producer computes 'safety\.watchdog_trips'"):
        load_plan_data({"plan": {"name": "x", "plant": "tendril", "duration": 1.0}, "dut": NODE,
                        "expect": [{"metric": "safety.watchdog_trips", "op": "==", "value": 0}]}, "p.toml")


class Operator:
    """Presses the operator's e-stop at step 400 and releases it at step 700, as `harness estop PID` does: a
    signal to the running process."""

    def stepped(self, run, n, t_ns):
        import os
        import signal

        if n in (399, 699):
            os.kill(os.getpid(), signal.SIGUSR1 if n == 399 else signal.SIGUSR2)


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_the_operators_own_estop_holds_the_plant_from_press_to_release(mode):
    data = {"plan": {"name": "operator-estop", "plant": "tendril", "duration": 1.0, "seed": 4, "mode": mode},
            "operator": CIRCLE, "dut": NODE}
    inputs = Inputs()
    record = Run(load_plan_data(data, "inline.toml"), RunOptions(), observers=(inputs, Operator())).execute()
    motors = inputs.motors()
    assert record.safety["safety.estops"] == 1 and record.safety["safety.safe_state_time"] == pytest.approx(0.3)
    assert np.all(motors[400:700] == motors[400]) and np.any(motors[700:] != motors[400])


def test_a_dut_that_stops_commanding_on_the_estop_is_not_timed_out_and_a_latched_stop_is_counted_apart():
    """The arm's node stops commanding on the e-stop, as the contract asks, and keeps its safe stop latched after the
    release: no command timeout either way; the release it did not come back from is counted."""
    data = {"plan": {"name": "arm-estop", "plant": "arm", "duration": 1.5, "seed": 4},
            "plant": {"params": {"q_start_1": -0.6228265854120032, "q_start_4": 2.1436229122069}},
            "operator": {"goal": "hold", "q": [-0.6228265854120032, 0.0, 0.0, 2.1436229122069]},
            "safety": {"estop": [{"at": 0.5, "release": 1.0}]},
            "dut": {"node": "contact.arm:ArmNode", "preset": "paper2"}}
    record = Run(load_plan_data(data, "inline.toml"), RunOptions()).execute()
    assert record.verdict_error is None
    assert record.safety["safety.command_timeouts"] == 0 and record.safety["safety.silent_after_estop"] == 1
    assert record.safety["safety.estops"] == 1
