"""The arm's plans through the rig (test_plans/arm/). The braked press runs with no DUT: the plant side's safe state
holds the arm on its brakes, a wooden ball presses the forearm, and the traces carry the truth and the sensors. It
is checked against physics independent of the FMU: the Lagrangian model of tests/arm_oracle.py for every sample,
Hunt–Crossley for the force, the torque sensors' error bound, and paper 2's eq. 7 centroid on the measured skin."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arm_oracle as oracle  # noqa: E402
from harness.plan.loader import load_plan  # noqa: E402
from harness.runner import RunOptions, execute_plan  # noqa: E402
from harness.truth import truth_episodes  # noqa: E402

PLANS = Path(__file__).resolve().parents[1] / "test_plans" / "arm"
JOINTS = (1, 2, 3, 4)
FORE = 3                               # the forearm's frame (frame 4) in the oracle
WOOD, BALL_RADIUS, LINK_RADIUS = 8563.0, 0.1, 0.03
HOLD = slice(1600, 2500)               # rows of the held press (t = 1.6-2.5 s), after the ball stopped at 1.2 s
# fixtures/sensors/arm.toml's torque sensors (paper 2): full scale, LSB, 2.5 % FS non-linearity, noise of half an LSB
FULL_SCALE = (12.5, 10.5, 4.5, 4.5)
LSB = (10.77e-3, 9.02e-3, 4.31e-3, 4.31e-3)
# MODELS.md §4c's skin: 6 columns around (21.5 mm arcs), 10 rows along (22 mm from y0 = 0.05 m); taxel n - 1 =
# 10 column + row
PITCH_AROUND, PITCH_ALONG, FIRST_ALONG = 0.0215, 0.022, 0.05


@pytest.fixture(scope="module")
def pressed(built_fmus):
    loaded = load_plan(PLANS / "braked-press.toml")
    record = execute_plan(loaded, RunOptions())
    return loaded, record


def column(record, name: str) -> np.ndarray:
    return np.asarray(record.traces[name])


def test_with_no_dut_the_safe_state_holds_the_arm_on_its_brakes(pressed):
    """The plan starts with the brakes released (the FMU's default); 3 command cycles without a command, the safe
    state engages them (and cuts the motor torques), and from then on no motor moves."""
    loaded, record = pressed
    assert record.safety["safety.command_timeouts"] == 1
    engaged = 3                                   # the row (ms) the safe state's inputs first act from
    for i in (1, 4):                              # the joints gravity loads in this pose droop until then
        theta = column(record, f"truth.theta_{i}")
        assert theta[engaged] != theta[0]
    for i in JOINTS:
        theta = column(record, f"truth.theta_{i}")
        assert np.all(theta[engaged:] == theta[engaged])
        assert np.all(column(record, f"truth.dtheta_{i}")[engaged + 1:] == 0.0)
    deflection = column(record, "truth.q_4")[HOLD].mean() - column(record, "truth.q_4")[0]
    assert -0.02 < deflection < -0.005            # the forearm gives way on its joint spring, not on its motor


def test_the_press_is_one_contact_episode_of_the_ball_on_the_forearm(pressed):
    loaded, record = pressed
    episodes = truth_episodes(record.traces, loaded.plan.plan.step, loaded.interface)
    assert len(episodes) == 1
    (episode,) = episodes
    # touches at 1.0 s; withdrawn from 2.5 s, the ball soon outruns the forearm's 3 mm spring-back
    assert 0.99 < episode.onset < 1.02 and 2.5 < episode.end < 2.8
    assert np.all(column(record, "truth.site_1_contact") == 0.0)              # the upper arm is never touched


def test_every_sample_obeys_the_lagrangian_dynamics_with_the_contact_force(pressed):
    """M q̈ + C q̇ + g = τ_J + J_cᵀF at each step end, with F and its point from the trace (the inverse-dynamics
    check of test_arm_physics.py, here on what the rig recorded)."""
    _, record = pressed
    M, C, g = oracle.dynamics()[:3]
    q, dq, ddq, tau = ([column(record, f"truth.{name}_{i}") for i in JOINTS] for name in ("q", "dq", "ddq", "tau_J"))
    q, dq, ddq, tau = (np.column_stack(x) for x in (q, dq, ddq, tau))
    force = np.column_stack([column(record, f"truth.site_2_force_{a}") for a in "xyz"])
    point = np.column_stack([column(record, f"truth.site_2_point_{a}") for a in "xyz"])
    worst = 0.0
    for n in range(900, 3600, 7):                 # before, through and after the press
        external = np.zeros(4)
        if column(record, "truth.site_2_contact")[n]:
            frame = np.array(oracle._frame_functions()[FORE](list(q[n])), dtype=float)
            local = frame[:3, :3].T @ (point[n] - frame[:3, 3])
            external = oracle.point_jacobian(q[n], FORE, local).T @ force[n]
        residual = np.array(M(list(q[n]))) @ ddq[n] + C(list(q[n]), list(dq[n])).ravel() \
            + g(list(q[n])).ravel() - tau[n] - external
        worst = max(worst, float(np.abs(residual).max()))
    assert worst < 1e-6


def test_the_held_press_is_the_woods_hunt_crossley_force(pressed):
    loaded, record = pressed
    centre = np.array(loaded.plan.obstacle[0].path[3][1:])                  # where the ball rests
    forces, depths = [], []
    for n in range(HOLD.start, HOLD.stop, 10):
        q = [column(record, f"truth.q_{i}")[n] for i in JOINTS]
        elbow, end = oracle.point(q, FORE, [0, 0, 0]), oracle.point(q, FORE, [0, -0.30, 0])
        along = np.clip(np.dot(centre - elbow, end - elbow) / np.dot(end - elbow, end - elbow), 0.0, 1.0)
        depths.append(BALL_RADIUS + LINK_RADIUS - np.linalg.norm(centre - (elbow + along * (end - elbow))))
        forces.append(column(record, "truth.sphere_1_force")[n])
    forces, depths = np.array(forces), np.array(depths)
    # the forearm still rings a little (its damping D_J is light), so the Hunt-Crossley rate term averages out
    assert forces.mean() / depths.mean() == pytest.approx(WOOD, rel=5e-3)
    assert 6.0 < forces.mean() < 10.0


def test_the_torque_sensors_read_the_press_within_their_error(pressed):
    _, record = pressed
    for i, full_scale, lsb in zip(JOINTS, FULL_SCALE, LSB):
        truth, measured = column(record, f"truth.tau_J_{i}"), column(record, f"measured.tau_J_{i}")
        bound = 0.025 * full_scale + lsb + 4 * lsb / 2            # non-linearity, quantisation, 4 sigma of noise
        assert np.abs(measured - truth).max() < bound
        codes = measured / lsb
        assert np.abs(codes - np.round(codes)).max() < 1e-6       # whole LSBs
    change = column(record, "measured.tau_J_4")[HOLD].mean() - column(record, "measured.tau_J_4")[500]
    assert change > 1.0                                           # the press loads joint 4 by about 0.175 m x 7.9 N


def test_the_measured_skin_locates_the_press_within_2_mm(pressed):
    """Paper 2 eq. 7: the intensity-weighted centroid of the taxels above the noise, from the 8-bit skin's
    readings averaged over the hold, against the truth contact point in the forearm's surface coordinates."""
    _, record = pressed
    image = np.array([column(record, f"measured.taxel_{k}")[HOLD].mean() for k in range(1, 61)]).reshape(6, 10)
    assert image.max() < 10.0                                     # nothing saturates
    around = (np.arange(6) - 2.5) * PITCH_AROUND                  # arc from the skin's middle line
    along = FIRST_ALONG + PITCH_ALONG * np.arange(10)
    weights = np.where(image > 5 * 0.0196, image, 0.0)            # above five noise sigmas
    centroid = (weights.sum(axis=1) @ around / weights.sum(), weights.sum(axis=0) @ along / weights.sum())
    q = [column(record, f"truth.q_{i}")[HOLD].mean() for i in JOINTS]
    point = np.array([column(record, f"truth.site_2_point_{a}")[HOLD].mean() for a in "xyz"])
    frame = np.array(oracle._frame_functions()[FORE](q), dtype=float)
    local = frame[:3, :3].T @ (point - frame[:3, 3])              # (h cos psi, -along, h sin psi)
    truth = (LINK_RADIUS * math.atan2(local[2], local[0]), -local[1])
    assert abs(centroid[0] - truth[0]) < 2e-3 and abs(centroid[1] - truth[1]) < 2e-3, (centroid, truth)
    force = column(record, "truth.sphere_1_force")[HOLD].mean()
    assert weights.sum() == pytest.approx(force, rel=0.05)        # the taxels share the normal force out
