"""The arm DUT's own model (contact/arm_model.py) and its force estimate (contact/arm_force.py): the kinematics,
gravity and inertia against the independent Lagrangian oracle (tests/arm_oracle.py, sympy) and paper 2's eq. 8;
the weighted least squares against paper 2's eqs. 5 and 6 where they are defined; F2y on the upper arm reported as
unobservable; and the sign of τ_ext = τ_g(q̂) − τ_meas checked on a known force pressed on the plant FMU."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import arm_oracle as oracle  # noqa: E402
from contact.arm_force import estimate_force  # noqa: E402
from contact.arm_model import FOREARM, UPPER_ARM, ArmKinematics  # noqa: E402
from contact.presets import load_preset  # noqa: E402
from plant_rows import plant_rows  # noqa: E402

MODEL = load_preset("arm", "paper2").model
ARM = ArmKinematics(MODEL)
WEIGHTS = [lsb ** -2 for lsb in MODEL.torque_lsb]
P = oracle.Params()
RNG = np.random.default_rng(20261223)
POSES = [RNG.uniform(-2.0, 2.0, 4) for _ in range(6)] + [np.array([0.0, 0.0, 0.0, 0.5 * math.pi])]


@pytest.fixture(scope="module")
def lagrangian():
    return oracle.dynamics()


@pytest.mark.parametrize("q", POSES, ids=[f"pose{i}" for i in range(len(POSES))])
def test_the_dut_model_is_the_lagrangian_one(lagrangian, q):
    M, _, g = lagrangian[:3]
    assert np.abs(ARM.gravity_torques(q) - g(list(q)).ravel()).max() < 1e-12
    assert np.abs(ARM.mass_matrix(q) - np.array(M(list(q)))).max() < 1e-12
    local = [0.03 * math.cos(0.4), -0.21, 0.03 * math.sin(0.4)]
    assert np.abs(ARM.point(q, FOREARM, local) - oracle.point(q, FOREARM, local)).max() < 1e-12
    assert np.abs(ARM.point_jacobian(q, FOREARM, local) - oracle.point_jacobian(q, FOREARM, local)).max() < 1e-8
    rate = RNG.uniform(-1.5, 1.5, 4)
    step = 1e-6
    dT = np.array([(0.5 * rate @ np.array(M(list(q + step * e))) @ rate
                    - 0.5 * rate @ np.array(M(list(q - step * e))) @ rate) / (2 * step) for e in np.eye(4)])
    momentum, coriolis, gravity = ARM.momentum_terms(list(q), list(rate))     # the observer's closed forms
    assert np.abs(np.array(coriolis) - dT).max() < 1e-8                       # (Cᵀq̇)_k = ∂T/∂q_k
    assert np.abs(np.array(momentum) - np.array(M(list(q))) @ rate).max() < 1e-12
    assert np.abs(np.array(gravity) - g(list(q)).ravel()).max() < 1e-12


@pytest.mark.parametrize("q1, q4", [(0.3, 0.5), (-0.8, 1.2), (1.4, -0.6)])
def test_the_gravity_torques_are_paper_2_eq_8_where_it_holds(q1, q4):
    q = (q1, 0.0, 0.0, q4)
    tau1, tau4 = oracle.paper2_gravity(q)
    gravity = ARM.gravity_torques(q)
    assert gravity[0] == pytest.approx(tau1, abs=1e-12) and gravity[3] == pytest.approx(tau4, abs=1e-12)


def _frame(q, frame: int) -> tuple[np.ndarray, np.ndarray]:
    transform = np.array(oracle._frame_functions()[frame](list(q)), dtype=float)
    return transform[:3, :3], transform[:3, 3]


def paper_eq_6(tau, q, lever: float) -> np.ndarray:
    """Paper 2 eq. 6: the forearm force in frame 4 at (0, −L_F4, 0), from τ2..τ4 (τ1 unused)."""
    c3, s3, c4, s4 = math.cos(q[2]), math.sin(q[2]), math.cos(q[3]), math.sin(q[3])
    f4x = tau[3] / lever
    f4z = tau[2] / (lever * s4)
    f4y = (tau[1] + f4z * (lever * c3 * c4 + P.upper_length * c3) + f4x * (lever * s3 + P.upper_length * s3 * c4)) \
        / (P.upper_length * s3 * s4)
    return np.array([f4x, f4y, f4z])


def paper_eq_5(tau, q, lever: float) -> np.ndarray:
    """Paper 2 eq. 5: the upper-arm force in frame 2 at (0, L_F2, 0); F2y is not recovered (nan)."""
    return np.array([tau[1] / -lever, math.nan, tau[0] / (lever * math.cos(q[1]))])


@pytest.mark.parametrize("q", [(0.4, 0.3, -0.5, 0.9), (-1.1, 0.7, 1.3, -0.6), (0.2, -0.9, 0.6, 2.1)])
def test_the_least_squares_is_paper_2_eq_6_on_the_forearm(q):
    lever = 0.19
    rotation, _ = _frame(q, FOREARM)
    force_in_4 = np.array([2.0, -3.0, 4.5])
    jacobian = oracle.point_jacobian(q, FOREARM, [0.0, -lever, 0.0])
    tau = jacobian.T @ (rotation @ force_in_4)                 # τ_ext = J_cᵀF, from the oracle
    assert paper_eq_6(tau, q, lever) == pytest.approx(force_in_4, abs=1e-7)   # the oracle differentiates numerically
    estimate = estimate_force(ARM.point_jacobian(q, FOREARM, [0.0, -lever, 0.0]), tau, WEIGHTS)
    assert rotation.T @ np.array(estimate.force) == pytest.approx(force_in_4, abs=1e-7)
    assert estimate.unobservable is None and estimate.reliable


@pytest.mark.parametrize("q", [(0.4, 0.3, -0.5, 0.9), (-1.1, 0.7, 1.3, -0.6)])
def test_the_least_squares_is_paper_2_eq_5_on_the_upper_arm_and_f2y_is_unobservable(q):
    lever = 0.2
    rotation, _ = _frame(q, UPPER_ARM)
    axis = rotation[:, 1]                                      # the upper arm lies along +y2
    force_in_2 = np.array([3.0, 7.0, -2.0])                    # F2y = 7 N: the torques cannot see it
    tau = oracle.point_jacobian(q, UPPER_ARM, [0.0, lever, 0.0]).T @ (rotation @ force_in_2)
    assert np.abs(tau[2:]).max() < 1e-12
    expected = paper_eq_5(tau, q, lever)
    assert expected[[0, 2]] == pytest.approx(force_in_2[[0, 2]], abs=1e-7)
    jacobian = ARM.point_jacobian(q, UPPER_ARM, [0.0, lever, 0.0])
    for blind in (axis, None):                                 # told the axis, or finding it alone
        estimate = estimate_force(jacobian, tau, WEIGHTS, blind)
        in_2 = rotation.T @ np.array(estimate.force)
        assert in_2[[0, 2]] == pytest.approx(expected[[0, 2]], abs=1e-9) and abs(in_2[1]) < 1e-9
        assert abs(abs(np.dot(estimate.unobservable, axis)) - 1.0) < 1e-9
        assert estimate.reliable


def test_noise_of_one_lsb_moves_a_forearm_estimate_by_little_and_the_condition_says_how_much():
    q, lever = (0.4, 0.3, -0.5, 0.9), 0.175
    local = [P.radius, -lever, 0.0]
    force = np.array([4.0, -2.0, 6.0])
    jacobian = ARM.point_jacobian(q, FOREARM, local)
    clean = jacobian.T @ force
    errors = []
    for _ in range(200):
        noisy = clean + RNG.uniform(-0.5, 0.5, 4) * np.array(MODEL.torque_lsb)
        errors.append(np.linalg.norm(np.array(estimate_force(jacobian, noisy, WEIGHTS).force) - force))
    assert max(errors) < 0.02 * np.linalg.norm(force)
    singular = estimate_force(ARM.point_jacobian((0.4, 0.3, 0.0, 0.0), FOREARM, [0.0, -lever, 0.0]),
                              clean, WEIGHTS)
    assert not singular.reliable or singular.unobservable is not None  # s4 = 0: eq. 6 undefined, flagged here


def test_the_sign_of_the_external_torque_on_a_known_force_pressed_on_the_plant(built_fmus):
    """A 6 N force held on the braked arm's forearm: the DUT's τ_ext = τ_g(q̂) − τ_meas with q̂ = θ − τ_J/K_J (its own
    model, the plant's ideal torques) inverts to that force, not its opposite."""
    from harness.plant import find_fmu

    q0, along, around = (0.5, -0.3, 0.4, 1.1), 0.175, 0.5
    direction = np.array([0.2, 0.6, -0.77])
    direction /= np.linalg.norm(direction)
    inputs = {"pulse_2_onset": 0.1, "pulse_2_duration": 2.0, "pulse_2_peak": 6.0, "pulse_2_shape": 1.0,
              "pulse_2_along": along, "pulse_2_around": around,
              **{f"pulse_2_dir_{a}": c for a, c in zip("xyz", direction)}, **{f"brake_{i}": 1.0 for i in range(1, 5)}}
    params = {**{f"q_start_{i}": v for i, v in zip(range(1, 5), q0)}, **{f"D_J_{i}": 3.0 for i in range(1, 5)}}
    names = [f"theta_{i}" for i in range(1, 5)] + [f"tau_J_{i}" for i in range(1, 5)]
    row = plant_rows(find_fmu("Arm", 3), params, inputs, 1500, names)[-1]   # 1.4 s into the press, settled
    theta, tau = row[:4], row[4:]
    q_hat = theta - tau / np.array(MODEL.K_J)
    external = ARM.gravity_torques(q_hat) - tau
    local = [P.radius * math.cos(around), -along, P.radius * math.sin(around)]
    estimate = estimate_force(ARM.point_jacobian(q_hat, FOREARM, local), external, WEIGHTS)
    assert np.array(estimate.force) == pytest.approx(6.0 * direction, abs=0.01 * 6.0)
