"""The arm node's controller (contact/arm_control.py) between goals: a contact stops the goal and holds it there,
and whatever goal comes next (a move, a hold, a surface to follow) starts from where the links are meant to be,
the stopped goal plus the admittance's yield, never from where the stopped move would have got to by then."""
from __future__ import annotations

import math

import numpy as np
import pytest

from contact.arm_control import ArmController, JointGoal
from contact.arm_surface import SurfaceGoal
from contact.presets import load_preset

PRESET = load_preset("arm", "paper2")
START = (-0.2, -0.2, 0.1, 1.0)
T = 1e-3


def controller() -> ArmController:
    return ArmController(PRESET.model, PRESET.control, T, START)


def pushed(arm: ArmController, seconds: float, torque=(0.0, 0.0, 0.0, 0.2)) -> None:
    """Run the controller's admittance under a constant external torque (the commands are not needed here)."""
    for k in range(round(seconds / T)):
        arm.command(k * T, START, (0.0,) * 4, (0.0,) * 4, torque)


@pytest.mark.parametrize("next_goal", ["move_to", "hold", "surface_follow"])
def test_after_a_contact_the_next_goal_starts_where_the_links_were_held(next_goal):
    arm = controller()
    arm.goal.move_to((-0.2, -0.2, 0.1, 1.5), 2.0, 0.0)
    arm.contact(0.5)
    frozen, _ = arm.goal.at(0.5)
    assert arm.goal.at(1.5)[0].tolist() == frozen.tolist()         # the move does not go on underneath
    arm.comply(dangerous=False)
    pushed(arm, 1.0)
    offset = list(arm.admittance.offset)
    assert offset[3] > 0.005                                      # it yielded to the push
    expected = [q + o for q, o in zip(frozen, offset)]
    if next_goal == "surface_follow":
        follower = arm.follow(SurfaceGoal(2.0, 0.02, (0.0, 1.0, 0.0)), 1.5)
        assert follower.q.tolist() == pytest.approx(expected, abs=1e-12)
        return
    arm.free(1.5)
    if next_goal == "move_to":
        arm.goal.move_to((0.0, 0.0, 0.0, 0.5), 3.0, 1.5)
    assert arm.goal.at(1.5)[0].tolist() == pytest.approx(expected, abs=1e-12)


def test_a_second_surface_goal_goes_to_the_running_follower():
    arm = controller()
    first = arm.follow(SurfaceGoal(2.0, 0.02, (0.0, 1.0, 0.0)), 0.0)
    second = arm.follow(SurfaceGoal(3.0, 0.01, (0.0, 0.0, 1.0)), 0.5)
    assert second is first and first.goal.force == 3.0


def test_a_move_reaches_its_target_at_its_duration_with_its_cruise_speed():
    """a t_b (T − t_b) = D: the cruise is D / (T − t_b), t_b = cruise / a on average."""
    goal = JointGoal((0.0,) * 4, PRESET.control.max_speed, PRESET.control.max_acceleration)
    speed, acceleration = 0.1, PRESET.control.max_acceleration
    distance = 0.35
    duration = distance / speed + speed / acceleration
    goal.move_to((0.0, 0.0, 0.0, distance), duration, 0.0)
    assert goal.at(0.5 * duration)[1][3] == pytest.approx(speed, rel=1e-9)
    assert goal.at(duration)[0][3] == distance and goal.reached(duration)
    samples = np.arange(0.0, duration, T)
    travelled = np.array([goal.at(t)[0][3] for t in samples])
    assert np.all(np.diff(travelled) >= 0.0)
    assert max(abs(goal.acceleration(t)[3]) for t in samples) <= 0.5 * math.pi * acceleration * 1.0001
