"""The surface follower (contact/arm_surface.py) on its own: the path it plans for the links, read back through
the forward kinematics (finite differences of the point, not its Jacobian), and its force loop closed on a
quasi-static surface whose force is the depth of the planned point over the arm's and the object's compliance in
series."""
from __future__ import annotations

import math

import numpy as np
import pytest

from contact.arm_model import FOREARM, ArmKinematics
from contact.arm_surface import SurfaceFollower, SurfaceGoal, SurfaceSettings
from contact.presets import load_preset

PRESET = load_preset("arm", "paper2")
KINEMATICS = ArmKinematics(PRESET.model)
CONTROL = PRESET.control
START = (-0.2, -0.2, 0.1, 1.3)              # the forearm's end lowest, the arm far from its singular poses
T = 1e-3
UP = np.array([-1.0, 0.0, 0.0])             # x0 points down


def follower(force=2.0, speed=0.02, direction=(0.0, 0.6, 0.8), start=START) -> SurfaceFollower:
    settings = SurfaceSettings(CONTROL.surface_approach_speed, CONTROL.surface_force_time,
                               CONTROL.surface_search_distance)
    return SurfaceFollower(KINEMATICS, PRESET.model.K_J, CONTROL.stiffness, settings,
                           SurfaceGoal(force, speed, direction), start, T, CONTROL.max_acceleration)


def point(surface: SurfaceFollower) -> np.ndarray:
    return KINEMATICS.point(surface.q, FOREARM, surface.point)


def compliance_along(q, local, normal) -> float:
    """n·J diag(1/K_J + 1/K_P) Jᵀ·n [m/N]: each joint's spring in series with its motor's PD."""
    jacobian = KINEMATICS.point_jacobian(q, FOREARM, local)
    joints = 1.0 / np.asarray(PRESET.model.K_J) + 1.0 / np.asarray(CONTROL.stiffness)
    return float(normal @ jacobian @ np.diag(joints) @ jacobian.T @ normal)


def test_the_approach_goes_down_at_its_speed_after_a_ramp_within_the_acceleration_limit():
    surface = follower()
    accelerations, positions = [], [point(surface)]
    for _ in range(800):
        surface.step(None, touching=False)
        accelerations.append(np.abs(surface.acceleration).max())
        positions.append(point(surface))
    assert surface.phase == "approach"
    assert max(accelerations) <= 1.02 * CONTROL.max_acceleration
    velocity = (positions[-1] - positions[-2]) / T
    assert velocity == pytest.approx(-CONTROL.surface_approach_speed * UP, abs=2e-5)
    assert np.allclose(surface.normal, UP)


def surface_force(surface: SurfaceFollower, height: float, object_compliance: float, normal=UP,
                  friction: float = 0.0) -> np.ndarray:
    """The force on the arm from a flat surface at normal·p = height: the planned point's depth over the arm's
    and the object's compliance in series, plus friction against the tangential motion."""
    depth = height - float(normal @ point(surface))
    if depth <= 0.0:
        return np.zeros(3)
    normal_force = depth / (compliance_along(surface.q, surface.point, normal) + object_compliance)
    force = normal_force * normal
    rate = KINEMATICS.point_jacobian(surface.q, FOREARM, surface.point) @ surface.rate
    slip = rate - (rate @ normal) * normal
    if friction and np.linalg.norm(slip) > 1e-6:
        force = force - friction * normal_force * slip / np.linalg.norm(slip)
    return force


def run_on_surface(surface: SurfaceFollower, seconds: float, gap: float = 0.002, object_compliance=1.0 / 8563,
                   normal=UP, friction: float = 0.0):
    height = float(normal @ point(surface)) - gap
    forces, points = [], []
    for _ in range(round(seconds / T)):
        force = surface_force(surface, height, object_compliance, normal, friction)
        normal_force = float(force @ normal)
        surface.step(force if normal_force > 0.0 else None, touching=normal_force > 0.05)
        forces.append(normal_force)
        points.append(point(surface))
    return np.array(forces), np.array(points)


@pytest.mark.parametrize("setpoint, object_stiffness", [(2.0, 8563.0), (4.0, 8563.0), (1.0, 1326.0)])
def test_the_force_loop_settles_on_the_setpoint_at_its_time_constant(setpoint, object_stiffness):
    """First order: after the touch, F_n − F_set decays as exp(−t/τ) with τ = τ_f (1 + C_object/C_arm)."""
    surface = follower(force=setpoint, speed=0.0)
    forces, _ = run_on_surface(surface, 3.0, object_compliance=1.0 / object_stiffness)
    touch = int(np.argmax(forces > 0.0))
    arm = compliance_along(surface.q, surface.point, UP)
    tau = CONTROL.surface_force_time * (1.0 + (1.0 / object_stiffness) / arm)
    # the loop's speed is capped at the approach's: the whole depth at that speed, then five time constants
    capped = setpoint * (arm + 1.0 / object_stiffness) / CONTROL.surface_approach_speed
    settled = touch + round((capped + 5.0 * tau) / T)
    assert settled < len(forces)
    assert np.abs(forces[settled:] - setpoint).max() < 0.02 * setpoint
    assert forces.max() < 1.05 * setpoint                     # no overshoot from a first-order loop


def test_it_slides_along_the_goals_direction_projected_on_the_surface():
    direction = np.array([0.3, 0.4, -0.8])                    # with a part along the normal, which is dropped
    surface = follower(force=2.0, speed=0.02, direction=tuple(direction))
    forces, points = run_on_surface(surface, 5.0)
    assert surface.phase == "slide"
    along = direction - (direction @ UP) * UP
    along /= np.linalg.norm(along)
    velocity = (points[-1] - points[-101]) / (100 * T)
    assert velocity == pytest.approx(0.02 * along, abs=2e-4)
    assert np.abs(forces[-1000:] - 2.0).max() < 0.05


def test_it_learns_a_tilted_surfaces_normal_from_the_force_despite_friction():
    tilt = math.radians(10.0)
    normal = np.array([-math.cos(tilt), math.sin(tilt), 0.0])
    surface = follower(force=3.0, speed=0.02, direction=(0.0, 0.0, 1.0))
    forces, points = run_on_surface(surface, 5.0, normal=normal, friction=0.3)
    assert math.degrees(math.acos(min(1.0, float(surface.normal @ normal)))) < 1.0
    assert np.abs(forces[-1000:] - 3.0).max() < 0.1 * 3.0
    drift = np.abs((points[-1000:] - points[-1000]) @ normal).max()       # sliding on the surface, not into it
    assert drift < 2e-4


def test_a_wild_force_estimate_moves_the_point_no_faster_than_the_approach():
    surface = follower()
    surface.step(None, touching=True)
    before = point(surface)
    surface.step(1e6 * UP, touching=True)
    assert np.linalg.norm(point(surface) - before) / T <= 1.01 * CONTROL.surface_approach_speed


@pytest.mark.parametrize("goal, message", [((0.0, 0.02, (0, 0, 1)), "force"), ((float("nan"), 0.02, (0, 0, 1)), "force"),
                                           ((2.0, -0.1, (0, 0, 1)), "speed"), ((2.0, 0.02, (0, 0, 0)), "direction")])
def test_a_goal_out_of_range_is_refused_by_name(goal, message):
    with pytest.raises(ValueError, match=message):
        SurfaceGoal(*goal)


def test_a_surface_never_found_ends_in_lost_with_the_links_held():
    surface = follower()
    search = CONTROL.surface_search_distance
    start = point(surface)
    for _ in range(round(1.5 * search / CONTROL.surface_approach_speed / T)):
        surface.step(None, touching=False)
        assert np.abs(surface.acceleration).max() <= 1.02 * CONTROL.max_acceleration     # it stops smoothly
    assert surface.phase == "lost"
    went = float((start - point(surface)) @ UP)
    assert search < went < search + 0.005          # and the ramp down adds half its length at the approach speed
    held = surface.q.copy()
    surface.step(None, touching=True)
    assert np.array_equal(surface.q, held) and not surface.rate.any()


def test_a_table_that_ends_under_the_slide_is_lost_not_chased():
    """The force falls to nothing past the table's edge: the loop goes down after it, at most the search distance."""
    surface = follower(force=2.0, speed=0.02, direction=(0.0, 1.0, 0.0))
    height = float(UP @ point(surface)) - 0.002
    edge = point(surface)[1] + 0.01                    # 1 cm along the slide
    for _ in range(round(10.0 / T)):
        on_table = point(surface)[1] < edge
        force = surface_force(surface, height, 1.0 / 8563) if on_table else np.zeros(3)
        normal_force = float(force @ UP)
        touched = surface.phase != "approach"          # from the touch on, the node estimates a force every sample
        surface.step(force if touched or normal_force > 0.0 else None, touching=normal_force > 0.05)
        if surface.phase == "lost":
            break
    assert surface.phase == "lost"
    # below the table: the search from the touch, the 2 mm pressed in, and the ramp down of the slide's speed
    assert height - float(UP @ point(surface)) < CONTROL.surface_search_distance + 0.01


def test_a_direction_along_the_normal_presses_in_place():
    surface = follower(force=2.0, speed=0.02, direction=(1.0, 0.008, 0.0))    # down, the DBC's least step aside
    forces, points = run_on_surface(surface, 4.0)
    assert surface.phase == "slide"
    assert np.linalg.norm(points[-1] - points[-1001]) < 1e-4
    assert abs(forces[-1] - 2.0) < 0.02


def test_a_new_goal_while_sliding_keeps_the_learnt_normal_and_ramps_to_its_speed():
    tilt = math.radians(6.0)
    normal = np.array([-math.cos(tilt), 0.0, math.sin(tilt)])
    surface = follower(force=2.0, speed=0.02, direction=(0.0, 1.0, 0.0))
    run_on_surface(surface, 4.0, normal=normal)
    learnt = surface.normal.copy()
    surface.retarget(SurfaceGoal(3.0, 0.03, (0.0, -1.0, 0.0)))
    assert np.array_equal(surface.normal, learnt) and surface.phase == "press"
    height = float(normal @ point(surface))
    for _ in range(3000):
        force = surface_force(surface, height, 1.0 / 8563, normal)
        surface.step(force, touching=True)
    assert surface.phase == "slide" and abs(surface.normal_force - 3.0) < 0.1


def test_a_wild_lateral_force_while_sliding_moves_the_point_no_faster_than_goal_and_approach():
    surface = follower(force=2.0, speed=0.02, direction=(0.0, 1.0, 0.0))
    run_on_surface(surface, 3.0)
    assert surface.phase == "slide"
    end = (0.0, -PRESET.model.fore_length, 0.0)      # the end's centre: the facing point turns with n̂
    before = KINEMATICS.point(surface.q, FOREARM, end)
    surface.step(np.array([3e5, 1e6, -1e6]), touching=True)
    speed = np.linalg.norm(KINEMATICS.point(surface.q, FOREARM, end) - before) / T
    assert speed <= 1.01 * math.hypot(0.02, CONTROL.surface_approach_speed)
