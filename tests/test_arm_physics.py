"""The arm FMU (MODELS.md §4c) against an independent Lagrangian model of the same DH table and link bodies
(tests/arm_oracle.py, sympy): gravity torques at rest (and paper 2's eq. 8), the inverse dynamics along a driven
trajectory, the generalized force of a contact on either link and its inversion, the Hunt–Crossley force of a
sphere on a link's surface, the skin's profile and centroid, a singular pose, and energy without dissipation."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arm_oracle as oracle  # noqa: E402
from harness.plant import Plant, find_fmu  # noqa: E402
from plant_rows import plant_rows  # noqa: E402

H = 1e-3
P = oracle.Params()
JOINTS = range(1, 5)
STATE = [f"{name}_{i}" for name in ("q", "dq", "ddq", "tau_J") for i in JOINTS]
UPPER, FORE = 1, 3   # the links' frames in the oracle (0-based): frame 2 and frame 4


@pytest.fixture(scope="module")
def model():
    return oracle.dynamics()


@pytest.fixture(scope="module")
def arm(built_fmus):
    return find_fmu("Arm", 3)


def start(q) -> dict[str, float]:
    return {f"q_start_{i}": value for i, value in zip(JOINTS, q)}


def run(path, params=None, inputs=None, steps=1, names=STATE, schedule=None):
    """Outputs after initialisation (row 0) and after each 1 ms step; schedule(n) gives inputs set before step n."""
    return plant_rows(path, params, inputs, steps, names, schedule, H)


def external_torque(model, row) -> np.ndarray:
    """J_c^T F from a row of STATE: M q̈ + C q̇ + g − τ_J (the link side of MODELS.md §4c)."""
    M, C, g = model[0], model[1], model[2]
    q, dq, ddq, tau = row[0:4], row[4:8], row[8:12], row[12:16]
    return np.array(M(q)) @ ddq + C(q, dq).ravel() + g(q).ravel() - tau


POSES = [(0.3, 0.0, 0.0, 0.5), (-0.7, 0.4, 1.1, -0.9), (1.2, -0.5, 0.3, 0.0), (2.0, 0.0, 0.0, -1.3)]


@pytest.mark.parametrize("q", POSES)
def test_at_rest_the_joint_torques_are_the_gravity_torques(arm, model, q):
    gravity = model[2](list(q)).ravel()
    rows = run(arm, start(q), {f"tau_m_{i}": gravity[i - 1] for i in JOINTS}, steps=200)
    assert np.abs(rows[:, 12:16] - gravity).max() < 1e-9        # tau_J = g(q), and it stays so
    assert np.abs(rows[:, 0:4] - q).max() < 1e-12 and np.abs(rows[:, 4:8]).max() < 1e-12
    if q[1] == q[2] == 0.0:                                      # paper 2, eq. 8
        tau_1, tau_4 = oracle.paper2_gravity(q)
        assert gravity[0] == pytest.approx(tau_1, abs=1e-12) and gravity[3] == pytest.approx(tau_4, abs=1e-12)


def test_the_inverse_dynamics_along_a_driven_trajectory(arm, model):
    q0 = (0.2, 0.3, -0.2, 0.4)
    hold = model[2](list(q0)).ravel()

    def drive(n):
        t = n * H
        return {f"tau_m_{i}": hold[i - 1] + 0.8 * math.sin(2 * math.pi * (0.7 + 0.3 * i) * t) for i in JOINTS}

    rows = run(arm, start(q0), steps=1500, schedule=drive)
    assert np.abs(rows[-1, 0:4] - q0).max() > 0.2                  # it really moved
    assert max(np.abs(external_torque(model, row)).max() for row in rows) < 1e-6


def forearm_point(q, along, around):
    """Paper 2's 4p_c = (h cos psi, -L_F4, h sin psi), in the base frame, and the outward surface normal there."""
    local = np.array([P.radius * math.cos(around), -along, P.radius * math.sin(around)])
    point = oracle.point(q, FORE, local)
    outward = (point - oracle.point(q, FORE, [0.0, -along, 0.0])) / P.radius
    return point, outward


PULSE = {"duration": 0.05, "peak": 10.0, "shape": 1.0}


def pulse_inputs(site: int, along: float, around: float, direction) -> dict[str, float]:
    inputs = {f"pulse_{site}_{key}": value for key, value in PULSE.items()}
    inputs.update({f"pulse_{site}_onset": 0.0105, f"pulse_{site}_along": along, f"pulse_{site}_around": around})
    inputs.update({f"pulse_{site}_dir_{axis}": value for axis, value in zip("xyz", direction)})
    return inputs


def test_a_force_on_the_forearm_gives_its_jacobian_transpose_and_inverts_to_it(arm, model):
    q0, along, around = (0.4, 0.3, -0.5, 0.9), 0.2, 0.7
    direction = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    force = PULSE["peak"] * direction
    names = STATE + [f"site_2_ref_{a}" for a in "xyz"] + [f"site_2_force_{a}" for a in "xyz"]
    rows = run(arm, start(q0), pulse_inputs(2, along, around, direction), steps=40, names=names)
    pressed = rows[15:40]                                      # inside the pulse (11-60 ms)
    assert np.allclose(pressed[:, 19:22], force, atol=1e-12)
    for row in pressed:
        point, _ = forearm_point(row[0:4], along, around)
        assert np.abs(row[16:19] - point).max() < 1e-12       # the FMU's site reference is paper 2's point
        jacobian = oracle.point_jacobian(row[0:4], FORE, [P.radius * math.cos(around), -along,
                                                           P.radius * math.sin(around)])
        torque = external_torque(model, row)                   # tau_g - tau_J at rest; here with the motion
        assert np.abs(torque - jacobian.T @ force).max() < 1e-6
        recovered = np.linalg.lstsq(jacobian.T, torque, rcond=None)[0]
        assert np.linalg.norm(recovered - force) < 0.01 * np.linalg.norm(force)


def test_on_the_upper_arm_only_the_force_across_its_axis_is_recovered(arm, model):
    q0, along = (0.6, -0.4, 0.2, 0.5), 0.2
    axis = oracle.point(q0, UPPER, [0.0, 1.0, 0.0]) - oracle.point(q0, UPPER, [0.0, 0.0, 0.0])
    across = np.cross(axis, [0.3, 0.4, 0.5])
    force = PULSE["peak"] * across / np.linalg.norm(across)
    names = STATE + [f"site_1_unobservable_{a}" for a in "xyz"]
    rows = run(arm, start(q0), pulse_inputs(1, along, 0.0, force / PULSE["peak"]), steps=20, names=names)
    assert np.abs(rows[0, 16:19] - axis).max() < 1e-12         # F2y, along the upper arm, is reported unobservable
    row = rows[15]
    torque = external_torque(model, row)
    assert np.abs(torque[2:]).max() < 1e-6                     # joints 3 and 4 ride beyond the upper arm
    jacobian = oracle.point_jacobian(row[0:4], UPPER, [P.radius, along, 0.0])
    basis = np.linalg.svd(axis.reshape(1, 3))[2][1:].T          # the plane across the axis
    recovered = basis @ np.linalg.solve(jacobian[:, :2].T @ basis, torque[:2])
    assert np.linalg.norm(recovered - force) < 0.01 * np.linalg.norm(force)


def test_a_sphere_pressed_on_the_forearm_gives_the_hunt_crossley_force_of_its_penetration(arm):
    stiffness, radius, depth = 8563.0, 0.04, 0.004            # wood
    centre = np.array([0.45, P.radius + radius - depth, 0.0])  # beside the hanging forearm at q = 0
    inputs = {"sphere_1_cx": centre[0], "sphere_1_cy": centre[1], "sphere_1_cz": centre[2], "sphere_1_radius": radius,
              "sphere_1_stiffness": stiffness, "sphere_1_damping": 0.0, "brake_1": 1.0, "brake_2": 1.0,
              "brake_3": 1.0, "brake_4": 1.0}
    names = ["q_1", "q_2", "q_3", "q_4", "sphere_1_force", "site_2_force_x", "site_2_force_y", "site_2_force_z"]
    rows = run(arm, {}, inputs, steps=30, names=names)
    assert rows[0, 4] == pytest.approx(stiffness * depth, rel=1e-12)
    assert np.allclose(rows[0, 5:8], [0.0, -stiffness * depth, 0.0], atol=1e-9)
    pressed = 0
    for row in rows[1:]:                                       # the arm gives way; the force follows the depth
        start_, end = oracle.point(row[:4], FORE, [0, 0, 0]), oracle.point(row[:4], FORE, [0, -P.fore_length, 0])
        t = np.clip(np.dot(centre - start_, end - start_) / np.dot(end - start_, end - start_), 0.0, 1.0)
        penetration = radius + P.radius - np.linalg.norm(centre - (start_ + t * (end - start_)))
        assert row[4] == pytest.approx(stiffness * max(penetration, 0.0), rel=1e-9, abs=1e-12)
        pressed += penetration > 0.0
    assert 5 <= pressed < len(rows) - 1                        # pushed away by its own force


@pytest.mark.parametrize("offset_around, offset_along", [(0.5, 0.5), (0.25, 0.5), (0.5, 0.25), (0.3, 0.7)])
def test_the_skin_follows_its_profile_and_its_centroid_finds_the_contact(arm, offset_around, offset_along):
    """A pulse pressing the forearm between taxels (offsets in pitches from taxel column 2, row 4)."""
    pitch_around, pitch_along, first, sigma = 0.0215, 0.022, 0.05, 0.010
    arc = (2 - 2.5 + offset_around) * pitch_around
    around, along = arc / P.radius, first + (4 + offset_along) * pitch_along
    q0 = (0.3, 0.2, 0.1, 0.6)
    _, outward = forearm_point(q0, along, around)
    names = [f"taxel_{k}" for k in range(1, 61)]
    taxels = run(arm, start(q0), pulse_inputs(2, along, around, -outward), steps=12, names=names)[12]
    columns, rows_ = np.divmod(np.arange(60), 10)
    taxel_arc = (columns - 2.5) * pitch_around
    taxel_along = first + rows_ * pitch_along
    distance2 = (taxel_arc - arc) ** 2 + (taxel_along - along) ** 2
    profile = np.exp(-distance2 / (2 * sigma ** 2))
    strongest = np.argmax(taxels)
    assert profile[strongest] == pytest.approx(profile.max(), rel=1e-9)     # ties midway between taxels
    seen = taxels > 1e-6 * taxels[strongest]
    assert np.allclose(taxels[seen] / taxels[strongest], profile[seen] / profile[strongest], rtol=0.01)
    centroid = (np.sum(taxels * taxel_arc) / taxels.sum(), np.sum(taxels * taxel_along) / taxels.sum())
    assert abs(centroid[0] - arc) < 0.002 and abs(centroid[1] - along) < 0.002       # paper 2, eq. 7
    assert taxels.sum() == pytest.approx(PULSE["peak"], rel=0.02)                    # inside the skin: all of it


def test_a_singular_pose_stays_finite(arm, model):
    """sin q4 = 0: the forearm in line with the upper arm (paper 2's eq. 6 divides by s4)."""
    q0 = (0.5, 0.2, 0.3, 0.0)
    inputs = pulse_inputs(2, 0.2, 0.3, (0.0, 0.6, 0.8))
    rows = run(arm, start(q0), inputs, steps=100, names=STATE + [f"taxel_{k}" for k in range(1, 61)])
    assert np.isfinite(rows).all()
    assert max(np.abs(external_torque(model, row[:16])).max() for row in rows[:10]) < 1e-6


def test_energy_is_conserved_without_friction_damping_or_contact(arm, model):
    lossless = {f"{name}_{i}": 0.0 for name in ("D_J", "D_m", "tau_C") for i in JOINTS}
    q0 = (0.5, 0.3, -0.4, 0.8)
    names = STATE + [f"theta_{i}" for i in JOINTS] + [f"dtheta_{i}" for i in JOINTS]
    rows = run(arm, {**start(q0), **lossless}, steps=5000, names=names)
    q, dq, theta, dtheta = rows[:, 0:4], rows[:, 4:8], rows[:, 16:20], rows[:, 20:24]
    B_m, K_J = np.array([0.02, 0.02, 0.01, 0.01]), np.array(P.K_J)
    kinetic = np.array([model[4](a, b) for a, b in zip(q, dq)]) + 0.5 * (B_m * dtheta ** 2).sum(axis=1)
    potential = np.array([model[3](a) for a in q]) + 0.5 * (K_J * (theta - q) ** 2).sum(axis=1)
    energy = kinetic + potential
    assert kinetic.max() > 0.1                                 # it swings
    assert np.abs(energy - energy[0]).max() < 1e-3 * kinetic.max()


MATERIALS = {"sponge": 282.0, "rubber_sponge": 1326.0, "rubber": 7224.0, "wood": 8563.0}   # paper 2, Table 2
P_C = 0.175


def joint_4_only_pose() -> tuple[np.ndarray, np.ndarray]:
    """A pose where a force along x4 at the forearm point 4p = (0, -P_C, 0) loads joint 4 alone: its line lies in
    the forearm's plane, which holds joint 3's axis (so it meets it), and it passes through the shoulder (the axes of
    joints 1 and 2) when the forearm folds back until (upper arm direction) . (forearm direction) = -P_C / L2."""
    from scipy.optimize import brentq

    def fold(q4):
        q = (0.0, 0.0, 0.0, q4)
        upper = oracle.point(q, UPPER, [0, 1, 0]) - oracle.point(q, UPPER, [0, 0, 0])
        forearm = oracle.point(q, FORE, [0, -1, 0]) - oracle.point(q, FORE, [0, 0, 0])
        return upper @ forearm + P_C / P.upper_length

    q4 = brentq(fold, 0.0, math.pi)
    # q1 + q4 = pi/2: joint 4's gravity torque m2 g L_M4 sin(q1 + q4) (eq. 8) at its maximum, where it does not
    # change as the forearm gives way (its stiffness, ~1.2 N m/rad, would add to the sponge's 8.6)
    q = np.array([0.5 * math.pi - q4, 0.0, 0.0, q4])
    x4 = oracle.point(q, FORE, [1, 0, 0]) - oracle.point(q, FORE, [0, 0, 0])
    return q, x4


@pytest.mark.parametrize("material", MATERIALS)
def test_pushing_a_material_gives_its_stiffness_and_the_series_stiffness_with_the_arm(arm, model, material):
    """Paper 2 §4: the forearm, its joint 4 driven at constant speed by a PD (MODELS.md §4c's gains) and the other
    motors braked, presses a ball of the material at P_C; force ÷ penetration is k_o, and Δτ_J4 ÷ (P_C² Δθ4) is
    k_i = k_o k_r / (k_o + k_r) with k_r = K_J4 / P_C²."""
    k_o, radius = MATERIALS[material], 0.01                    # a small ball: its contact point barely slides
    q0, x4 = joint_4_only_pose()
    contact = oracle.point(q0, FORE, [0.0, -P_C, 0.0])
    centre = contact - (P.radius + radius) * x4                # touching at t = 0, on the far side of x4
    jacobian = oracle.point_jacobian(q0, FORE, [0.0, -P_C, 0.0])
    assert np.abs(jacobian[:, :3].T @ x4).max() < 1e-9        # the pose loads joint 4 alone
    hold = model[2](list(q0)).ravel()
    rate = -0.005 / P_C                                        # the contact point moves 5 mm/s into the ball
    inputs = {"sphere_1_cx": centre[0], "sphere_1_cy": centre[1], "sphere_1_cz": centre[2],
              "sphere_1_radius": radius, "sphere_1_stiffness": k_o, "sphere_1_damping": 0.2,
              "brake_1": 1.0, "brake_2": 1.0, "brake_3": 1.0}
    names = ["q_4", "theta_4", "dtheta_4", "tau_J_4", "sphere_1_force"] + [f"q_{i}" for i in (1, 2, 3)]
    with Plant(arm) as plant:
        plant.set_parameters(start(q0))
        plant.set_inputs(inputs)
        plant.initialize(0.0)
        theta_start = plant.get("theta_4")
        rows = []
        for n in range(1000):
            t = n * H                                          # the speed comes up smoothly (time constant 0.1 s)
            target = theta_start + rate * (t - 0.1 * (1.0 - math.exp(-t / 0.1)))
            speed = rate * (1.0 - math.exp(-t / 0.1))
            theta, dtheta = plant.get("theta_4"), plant.get("dtheta_4")
            plant.set_inputs({"tau_m_4": hold[3] + 800.0 * (target - theta) + 4.0 * (speed - dtheta)})
            plant.do_step(t, H)
            rows.append([plant.get(name) for name in names])
    rows = np.array(rows)
    early, late = rows[400], rows[950]
    assert late[4] > 0.0 and early[4] > 0.0
    k_r = 106.0 / P_C ** 2
    expected = k_o * k_r / (k_o + k_r)
    measured = (late[3] - early[3]) / (P_C ** 2 * (late[1] - early[1]))
    # the sponge lets the forearm turn most, and its contact point slides by (h + r) dq4 along the forearm, so the
    # lever grows past P_C: 1.2 % here
    tolerance = 0.02 if material == "sponge" else 0.01
    assert measured == pytest.approx(expected, rel=tolerance)
    paper = {"sponge": 260.84, "rubber_sponge": 959.3, "rubber": 2343.78, "wood": 2469.04}[material]
    assert measured == pytest.approx(paper, rel=tolerance)     # Table 2's k_i (k_r = 3468.6 there, 3461 here)
    for row in (early, late):
        q = np.concatenate([row[5:8], row[:1]])
        start_, end = oracle.point(q, FORE, [0, 0, 0]), oracle.point(q, FORE, [0, -P.fore_length, 0])
        t = np.clip(np.dot(centre - start_, end - start_) / np.dot(end - start_, end - start_), 0.0, 1.0)
        penetration = radius + P.radius - np.linalg.norm(centre - (start_ + t * (end - start_)))
        assert row[4] / penetration == pytest.approx(k_o, rel=0.01)


def test_a_sponge_stiffens_as_it_is_pressed(arm):
    """MODELS.md §4c's sponge option: F = k_o delta (1 + (delta / 5 mm)^2), the arm at rest against the ball."""
    stiffness, radius, depth = 282.0, 0.04, 0.004
    centre = np.array([0.45, P.radius + radius - depth, 0.0])
    inputs = {"sphere_2_cx": centre[0], "sphere_2_cy": centre[1], "sphere_2_cz": centre[2], "sphere_2_radius": radius,
              "sphere_2_stiffness": stiffness, "sphere_2_damping": 0.2, "sphere_2_stiffening": 0.005}
    rows = run(arm, {}, inputs, steps=0, names=["sphere_2_force"])
    assert rows[0, 0] == pytest.approx(stiffness * depth * (1 + (depth / 0.005) ** 2), rel=1e-12)


def test_a_plan_object_of_the_nonlinear_sponge_fills_the_slot_with_its_stiffening():
    from harness.environment import obstacle_models
    from harness.plan.loader import load_plan_data

    plan = {"plan": {"name": "sponge", "plant": "tendril", "duration": 0.01},
            "obstacle": [{"kind": "sphere", "center": [0.0, 0.0, 1.0], "radius": 0.1, "material": "sponge_nonlinear"},
                         {"kind": "sphere", "center": [0.0, 0.3, 1.0], "radius": 0.1, "material": "sponge"}],
            "operator": {"goal": "hold", "theta": [0.0, 0.0]}}
    models = obstacle_models(load_plan_data(plan, "sponge.toml").plan)
    assert [m.surface for m in models] == [(282.0, 0.2, 0.005), (282.0, 0.2, 0.0)]
