"""contact.stiffness: paper 2 §4.2's object stiffness (eqs. 11, 13; Tables 1 and 2; MODELS.md §4c, §5) and the
online estimator over a synthetic, quantised contact transition."""
from __future__ import annotations

import math

import numpy as np
import pytest

from contact.stiffness import (MATERIAL_CLASSES, StiffnessEstimator, StiffnessModel, estimate_stiffness,
                               link_stiffness, object_stiffness, resolution_error, safe_total_stiffness,
                               total_stiffness)

OBJECTS = ("sponge", "rubber_sponge", "rubber", "wood")
TABLE_1_DELTA_THETA = dict(zip(OBJECTS, (39.53e-4, 10.82e-4, 4.12e-4, 3.84e-4)))       # rad
TABLE_1_DELTA_TAU = dict(zip(OBJECTS, (2.98e-2, 3.0e-2, 2.79e-2, 2.92e-2)))            # N·m
TABLE_2_K_I = dict(zip(OBJECTS, (260.84, 959.3, 2343.78, 2469.04)))                   # N/m
TABLE_2_K_O = dict(zip(OBJECTS, (282.04, 1325.92, 7223.94, 8562.90)))                 # N/m
PAPER_K_R = 3468.6                                                                      # N/m, §4.2
ALUMINIUM_DELTA_TAU, ALUMINIUM_DELTA_THETA = 0.0293, 2.758e-4
K_R = 106.2                  # N·m/rad
LEVER = 0.175                # m
TORQUE_LSB = 4.31e-3         # N·m
ANGLE_LSB = 2 * math.pi / 2**17
TRUE_K_O = {"sponge": 282.0, "rubber_sponge": 1326.0, "rubber": 7224.0, "wood": 8563.0, "aluminium": 1.0e6}


def test_material_classes_keep_the_bus_contract_order():
    assert MATERIAL_CLASSES == ("sponge", "rubber_sponge", "rubber", "wood", "aluminium", "rigid", "unknown")


# --- Paper 2's numbers (MODELS.md §5) -------------------------------------------------------------------------

@pytest.mark.parametrize("name", OBJECTS)
def test_table_2_object_stiffness_follows_from_its_printed_total_stiffness(name):
    assert object_stiffness(TABLE_2_K_I[name], PAPER_K_R) == pytest.approx(TABLE_2_K_O[name], rel=1e-3)


def test_link_stiffness_from_the_aluminium_trial():
    k_r = total_stiffness(ALUMINIUM_DELTA_TAU, ALUMINIUM_DELTA_THETA, LEVER)    # k_o ≈ ∞: all of it is the link
    assert k_r == pytest.approx(3468.9, abs=0.05)
    assert k_r == pytest.approx(PAPER_K_R, rel=1e-3)
    assert total_stiffness(ALUMINIUM_DELTA_TAU, 2.7583e-4, LEVER) == pytest.approx(PAPER_K_R, abs=0.1)
    printed_factors = ALUMINIUM_DELTA_TAU / (LEVER * ALUMINIUM_DELTA_THETA * 0.1776 * 0.986)
    assert printed_factors == pytest.approx(3466.7, abs=0.1)
    assert link_stiffness(K_R, LEVER) == pytest.approx(PAPER_K_R, rel=1e-3)       # K_r = 106.2 stores it


def test_eq_11_at_0_175_m_falls_6_percent_below_the_printed_k_i_for_three_objects():
    computed = {name: total_stiffness(TABLE_1_DELTA_TAU[name], TABLE_1_DELTA_THETA[name], 0.175) for name in OBJECTS}
    assert [computed[name] for name in OBJECTS] == pytest.approx([246.2, 905.4, 2211.2, 2483.0], abs=0.06)
    ratios = [TABLE_2_K_I[name] / computed[name] for name in OBJECTS]
    assert ratios == pytest.approx([1.0596, 1.0596, 1.0600, 0.9944], abs=1e-4)


def test_eq_11_at_0_170_m_reproduces_the_first_three_and_wood_fits_neither_lever():
    for name in ("sponge", "rubber_sponge", "rubber"):
        k_i = total_stiffness(TABLE_1_DELTA_TAU[name], TABLE_1_DELTA_THETA[name], 0.170)
        assert k_i == pytest.approx(TABLE_2_K_I[name], rel=3e-4)
    for lever in (0.170, 0.175):
        wood = total_stiffness(TABLE_1_DELTA_TAU["wood"], TABLE_1_DELTA_THETA["wood"], lever)
        assert abs(wood / TABLE_2_K_I["wood"] - 1) > 5e-3
    wood_lever = math.sqrt(TABLE_1_DELTA_TAU["wood"] / (TABLE_2_K_I["wood"] * TABLE_1_DELTA_THETA["wood"]))
    assert wood_lever == pytest.approx(0.1755, abs=1e-4)


def test_object_stiffness_with_everything_at_0_175_m():
    k_r = link_stiffness(K_R, LEVER)
    k_o = [object_stiffness(total_stiffness(TABLE_1_DELTA_TAU[name], TABLE_1_DELTA_THETA[name], LEVER), k_r)
           for name in OBJECTS]
    assert k_o == pytest.approx([265.0, 1225.0, 6100.0, 8738.0], rel=0.01)


@pytest.mark.parametrize("lever", (0.06, 0.175, 0.28))
def test_the_link_thickness_cancels_from_eq_11(lever):
    h = 0.03
    for name in OBJECTS:
        delta_tau, delta_theta = TABLE_1_DELTA_TAU[name], TABLE_1_DELTA_THETA[name]
        r = math.sqrt(lever**2 + h**2)                     # eq. 11's radius of the contact point's path
        phi = math.atan(h / lever)                         # eq. 9
        delta = delta_theta * r * math.cos(phi)            # eq. 10
        paper = delta_tau / (lever * delta_theta * r * math.cos(phi))
        assert paper == pytest.approx((delta_tau / lever) / delta, rel=1e-12)
        assert total_stiffness(delta_tau, delta_theta, lever) == pytest.approx(paper, rel=1e-12)


# --- Classification and confidence ----------------------------------------------------------------------------

def table_1_estimates():
    estimates = {name: estimate_stiffness(TABLE_1_DELTA_TAU[name], TABLE_1_DELTA_THETA[name], LEVER)
                 for name in OBJECTS}
    estimates["rigid"] = estimate_stiffness(ALUMINIUM_DELTA_TAU, ALUMINIUM_DELTA_THETA, LEVER)
    return estimates


def test_table_1_objects_are_called_safe_or_dangerous_with_confidence():
    estimates = table_1_estimates()
    assert [e.dangerous for e in estimates.values()] == [False, False, True, True, True]
    # Wood (k_o ≈ 8.7e3) and rubber (≈ 6.1e3) lie either side of their boundary √(7224·8563) ≈ 7.9e3, 12 % from
    # each, while wood's k_o carries ±39 % (1σ) of resolution error (MODELS.md §5: the 0.03 N·m window is ≈ 7 LSB
    # and wood's deflection ≈ 8 counts, times the 3.5× conditioning): these exact Table-1 numbers read "wood", but
    # a measurement of either could read as the other.
    assert [e.material for e in estimates.values()] == ["sponge", "rubber_sponge", "rubber", "wood", "rigid"]
    assert all(e.confidence > 0.9 for e in estimates.values())
    assert estimates["rigid"].k_o == math.inf and estimates["rigid"].k_o_error == math.inf


def test_the_call_is_made_on_k_i_at_the_k_i_equivalent_of_the_threshold():
    k_r = link_stiffness(K_R, LEVER)
    threshold = safe_total_stiffness(3.1e3, k_r)
    assert threshold == pytest.approx(1636.0, abs=1.0)
    assert object_stiffness(threshold, k_r) == pytest.approx(3.1e3, rel=1e-12)
    delta_tau = 0.03
    below = estimate_stiffness(delta_tau, delta_tau / (LEVER**2 * threshold * 0.99), LEVER)
    above = estimate_stiffness(delta_tau, delta_tau / (LEVER**2 * threshold * 1.01), LEVER)
    assert not below.dangerous and above.dangerous
    assert below.confidence < 0.6 and above.confidence < 0.6           # 1 % from the threshold is a coin flip


def test_wood_k_o_is_worse_conditioned_than_sponge():
    estimates = table_1_estimates()
    sponge, wood = estimates["sponge"], estimates["wood"]
    for e in (sponge, wood):
        assert e.k_o_error == pytest.approx(e.k_i_error * e.k_r / (e.k_r - e.k_i), rel=1e-12)
    conditioning_ratio = (wood.k_r / (wood.k_r - wood.k_i)) / (sponge.k_r / (sponge.k_r - sponge.k_i))
    assert conditioning_ratio == pytest.approx(3.26, abs=0.02)
    assert wood.k_o_error / sponge.k_o_error == pytest.approx(
        conditioning_ratio * wood.k_i_error / sponge.k_i_error, rel=1e-12)
    assert wood.k_o_error / sponge.k_o_error > 3.0
    assert wood.k_o_error > 0.3 > 0.1 > sponge.k_o_error
    assert wood.k_o_confidence < 0.999 < 0.999999 < sponge.k_o_confidence
    assert wood.k_o_confidence < wood.confidence


def test_resolution_error_is_uniform_quantisation_plus_an_equal_dither_per_reading():
    per_difference = math.sqrt(2 * 2 / 12)                  # two readings, each LSB²/12 + an equal dither
    window_only = resolution_error(0.03, 1.0, TORQUE_LSB, ANGLE_LSB)
    assert window_only == pytest.approx(per_difference * TORQUE_LSB / 0.03, rel=1e-4)      # ≈ 7 LSB wide
    eight_counts = resolution_error(1e9, 8 * ANGLE_LSB, TORQUE_LSB, ANGLE_LSB)
    assert eight_counts == pytest.approx(per_difference / 8, rel=1e-9)
    both = resolution_error(0.03, 8 * ANGLE_LSB, TORQUE_LSB, ANGLE_LSB)
    assert both == pytest.approx(math.hypot(window_only, eight_counts), rel=1e-4)


# --- The online estimator -------------------------------------------------------------------------------------

def quantised(values: np.ndarray, lsb: float, rng: np.random.Generator) -> np.ndarray:
    """Readings with half-LSB uniform dither, rounded to the LSB."""
    return lsb * np.round(values / lsb + rng.uniform(-0.5, 0.5, values.shape))


def contact_transition(k_o: float, speed: float, seed: int, lever: float = LEVER, contact_time: float = 0.05,
                       peak_torque: float = 0.12, rate: float = 1000.0):
    """Joint 4 at constant speed [rad/s] meets an object k_o through the link k_r = K_r/P_C²; the sensors read
    τ_ext = K_series·P_C²·(θ − θ_contact) and θ through their LSBs."""
    k_r = K_R / lever**2
    torque_per_radian = k_o * k_r / (k_o + k_r) * lever**2
    samples = int((contact_time + peak_torque / (torque_per_radian * speed)) * rate) + 5
    t = np.arange(samples) / rate
    theta = 0.3 + speed * t
    tau = torque_per_radian * np.maximum(theta - (0.3 + speed * contact_time), 0.0)
    rng = np.random.default_rng(seed)
    return t, quantised(tau, TORQUE_LSB, rng), quantised(theta, ANGLE_LSB, rng)


def feed(estimator, t, tau, theta, lever=None):
    """(sample index, estimate) of every estimate the estimator returns."""
    return [(k, e) for k in range(len(t))
            if (e := estimator.update(float(t[k]), float(tau[k]), float(theta[k]), lever)) is not None]


# The speeds keep 35–85 samples between the levels; at 0.1 rad/s rubber would cross them in 4.
SPEEDS = {"sponge": 0.1, "rubber_sponge": 0.02, "rubber": 0.005, "wood": 0.005, "aluminium": 0.005}


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("name", list(SPEEDS))
def test_estimator_recovers_each_material_from_a_quantised_transition(name, seed):
    k_o = TRUE_K_O[name]
    t, tau, theta = contact_transition(k_o, SPEEDS[name], seed)
    estimates = feed(StiffnessEstimator(), t, tau, theta)
    assert len(estimates) == 1
    _, estimate = estimates[0]
    k_r = K_R / LEVER**2
    assert estimate.k_r == pytest.approx(k_r) and estimate.lever == LEVER
    assert estimate.k_i == pytest.approx(k_o * k_r / (k_o + k_r), rel=0.15)
    assert estimate.dangerous == (k_o >= 3.1e3)
    if name in ("sponge", "rubber_sponge", "rubber"):
        assert estimate.k_o == pytest.approx(k_o, rel=0.25)
    if name in ("sponge", "rubber_sponge"):
        assert estimate.material == name
    assert 0.05 < estimate.t_low < estimate.t_high


def test_estimator_picks_the_samples_nearest_each_level():
    tau = [0.0, 0.01, 0.019, 0.024, 0.04, 0.049, 0.053, 0.06, 0.08]
    theta = [1e-4 * k for k in range(len(tau))]
    estimator = StiffnessEstimator()
    returned = [estimator.update(1e-3 * k, tau[k], theta[k]) for k in range(len(tau))]
    # 0.053 is farther above τ_high than 0.049 is below it, but less than one LSB beyond: 0.049 is final at 0.06
    assert [e is not None for e in returned] == [False] * 7 + [True, False]
    estimate = returned[7]
    assert estimate.delta_tau == pytest.approx(0.049 - 0.019)
    assert estimate.delta_theta == pytest.approx(3e-4)
    assert (estimate.t_low, estimate.t_high) == pytest.approx((2e-3, 5e-3))
    assert estimator.estimate is estimate and estimator.reason is None and estimator.material == estimate.material


def test_a_quantised_torque_holding_on_a_level_is_averaged_over_its_run():
    tau = [0.0, 0.02, 0.02, 0.02, 0.03, 0.04, 0.05, 0.05, 0.05, 0.052, 0.06]
    theta = [1e-4 * k for k in range(len(tau))]
    estimator = StiffnessEstimator()
    estimates = feed(estimator, [1e-3 * k for k in range(len(tau))], tau, theta)
    assert [k for k, _ in estimates] == [10]
    estimate = estimates[0][1]
    assert estimate.delta_theta == pytest.approx(7e-4 - 2e-4)          # runs centred on samples 2 and 7
    assert (estimate.t_low, estimate.t_high) == pytest.approx((2e-3, 7e-3))


def test_a_torque_falling_back_after_tau_high_ends_the_transition():
    tau = [0.0, 0.02, 0.035, 0.0505, 0.0503, 0.04, 0.0]
    estimator = StiffnessEstimator()
    returned = [estimator.update(1e-3 * k, tau[k], 1e-4 * k) for k in range(len(tau))]
    assert [e is not None for e in returned] == [False] * 6 + [True]
    assert returned[-1].delta_tau == pytest.approx(0.0503 - 0.02)       # 0.0503, after the crossing, is nearer
    assert returned[-1].delta_theta == pytest.approx(3e-4)


def test_estimator_estimates_once_per_contact_until_reset():
    t, tau, theta = contact_transition(TRUE_K_O["sponge"], SPEEDS["sponge"], seed=1)
    twice = (np.concatenate([t, t + t[-1] + 1e-3]), np.concatenate([tau, tau]), np.concatenate([theta, theta]))
    estimator = StiffnessEstimator()
    assert len(feed(estimator, *twice)) == 1
    estimator.reset()
    assert estimator.estimate is None and estimator.material == "unknown"
    first = feed(estimator, t, tau, theta)
    estimator.reset()
    second = feed(estimator, t, tau, theta)
    assert len(first) == len(second) == 1 and first[0][1] == second[0][1]


def test_an_impact_too_fast_to_resolve_is_refused_with_a_reason():
    t, tau, theta = contact_transition(TRUE_K_O["aluminium"], speed=2.0, seed=0)
    estimator = StiffnessEstimator()
    assert feed(estimator, t, tau, theta) == []
    assert estimator.estimate is None and estimator.material == "unknown"
    assert "one sample" in estimator.reason and "too fast" in estimator.reason
    estimator.reset()
    assert estimator.reason is None
    assert len(feed(estimator, *contact_transition(TRUE_K_O["rubber"], SPEEDS["rubber"], seed=0))) == 1


def test_a_joint_that_does_not_advance_is_refused():
    tau = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07]
    estimator = StiffnessEstimator()
    assert feed(estimator, [1e-3 * k for k in range(len(tau))], tau, [0.5] * len(tau)) == []
    assert "Δθ" in estimator.reason and estimator.estimate is None


def test_lost_frames_do_not_corrupt_the_estimate():
    t, tau, theta = contact_transition(TRUE_K_O["rubber_sponge"], SPEEDS["rubber_sponge"], seed=2)
    lost = np.zeros(len(t), dtype=bool)
    lost[3::7] = lost[5::11] = lost[8::13] = True
    tau_lost, theta_lost, t_lost = tau.copy(), theta.copy(), t.copy()
    tau_lost[3::7] = math.nan
    theta_lost[5::11] = math.nan
    t_lost[8::13] = math.nan
    with_gaps = feed(StiffnessEstimator(), t_lost, tau_lost, theta_lost)
    without = feed(StiffnessEstimator(), t[~lost], tau[~lost], theta[~lost])
    assert len(with_gaps) == 1 and with_gaps[0][1] == without[0][1]
    assert with_gaps[0][1].k_o == pytest.approx(TRUE_K_O["rubber_sponge"], rel=0.25)


def test_the_estimate_pairs_k_r_with_the_measured_lever():
    lever = 0.17
    t, tau, theta = contact_transition(TRUE_K_O["sponge"], SPEEDS["sponge"], seed=3, lever=lever)
    estimator = StiffnessEstimator()
    levers = [math.nan] * 40 + [lever] * (len(t) - 40)               # the skin sees nothing before contact
    estimates = [e for k in range(len(t)) if (e := estimator.update(t[k], tau[k], theta[k], levers[k]))]
    assert len(estimates) == 1
    assert estimates[0].lever == pytest.approx(lever) and estimates[0].k_r == pytest.approx(K_R / lever**2)
    assert estimates[0].k_o == pytest.approx(TRUE_K_O["sponge"], rel=0.25)


@pytest.mark.parametrize("lever", (0.0, -0.175, math.inf))
def test_a_lever_that_is_not_a_positive_distance_is_refused(lever):
    with pytest.raises(ValueError, match="lever"):
        StiffnessEstimator().update(0.0, 0.0, 0.3, lever)
    with pytest.raises(ValueError, match="lever"):
        total_stiffness(0.03, 1e-3, lever)
    with pytest.raises(ValueError, match="lever"):
        estimate_stiffness(0.03, 1e-3, lever)


def test_a_model_with_crossed_levels_is_refused():
    with pytest.raises(ValueError, match="tau_high"):
        StiffnessModel(tau_low=0.05, tau_high=0.02)
    with pytest.raises(ValueError, match="materials"):
        StiffnessModel(materials=(("granite", 1e7),))
