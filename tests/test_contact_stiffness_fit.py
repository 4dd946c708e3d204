"""The link-side stiffness fit (contact/stiffness_fit.py) against the closed-form motion of one elastic joint: a link
of inertia I on a joint spring K_J, its motor turning at constant speed, meets an object of stiffness K_c while the
link still rings from its start. Piecewise, the motion is a line plus a sinusoid, solved here by hand."""
from __future__ import annotations

import math

import numpy as np
import pytest

from contact.stiffness import StiffnessEstimator, StiffnessModel
from contact.stiffness_fit import FitSettings, LinkStiffnessFit

INERTIA = 0.022              # kg·m², the forearm about joint 4 in the material plans' pose
JOINT_STIFFNESS = 106.0      # N·m/rad
LEVER = 0.175                # m
PAPER_LSB = (4.31e-3, 2.0 * math.pi / 2**17)      # N·m, rad: paper 2's torque sensor and encoder


def elastic_joint_contact(object_stiffness: float, speed: float = 0.1, ringing: float = 1.5e-4,
                          contact_angle: float = 0.005, duration: float = 0.6, sample_time: float = 1e-3):
    """(t, motor angle θ, spring torque τ_J, link angle q) of the link on its spring, the motor at θ = v·t: free,
    q = v·t + A·cos ωt, until q reaches q_c; then the line q_p = (K_J·v·t + K_c·q_c)/(K_J + K_c) plus a sinusoid
    at Ω = √((K_J + K_c)/I) matching q and q̇ at the touch. The free ringing's spring torque, K_J·A, stays under
    τ_low (0.02 N·m) as the node's free residual does: the window must not open before the touch."""
    rotational = object_stiffness * LEVER**2
    omega, big_omega = math.sqrt(JOINT_STIFFNESS / INERTIA), math.sqrt((JOINT_STIFFNESS + rotational) / INERTIA)
    t = np.arange(1, round(duration / sample_time) + 1) * sample_time
    fine = np.linspace(0.0, duration, 2_000_001)
    free = speed * fine + ringing * np.cos(omega * fine)
    touch = fine[np.argmax(free >= contact_angle)]
    touch_rate = speed - ringing * omega * math.sin(omega * touch)
    share = JOINT_STIFFNESS / (JOINT_STIFFNESS + rotational)
    line = share * speed * t + (1.0 - share) * contact_angle
    cosine = contact_angle - (share * speed * touch + (1.0 - share) * contact_angle)
    sine = (touch_rate - share * speed) / big_omega
    after = line + cosine * np.cos(big_omega * (t - touch)) + sine * np.sin(big_omega * (t - touch))
    q = np.where(t < touch, speed * t + ringing * np.cos(omega * t), after)
    theta = speed * t
    return t, theta, JOINT_STIFFNESS * (theta - q), q, touch


def quantised(values: np.ndarray, lsb: float, rng: np.random.Generator) -> np.ndarray:
    """A reading to its LSB after a sub-LSB dither (the rig's sensor chain)."""
    return np.round((values + rng.uniform(-0.5, 0.5, values.shape) * lsb) / lsb) * lsb


def new_fit(settings: FitSettings = FitSettings(), torque_lsb: float = PAPER_LSB[0]) -> LinkStiffnessFit:
    return LinkStiffnessFit(lambda q: [INERTIA], 0, JOINT_STIFFNESS,
                            StiffnessModel(joint_stiffness=JOINT_STIFFNESS, torque_lsb=torque_lsb), settings)


def run_fit(fit: LinkStiffnessFit, t, theta, torque, sense: float = 1.0, lever: float | None = LEVER):
    """Feed the samples as the node does (q̂ = θ − τ_J/K_J; no gravity); the first estimate, or None."""
    for time, angle, spring in zip(t, theta, torque):
        link = sense * (angle - spring / JOINT_STIFFNESS)
        estimate = fit.update(time, [link], sense * spring, spring, sense, lever)
        if estimate is not None:
            return estimate
    return None


@pytest.mark.parametrize("material, stiffness", [("sponge", 282.0), ("rubber_sponge", 1326.0), ("rubber", 7224.0),
                                                 ("wood", 8563.0)])
@pytest.mark.parametrize("speed", [0.03, 0.1, 0.25])
def test_exact_readings_give_the_object_stiffness(material, stiffness, speed):
    t, theta, torque, _, _ = elastic_joint_contact(stiffness, speed)
    estimate = run_fit(new_fit(), t, theta, torque)
    assert estimate is not None and estimate.method == "link-fit"
    assert estimate.k_o == pytest.approx(stiffness, rel=0.01)
    assert estimate.material == material
    assert estimate.dangerous == (stiffness > 3.1e3)
    assert estimate.k_i == pytest.approx(1.0 / (1.0 / stiffness + LEVER**2 / JOINT_STIFFNESS), rel=0.01)
    assert estimate.t_high - estimate.t_low >= 0.5 * 2.0 * math.pi * math.sqrt(INERTIA / JOINT_STIFFNESS) - 1e-9


def test_the_ringing_that_misleads_the_two_levels_does_not_mislead_the_fit():
    """Paper 2's two-level estimate reads the spring torque as the contact's, so the link's ringing enters it;
    the fit models it."""
    t, theta, torque, _, _ = elastic_joint_contact(282.0, 0.1)
    two_level = StiffnessEstimator(StiffnessModel(joint_stiffness=JOINT_STIFFNESS, torque_lsb=1e-9))
    paper = next(e for e in (two_level.update(a, b, c, LEVER) for a, b, c in zip(t, torque, theta)) if e)
    fitted = run_fit(new_fit(torque_lsb=1e-9), t, theta, torque)
    assert abs(paper.k_o / 282.0 - 1.0) > 0.25
    assert fitted.k_o == pytest.approx(282.0, rel=0.01)


@pytest.mark.parametrize("stiffness", [282.0, 1326.0, 7224.0])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_at_the_papers_resolution_the_error_it_reports_is_the_error_it_makes(stiffness, seed):
    rng = np.random.default_rng(seed)
    t, theta, torque, _, _ = elastic_joint_contact(stiffness, 0.1)
    estimate = run_fit(new_fit(), t, quantised(theta, PAPER_LSB[1], rng), quantised(torque, PAPER_LSB[0], rng))
    assert estimate is not None
    error = estimate.k_o / stiffness - 1.0
    assert abs(error) < 0.25
    assert abs(error) < 3.0 * estimate.k_o_error and estimate.k_o_error <= 0.05
    assert estimate.confidence > 0.99          # 282 .. 7224 lie far from the 3.1e3 N/m boundary in log k


def test_the_sense_of_motion_and_the_lever_enter_as_they_should():
    t, theta, torque, _, _ = elastic_joint_contact(1326.0, 0.1)
    ahead = run_fit(new_fit(), t, theta, torque)
    backwards = run_fit(new_fit(), t, theta, torque, sense=-1.0)
    assert backwards.k_o == pytest.approx(ahead.k_o, rel=1e-9)
    farther = run_fit(new_fit(), t, theta, torque, lever=2.0 * LEVER)       # the same K_c at twice the lever
    assert farther.k_o == pytest.approx(ahead.k_o / 4.0, rel=1e-9)
    assert farther.k_r == pytest.approx(JOINT_STIFFNESS / (2.0 * LEVER) ** 2)
    assert run_fit(new_fit(), t, theta, torque, lever=None).lever == LEVER     # the model's


def test_a_rise_that_falls_back_starts_over_and_one_estimate_per_contact():
    t, theta, torque, _, touch = elastic_joint_contact(1326.0, 0.1)
    fit = new_fit()
    early = t < touch + 0.03
    assert run_fit(fit, t[early], theta[early], torque[early]) is None and fit.window > 0
    fit.update(t[early][-1] + 1e-3, [0.0], 0.0, 0.0, 1.0)          # the torque falls back: the window closes
    assert fit.window == 0 and fit.best() is None
    later = t >= touch - 0.02
    shifted = run_fit(fit, t[later] + 1.0, theta[later], torque[later])
    assert shifted.k_o == pytest.approx(1326.0, rel=0.01) and shifted.t_low > 1.0
    assert fit.update(5.0, [0.0], 1.0, 1.0, 1.0) is None            # finished until reset
    fit.reset()
    assert fit.estimate is None and not fit.finished


def test_out_of_time_the_best_fit_so_far_carries_its_own_error():
    t, theta, torque, _, touch = elastic_joint_contact(282.0, 0.1)
    fit = new_fit(FitSettings(target_error=0.001))
    assert run_fit(fit, t[t < touch + 0.06], theta[t < touch + 0.06], torque[t < touch + 0.06]) is None
    best = fit.best()
    assert best is not None and best.k_o_error > 0.0 and not fit.finished


def test_a_contact_before_any_sample_below_the_low_level_is_not_fitted():
    """The window must open on a rise; a node starting in contact has no start to integrate from."""
    fit = new_fit()
    for k in range(200):
        assert fit.update(k * 1e-3, [k * 1e-4], 0.1 + k * 1e-3, 0.1 + k * 1e-3, 1.0) is None
    assert fit.window == 0


@pytest.mark.parametrize("settings, message", [(dict(target_error=0.0), "target_error"),
                                                (dict(target_error=1.5), "target_error"),
                                                (dict(min_periods=0.0), "min_periods")])
def test_bad_settings_are_refused_by_name(settings, message):
    with pytest.raises(ValueError, match=message):
        FitSettings(**settings)
    with pytest.raises(ValueError, match="joint_stiffness"):
        LinkStiffnessFit(lambda q: [INERTIA], 0, 0.0)
