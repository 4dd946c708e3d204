"""contact.kinematics against independent references: mpmath closed forms of the helpers, finite differences of
p(θ), the sympy-derived oracle (tests/tendril_oracle.py), and the length formulas written out here."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import mpmath
import numpy as np
import pytest

from contact import kinematics as kin

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:
    sys.path.insert(0, HERE)
import tendril_oracle as orc  # noqa: E402

S, R, M_TIP = 0.931, 0.005, 0.012
ALPHAS = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
NAMES = kin.HELPER_NAMES
TOLERANCE = {"c1": 2e-13, "s1": 2e-13, "c2": 2e-13, "s2": 2e-13, "c3": 3e-12, "s3": 2e-13}   # MODELS.md §2
LIMITS = {"c1": 1 / 2, "s1": 1.0, "c2": -1 / 12, "s2": -1 / 3, "c3": 1 / 90, "s3": 1 / 15}
SCALAR = {name: getattr(kin, name) for name in NAMES}


def reference(name: str, T: float) -> float:
    """The closed form in 60-digit arithmetic plus what the cancellation at small T eats (T = 0: the limit)."""
    if T == 0.0:
        return LIMITS[name]
    with mpmath.workdps(60 + 6 * max(0, -math.floor(math.log10(T)))):
        t = mpmath.mpf(T)
        st, ct = mpmath.sin(t), mpmath.cos(t)
        value = {"c1": (1 - ct) / t**2, "s1": st / t, "c2": (t * st + 2 * ct - 2) / t**4,
                 "s2": (t * ct - st) / t**3, "c3": (t**2 * ct - 5 * t * st - 8 * ct + 8) / t**6,
                 "s3": (-t**2 * st - 3 * t * ct + 3 * st) / t**5}[name]
        return float(value)


ANGLES = [0.0, 1e-300, 1e-160, 1e-12, 1e-6, 1e-3, 0.05, 0.2, 0.4, 0.4999999, 0.5, 0.5000001, 0.7, 1.0, 1.5, 2.0,
          2.5, 3.0] + list(np.random.default_rng(3).uniform(0.0, 3.0, 60))


@pytest.mark.parametrize("name", NAMES)
def test_helpers_match_60_digit_closed_forms(name):
    worst = max(abs(SCALAR[name](T * T) - reference(name, T)) / abs(reference(name, T)) for T in ANGLES)
    assert worst <= TOLERANCE[name]


@pytest.mark.parametrize("name", NAMES)
def test_helpers_are_continuous_across_the_series_switch(name):
    below = SCALAR[name](math.nextafter(0.25, 0.0))      # T just under 0.5: series
    at = SCALAR[name](0.25)                                # T = 0.5: closed form
    assert abs(below - at) <= TOLERANCE[name] * abs(at)


def test_array_helpers_equal_the_scalar_ones():
    T2 = np.random.default_rng(4).uniform(0.0, 4.0, 2000) ** 2
    T2[:3] = (0.0, 0.25, math.nextafter(0.25, 0.0))
    arrays = kin.helpers_array(T2)
    for name, values in zip(NAMES, arrays):
        assert np.allclose(values, [SCALAR[name](x) for x in T2], rtol=1e-15, atol=0.0)


def test_no_nan_at_zero_and_tiny_bends():
    for theta in [(0.0, 0.0), (1e-300, 0.0), (0.0, -1e-300), (1e-170, 1e-170), (1e-9, -2e-9)]:
        values = [*kin.tip_position(S, *theta), *kin.jacobian(S, *theta), *kin.bias_acceleration(S, *theta, 0.3, -0.2),
                  *kin.inertia(M_TIP, S, *theta), *kin.unobservable_direction(S, *theta)]
        assert all(math.isfinite(v) for v in values), theta
    assert kin.tip_position(S, 0.0, 0.0) == (0.0, 0.0, S)
    assert kin.jacobian(S, 0.0, 0.0) == (S / 2, 0.0, 0.0, S / 2, 0.0, 0.0)
    assert kin.inertia(M_TIP, S, 0.0, 0.0) == pytest.approx((M_TIP * S * S / 4, 0.0, M_TIP * S * S / 4), abs=1e-18)
    assert kin.unobservable_direction(S, 0.0, 0.0) == (0.0, 0.0, 1.0)
    hx, hy, hz = kin.bias_acceleration(S, 0.0, 0.0, 0.3, -0.2)
    assert (hx, hy) == (0.0, 0.0) and hz == pytest.approx(-S * (0.3**2 + 0.2**2) / 3, rel=1e-15)


def random_thetas(count: int, seed: int, largest: float = 2.5) -> np.ndarray:
    rng = np.random.default_rng(seed)
    angle = rng.uniform(0.0, 2 * math.pi, count)
    size = largest * rng.uniform(0.0, 1.0, count) ** 2
    return np.column_stack((size * np.cos(angle), size * np.sin(angle)))


def test_length_inverse_round_trip_is_exact():
    worst = 0.0
    for tx, ty in random_thetas(5000, 5):
        # the forward model written out here: L_i - s = -R (cos a_i tx + sin a_i ty)
        dL = [-R * (math.cos(a) * tx + math.sin(a) * ty) for a in ALPHAS]
        back = kin.theta_from_length_changes(R, *dL)
        worst = max(worst, math.hypot(back[0] - tx, back[1] - ty) / math.hypot(tx, ty))
        again = kin.theta_from_length_changes(R, *kin.length_changes_from_theta(R, *back))
        worst = max(worst, math.hypot(again[0] - back[0], again[1] - back[1]) / math.hypot(tx, ty))
    assert worst <= 1e-15


def test_extensible_section_inverse():
    rng = np.random.default_rng(6)
    for (tx, ty), s in zip(random_thetas(500, 7, 1.5), rng.uniform(0.2, 0.6, 500)):
        L = kin.lengths_from_section(s, 0.033, tx, ty)
        assert sum(L) / 3 == pytest.approx(s, rel=1e-15)
        s_back, tx_back, ty_back = kin.section_from_lengths(0.033, *L)
        assert s_back == pytest.approx(s, rel=1e-15)
        # lengths carry absolute rounding of a few ulps of L; θ inherits it divided by R
        assert math.hypot(tx_back - tx, ty_back - ty) <= 8 * np.finfo(float).eps * max(L) / 0.033


def test_tendon_moment_is_r_sum_of_t_u():
    T = (7.0, 3.5, 11.25)
    with mpmath.workdps(40):
        alphas = [2 * mpmath.pi * k / 3 for k in range(3)]
        expected = [float(R * sum(Ti * f(a) for Ti, a in zip(T, alphas))) for f in (mpmath.cos, mpmath.sin)]
    assert kin.tendon_moment(R, *T) == pytest.approx(expected, rel=1e-15)


def test_jacobian_matches_central_differences_of_position():
    step = 1e-5
    thetas = np.vstack((random_thetas(300, 8), [[0.0, 0.0], [0.5, 0.0], [0.3, 0.4], [0.0, 0.49999]]))
    worst = 0.0
    for tx, ty in thetas:
        J = np.array(kin.jacobian(S, tx, ty)).reshape(3, 2)
        fd = np.column_stack([(np.array(kin.tip_position(S, tx + dx, ty + dy))
                               - np.array(kin.tip_position(S, tx - dx, ty - dy))) / (2 * step)
                              for dx, dy in ((step, 0.0), (0.0, step))])
        worst = max(worst, np.max(np.abs(J - fd)))
    assert worst <= 1e-7


def test_position_and_jacobian_match_the_sympy_oracle():
    oracle = orc.TendrilOracle(orc.Params())
    for tx, ty in np.vstack((random_thetas(200, 9), [[0.0, 0.0], [1e-9, 0.0]])):
        p_ref, J_ref = oracle.tip((tx, ty))
        assert np.allclose(kin.tip_position(S, tx, ty), p_ref, rtol=0, atol=1e-13)
        assert np.allclose(np.array(kin.jacobian(S, tx, ty)).reshape(3, 2), J_ref, rtol=0, atol=1e-13)


def test_bias_acceleration_matches_second_time_derivative_of_position():
    dt = 1e-4

    def theta(t):
        return 0.3 + 0.45 * math.sin(3.0 * t), -0.2 + 0.5 * math.cos(2.0 * t)

    worst = 0.0
    for t in np.linspace(0.0, 3.0, 61):
        tx, ty = theta(t)
        dtx, dty = 1.35 * math.cos(3.0 * t), -1.0 * math.sin(2.0 * t)
        ddtx, ddty = -4.05 * math.sin(3.0 * t), -2.0 * math.cos(2.0 * t)
        p = [np.array(kin.tip_position(S, *theta(t + k * dt))) for k in (-1, 0, 1)]
        accel_fd = (p[2] - 2 * p[1] + p[0]) / dt**2
        J = kin.jacobian(S, tx, ty)
        accel = np.array(kin.jacobian_times(J, ddtx, ddty)) + np.array(kin.bias_acceleration(S, tx, ty, dtx, dty))
        worst = max(worst, np.max(np.abs(accel - accel_fd)))
    assert worst <= 1e-5


def test_bias_acceleration_matches_the_sympy_hessian():
    f_bias = orc.derive()["f_bias"]
    rng = np.random.default_rng(10)
    for (tx, ty), (dtx, dty) in zip(random_thetas(100, 11), rng.normal(0.0, 2.0, (100, 2))):
        assert np.allclose(kin.bias_acceleration(S, tx, ty, dtx, dty), f_bias(tx, ty, dtx, dty, S, 1.0),
                           rtol=1e-10, atol=1e-12)


def test_jacobian_rates_give_the_sympy_kinetic_gradient_and_sum_to_the_bias():
    """m (J θ̇)·(∂J/∂θ_k θ̇) is ∂T/∂θ_k of T = ½ m |J θ̇|² (the oracle differentiates T itself), and
    Σ_k θ̇_k (∂J/∂θ_k θ̇) is the bias acceleration h."""
    from contact.detectors import ObserverTerms, lost_wrench_residual, tip_weight
    from contact.presets import load_preset

    model = load_preset("tendril", "tuned-moving").model
    terms = ObserverTerms(model)
    f_gradient = orc.derive()["f_kinetic_gradient"]
    rng = np.random.default_rng(14)
    thetas = np.vstack([random_thetas(100, 15), [[0.0, 0.0], [1e-9, 0.0], [0.4999, 0.0001]]])
    for (tx, ty), (dtx, dty) in zip(thetas, rng.normal(0.0, 2.0, (len(thetas), 2))):
        J = kin.jacobian(model.s, tx, ty)
        expected = model.m_tip * np.array(f_gradient(tx, ty, dtx, dty, model.s, 1.0), dtype=float)
        _, _, fx, fy = terms.evaluate(0.0, 0.0, tx, ty, dtx, dty, J)
        static_x, static_y = lost_wrench_residual(model.K_b, tip_weight(model), 0.0, 0.0, tx, ty, J)
        gradient = (fx - static_x + model.B * dtx, fy - static_y + model.B * dty)
        assert np.allclose(gradient, expected, rtol=1e-9, atol=1e-14)
        along_x, along_y = kin.jacobian_rates(S, tx, ty, dtx, dty)
        bias = dtx * np.array(along_x) + dty * np.array(along_y)
        assert np.allclose(bias, kin.bias_acceleration(S, tx, ty, dtx, dty), rtol=1e-12, atol=1e-15)


def test_inertia_and_unobservable_direction():
    for tx, ty in random_thetas(100, 12):
        J = np.array(kin.jacobian(S, tx, ty)).reshape(3, 2)
        M11, M12, M22 = kin.inertia(M_TIP, S, tx, ty)
        assert np.allclose([[M11, M12], [M12, M22]], M_TIP * J.T @ J, rtol=1e-14, atol=0)
        assert M11 > 0 and M11 * M22 - M12 * M12 > 0
        n = np.array(kin.unobservable_direction(S, tx, ty))
        assert np.linalg.norm(n) == pytest.approx(1.0, abs=1e-15)
        assert np.max(np.abs(J.T @ n)) <= 1e-15


def test_array_kinematics_equal_the_scalar_ones():
    thetas = random_thetas(500, 13)
    J = kin.jacobian_array(S, thetas[:, 0], thetas[:, 1])
    p = kin.tip_position_array(S, thetas[:, 0], thetas[:, 1])
    rates = np.random.default_rng(16).normal(0.0, 2.0, thetas.shape)
    along_x, along_y = kin.jacobian_rates_array(S, thetas[:, 0], thetas[:, 1], rates[:, 0], rates[:, 1])
    for k, (tx, ty) in enumerate(thetas):
        assert tuple(c[k] for c in J) == pytest.approx(kin.jacobian(S, tx, ty), rel=1e-15, abs=1e-18)
        assert tuple(c[k] for c in p) == pytest.approx(kin.tip_position(S, tx, ty), rel=1e-15, abs=1e-18)
        scalar_x, scalar_y = kin.jacobian_rates(S, tx, ty, *rates[k])
        assert tuple(c[k] for c in along_x + along_y) == pytest.approx(scalar_x + scalar_y, rel=1e-15, abs=1e-18)
