"""The arm's compiled chain (contact._arm_chain, contact/kernel/arm_chain.c) against its Python reference
(contact/arm_model.py with compiled=False): the same doubles, bit for bit, for the gravity torques, point Jacobians,
M(q)·x and the momentum observer's terms over random configurations and both links; and M·x and p = M q̇ against
the mass matrix the reference builds from numpy Jacobians (tests/test_contact_arm_force.py holds that to the
Lagrangian oracle)."""
from __future__ import annotations

import numpy as np
import pytest

from contact.arm_model import FOREARM, UPPER_ARM, ArmKinematics
from contact.presets import load_preset

MODEL = load_preset("arm", "paper2").model
COMPILED, REFERENCE = ArmKinematics(MODEL), ArmKinematics(MODEL, compiled=False)
RNG = np.random.default_rng(20261223)
CONFIGURATIONS = [tuple(RNG.uniform(-np.pi, np.pi, 4)) for _ in range(200)] + [(0.0,) * 4, (np.pi,) * 4]


def test_the_compiled_chain_is_in_use():
    assert COMPILED._compiled is not None and REFERENCE._compiled is None


@pytest.mark.parametrize("q", CONFIGURATIONS[:50] + CONFIGURATIONS[-2:])
def test_gravity_torques_are_the_references_bit_for_bit(q):
    assert COMPILED.gravity_torques(q).tolist() == REFERENCE.gravity_torques(q).tolist()
    assert list(COMPILED.gravity_floats(q)) == REFERENCE.gravity_torques(q).tolist()


def test_point_jacobians_mass_times_and_momentum_terms_are_the_references_bit_for_bit():
    for q in CONFIGURATIONS:
        rate, local = tuple(RNG.uniform(-2.0, 2.0, 4)), tuple(RNG.uniform(-0.3, 0.3, 3))
        for frame in (UPPER_ARM, FOREARM):
            assert COMPILED.point_jacobian(q, frame, local).tolist() == REFERENCE.point_jacobian(q, frame, local).tolist()
        assert COMPILED.mass_times(q, rate) == REFERENCE.mass_times(q, rate)
        assert [list(terms) for terms in COMPILED.momentum_terms(q, rate)] == \
            [list(terms) for terms in REFERENCE.momentum_terms(q, rate)]


def test_the_compiled_terms_agree_with_the_mass_matrix_built_independently():
    """M(q) from Jacobians column by column (numpy, not the chain's float path): M x and ½ q̇ᵀ M q̇'s momentum."""
    for q in CONFIGURATIONS[:20]:
        rate = RNG.uniform(-1.0, 1.0, 4)
        mass = REFERENCE.mass_matrix(q)
        assert np.allclose(COMPILED.mass_times(q, rate), mass @ rate, rtol=1e-12, atol=1e-14)
        assert np.allclose(COMPILED.momentum_terms(q, rate)[0], mass @ rate, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("call, message", [
    (lambda: COMPILED._compiled.gravity_torques((0.0, 0.0, 0.0)), "4 values"),
    (lambda: COMPILED._compiled.gravity_torques(("a", 0.0, 0.0, 0.0)), "must be real number"),
    (lambda: COMPILED._compiled.point_jacobian((0.0,) * 4, 7, (0.0, 0.0, 0.0)), "frame 7"),
    (lambda: COMPILED._compiled.mass_times((0.0,) * 4), "mass_times"),
])
def test_bad_arguments_are_refused_with_a_reason(call, message):
    with pytest.raises((TypeError, ValueError), match=message):
        call()
