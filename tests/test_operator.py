"""The operator node from the contract's goal table: a goal sent once with its parameters, the e-stop at its DBC
cycle and on the estop goal, tap mode beside a motion goal, and a streamed goal's setpoints interpolated at its
message's cycle — checked by decoding the frames with cantools, independently of the rig's codecs."""
from __future__ import annotations

import pytest

from buscontract.contract import load_database
from harness.bus.network import LockstepNetwork
from harness.operator import OperatorNode
from harness.plan.schema import OperatorSection

DB = load_database("tendril")


def frames(goal: OperatorSection, until_s: float) -> list[tuple[float, str, dict]]:
    network = LockstepNetwork()
    node = OperatorNode(network.attach("operator"), "tendril", goal)
    probe = network.attach("probe")
    out = []
    for n in range(round(until_s * 1000)):
        node.step(n * 1_000_000)
        network.advance((n + 1) * 1_000_000)
        for message in probe.drain():
            decoded = DB.decode_message(message.arbitration_id, bytes(message.data), decode_choices=False)
            out.append((n / 1000, DB.get_message_by_frame_id(message.arbitration_id).name, decoded))
    return out


def test_a_hold_goal_goes_out_once_after_the_enable_and_the_estop_cycles():
    sent = frames(OperatorSection(goal="hold", theta=[0.3, -0.2]), 0.25)
    names = [name for _, name, _ in sent]
    assert names.count("GoalEnable") == 1 and names.count("GoalHold") == 1
    (hold,) = [values for _, name, values in sent if name == "GoalHold"]
    assert hold["HoldThetaX"] == pytest.approx(0.3, abs=1e-5) and hold["HoldThetaY"] == pytest.approx(-0.2, abs=1e-5)
    assert [t for t, name, _ in sent if name == "EStop"] == [0.0, 0.1, 0.2]      # GenMsgCycleTime 100 ms


def test_the_estop_goal_stops_at_its_time_and_stays_stopped():
    sent = frames(OperatorSection(goal="estop", at=0.15), 0.35)
    states = [(t, values["EStopActive"]) for t, name, values in sent if name == "EStop"]
    assert states[:2] == [(0.0, 0), (0.1, 0)] and all(active == 1 for t, active in states if t >= 0.15)
    assert any(t == 0.15 for t, _ in states)                                      # at once, not at the next cycle


def test_tap_mode_beside_circumnutation_sends_both_goals_with_their_defaults():
    sent = frames(OperatorSection(goal="circumnutation", bend=0.9, period=4.0, direction="clockwise",
                                  tap={"depth": 0.1, "period": 0.5}), 0.01)
    values = {name: v for _, name, v in sent}
    assert values["GoalCircumnutation"]["CircumnutationDirection"] == 1
    assert values["GoalTap"] == pytest.approx({"TapOn": 1, "TapDepth": 0.1, "TapPeriod": 0.5, "TapCount": 0})


def test_trajectory_setpoints_stream_at_the_message_cycle_interpolated():
    sent = frames(OperatorSection(goal="trajectory", setpoints=[[0.0, 0.0, 0.0], [0.1, 0.5, -0.5]]), 0.12)
    stream = [(t, v) for t, name, v in sent if name == "GoalTrajectory"]
    assert [t for t, _ in stream] == pytest.approx([0.01 * k for k in range(12)])   # steps 0 .. 0.119 s
    for t, v in stream:
        expected = min(t, 0.1) / 0.1 * 0.5
        assert v["TrajectoryThetaX"] == pytest.approx(expected, abs=1e-5)
        assert v["TrajectoryThetaY"] == pytest.approx(-expected, abs=1e-5)
    assert [v["TrajectoryCounter"] for _, v in stream] == list(range(12))
