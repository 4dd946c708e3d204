"""The DUT's chain kinematics (contact/chain.py) against tests/octarm_oracle.py (the backbone's tangent integrated
with scipy's rotations): positions, frames, the Jacobian by central differences, J̇ along q̇, and the straight
chain where the bend helpers switch to their series."""
from __future__ import annotations

import numpy as np
import pytest

import octarm_oracle as oracle
from contact.chain import ChainKinematics, jacobian_rates

POSES = [
    [0.35, 0.2, -0.1, 0.37, -0.15, 0.25, 0.40, 0.3, 0.1],
    [0.30, 0.0, 0.0, 0.30, 0.0, 0.0, 0.30, 0.0, 0.0],
    [0.42, 1.2, 0.4, 0.33, -0.9, 0.7, 0.39, 0.05, -1.6],
    [0.36, 1e-9, 0.0, 0.37, 0.499, 0.0, 0.38, 0.0, 0.501],   # around the series limit T = 0.5
]


@pytest.mark.parametrize("q", POSES)
def test_positions_frames_and_jacobians_are_the_oracles(q):
    chain = ChainKinematics(q)
    assert np.array(chain.positions) == pytest.approx(oracle.tips(q, 3), abs=1e-13)
    frame = np.eye(3)
    for j in range(3):
        frame = frame @ oracle.section_rotation(q[3 * j + 1: 3 * j + 3])
        assert np.array(chain.rotations[j]) == pytest.approx(frame, abs=1e-13)
    assert np.array(chain.jacobians) == pytest.approx(oracle.jacobians(q, 3), abs=1e-8)


@pytest.mark.parametrize("q", POSES)
def test_jacobian_rate_is_the_time_derivative_along_q_dot(q):
    q_dot = np.array([0.05, -0.8, 0.3, -0.02, 0.6, 1.1, 0.04, -1.3, 0.9])
    rates = np.array(jacobian_rates(q, q_dot))
    h = 1e-5
    ahead = np.array(ChainKinematics(list(np.array(q) + h * q_dot)).jacobians)
    behind = np.array(ChainKinematics(list(np.array(q) - h * q_dot)).jacobians)
    assert rates == pytest.approx((ahead - behind) / (2 * h), abs=1e-6)
    # Σ m J̇ᵀ J q̇ is ∂T/∂q (MODELS.md §6): check it against T's own central differences.
    chain = ChainKinematics(q)
    mass = (0.8, 0.6, 0.5)
    coriolis = sum(mass[j] * rates[j].T @ np.array(chain.velocity(j, q_dot)) for j in range(3))

    def kinetic(config):
        v = oracle.tip_velocities(config, q_dot, 3)
        return 0.5 * sum(mass[j] * v[j] @ v[j] for j in range(3))

    # (the oracle's velocities are central differences themselves, so the outer step is larger)
    numeric = [(kinetic(np.array(q) + 1e-4 * e) - kinetic(np.array(q) - 1e-4 * e)) / 2e-4 for e in np.eye(9)]
    assert coriolis == pytest.approx(numeric, abs=1e-5)
    assert np.array(jacobian_rates(q, np.zeros(9))) == pytest.approx(np.zeros((3, 3, 9)))
