"""The Tendril detectors (contact.estimation, contact.detectors, contact.offline, contact.presets) against references
computed here or by the sympy-derived oracle (tests/tendril_oracle.py), never by the code under test."""
from __future__ import annotations

import math
from dataclasses import replace
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from contact.detectors import DETECTORS, build_detectors
from contact.estimation import Estimator
from contact.events import EventLogic
from contact.offline import run_offline
from contact.presets import load_preset, preset_file

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:
    sys.path.insert(0, HERE)
import tendril_oracle as orc  # noqa: E402

TS = 1e-3
S, R, M_TIP, EI, B, T0 = 0.931, 0.005, 0.012, 0.158, 6.1e-3, 5.0
K_B = EI / S
ALPHAS = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)
LSB = 25e-6
PAPER = load_preset("tendril", "paper1-tendril-static")
# tuned-moving keeps lw at the static threshold on purpose (it alarms in motion); the synthetic clean runs here
# must raise nothing, so these tests use it with the LW at the motion p99 of the prototype (MODELS.md §4a).
MOVING = replace(load_preset("tendril", "tuned-moving"),
                 thresholds={**load_preset("tendril", "tuned-moving").thresholds, "lw": 0.07})
# tuned-static's settings (no dead time, the MO's residual filter) with thresholds a held tendril's noise could
# reach: its own LVN and LW sit above anything short of a tap's swing, which would leave these tests nothing to check
STATIC = replace(load_preset("tendril", "tuned-static"),
                 thresholds={"lw": 0.006, "lvn": 0.002, "lvn_raw": 0.05, "dim": 0.12, "mo": 0.0075})
UNFILTERED = MOVING.with_settings(filter_stages=0, warmup=0)


# --- helpers: the forward models written out here ------------------------------------------------------------------
def lengths_of(theta: np.ndarray, quantum: float | None = None) -> np.ndarray:
    """dL_i = −R (cos α_i θx + sin α_i θy), optionally quantised like the string encoders."""
    dL = np.column_stack([-R * (math.cos(a) * theta[:, 0] + math.sin(a) * theta[:, 1]) for a in ALPHAS])
    return dL if quantum is None else np.round(dL / quantum) * quantum


def tensions_for(moment: np.ndarray) -> np.ndarray:
    """Minimum-norm tensions T_i = T0 + (2/(3R)) u_iᵀ Q producing the tendon moment Q = R Σ T_i u_i."""
    return np.column_stack([T0 + 2.0 / (3.0 * R) * (math.cos(a) * moment[:, 0] + math.sin(a) * moment[:, 1])
                            for a in ALPHAS])


def run_online(preset, times, dL, T, ids=None, thresholds=None):
    """Feeds every sample through Estimator + detectors (+ one EventLogic each); NaN rows of dL/T are dropouts."""
    estimator = Estimator(preset)
    detectors = {i: DETECTORS["tendril"][i](preset, (thresholds or {}).get(i)) for i in (ids or preset.thresholds)}
    logic = {i: EventLogic.for_detector(d, preset) for i, d in detectors.items()}
    values = {i: np.empty(len(times)) for i in detectors}
    above = {i: np.zeros(len(times), dtype=bool) for i in detectors}
    direction = np.full((len(times), 3), np.nan)
    events = []
    for k, t in enumerate(times):
        state = estimator.update(float(t), None if dL is None else tuple(dL[k]), None if T is None else tuple(T[k]))
        for i, detector in detectors.items():
            values[i][k] = detector.update(state)
            above[i][k] = detector.above
            event = logic[i].update(float(t), detector.value, getattr(detector, "direction", None))
            if event:
                events.append(event)
        if "dim" in detectors:
            direction[k] = detectors["dim"].direction
    events += [e for e in (lg.finish(float(times[-1])) for lg in logic.values()) if e]
    return values, above, direction, events


def oracle_dynamics():
    """Per-unit-mass M(θ) and b(θ, θ̇) (velocity terms and gravity, g = +9.81 z) of the tip point mass."""
    f_dyn = orc.derive()["f_dyn"]
    return lambda tx, ty, dtx, dty: f_dyn(tx, ty, dtx, dty, S, 1.0, 0.0, 0.0, 9.81)


def oracle_position():
    f_kin = orc.derive()["f_kin"]
    return lambda tx, ty: np.array(f_kin(tx, ty, S, 1.0)[0:3])


def oracle_jacobian(tx, ty):
    return np.array(orc.derive()["f_kin"](tx, ty, S, 1.0)[3:9]).reshape(3, 2)


def angle(u, v) -> float:
    u, v = np.asarray(u, float), np.asarray(v, float)
    return math.degrees(math.acos(np.clip(u @ v / (np.linalg.norm(u) * np.linalg.norm(v)), -1.0, 1.0)))


# --- presets -------------------------------------------------------------------------------------------------------
def test_paper_thresholds_load_exactly():
    static = load_preset("tendril", "paper1-tendril-static")
    dynamic = load_preset("tendril", "paper1-tendril-dynamic")
    assert dict(static.thresholds) == {"lw": 0.175, "lvn": 0.05, "lvn_raw": 0.05, "dim": 0.02}
    assert dict(dynamic.thresholds) == {"lw": 0.4, "lvn": 0.5, "lvn_raw": 0.5, "dim": 0.175}
    assert static.model.s == 0.931 and static.model.m_tip == 0.012 and static.model.R == 0.005
    assert static.model.EI == 0.158 and static.model.B == 6.1e-3 and static.model.g == (0.0, 0.0, 9.81)
    assert static.model.T0 == 5.0
    settings = static.settings
    assert (settings.filter_corner, settings.filter_stages, settings.dim_window, settings.sample_time) == (30.0, 2, 10,
                                                                                                         0.001)
    assert settings.filter_coefficient == math.exp(-2 * math.pi * 30.0 * 0.001)
    assert load_preset("tendril", "tuned-moving").settings.mo_gain == 50.0
    assert load_preset("tendril", "tuned-moving").thresholds["dim"] == 0.25


def test_unknown_preset_names_the_file_and_lists_the_presets():
    with pytest.raises(ValueError) as error:
        load_preset("tendril", "paper1-tendril-statc")
    message = str(error.value)
    assert str(preset_file("tendril")) in message and "'paper1-tendril-statc'" in message
    assert "paper1-tendril-static" in message
    with pytest.raises(ValueError, match="unknown robot 'octopus'"):
        load_preset("octopus", "x")


@pytest.mark.parametrize("edit, key", [
    (lambda text: "colour = 1\n" + text, "colour"),
    (lambda text: text.replace("[model]\n", "[model]\nlength = 1.0\n"), "model.length"),
    (lambda text: text.replace("[settings]\n", "[settings]\nwindow = 10\n"), "settings.window"),
    (lambda text: text.replace('[presets.tuned-moving]\n', '[presets.tuned-moving]\ngian = 2.0\n'),
     "presets.tuned-moving.gian"),
    (lambda text: text.replace("dim = 0.25, mo = 0.05", "dim = 0.25, mo = 0.05, dmi = 1.0"),
     "presets.tuned-moving.thresholds.dmi"),
])
def test_unknown_key_names_the_file_and_the_key(tmp_path, edit, key):
    path = tmp_path / "tendril.toml"
    text = preset_file("tendril").read_text()
    assert edit(text) != text
    path.write_text(edit(text))
    with pytest.raises(ValueError) as error:
        load_preset("tendril", "tuned-moving", path)
    message = str(error.value)
    assert message.startswith(f"{path}: {key}:"), message


@pytest.mark.parametrize("edit, key", [
    (lambda text: text.replace("mo_gain = 50.0            #", 'mo_gain = "fast"          #'), "settings.mo_gain"),
    (lambda text: text.replace("dim_window = 10", "dim_window = 2.5"), "settings.dim_window"),
    (lambda text: text.replace("filter_corner = 30.0", "filter_corner = 600.0"), "settings.filter_corner"),
    (lambda text: text.replace("mo_filter_corner = 0.0 ", "mo_filter_corner = 500.0"), "settings.mo_filter_corner"),
    (lambda text: text.replace("mo_filter_corner = 0.0 ", "mo_filter_corner = -1.0"), "settings.mo_filter_corner"),
    (lambda text: text.replace("g = [0.0, 0.0, 9.81]", "g = [0.0, 9.81]"), "model.g"),
    (lambda text: text.replace("m_tip = 0.012", "m_tip = -0.012"), "model.m_tip"),
    (lambda text: text.replace("mo_gain = 50.0\n", "mo_gain = 2000.0\n"), "presets.tuned-moving.mo_gain"),
])
def test_bad_values_name_the_key(tmp_path, edit, key):
    path = tmp_path / "tendril.toml"
    text = preset_file("tendril").read_text()
    assert edit(text) != text
    path.write_text(edit(text))
    with pytest.raises(ValueError, match=re.escape(f"{path}: {key}")):
        load_preset("tendril", "tuned-moving", path)


def test_a_detector_without_a_threshold_in_its_preset_is_an_error():
    with pytest.raises(ValueError, match=r"presets\.paper1-tendril-static\.thresholds has no 'mo'"):
        DETECTORS["tendril"]["mo"](PAPER)
    assert set(build_detectors(PAPER)) == {"lw", "lvn", "lvn_raw", "dim"}


# --- DIM -------------------------------------------------------------------------------------------------------------
def test_dim_is_tip_mass_times_velocity_change_at_the_current_configuration():
    """D3 exactly: m‖Δv_tip‖/(wT_s) with Δv_tip = the change of p's directional derivative at q_n, computed from the
    oracle's p(θ) by central differences, for the rates the samples imply."""
    t = np.arange(2000) * TS
    theta = np.column_stack((0.3 + 0.4 * np.sin(2 * math.pi * 0.7 * t), 0.5 * np.cos(2 * math.pi * 1.1 * t)))
    values, _, direction, _ = run_online(UNFILTERED, t, lengths_of(theta), None, ["dim"])
    p = oracle_position()
    w = UNFILTERED.settings.dim_window
    rate = np.diff(theta, axis=0, prepend=np.nan) / TS
    checked = 0
    for n in range(w + 1, len(t), 7):
        change = rate[n] - rate[n - w]
        step = 1e-6 / np.linalg.norm(change)
        dv = (p(*(theta[n] + step * change)) - p(*(theta[n] - step * change))) / (2 * step)
        expected = M_TIP * np.linalg.norm(dv) / (w * TS)
        assert values["dim"][n] == pytest.approx(expected, rel=1e-7)
        assert angle(direction[n], dv) < 1e-4
        checked += 1
    assert checked > 250 and np.all(np.isnan(values["dim"][:w]))


def test_dim_equals_momentum_change_of_a_hit_from_rest():
    """A tip at rest set moving at t_hit: DIM = m‖v_n − v_{n−w}‖/(wT_s) with v from central time differences of the
    oracle's p(θ(t)); once both rates are after the hit it is 0 (the DIM sees changes of θ̇ only)."""
    hit, w = 300, UNFILTERED.settings.dim_window
    t = np.arange(400) * TS
    omega = np.array([0.8, 0.5])
    theta = np.array([0.3, -0.2]) + np.outer(np.clip(t - hit * TS, 0.0, None), omega)
    values, _, _, _ = run_online(UNFILTERED, t, lengths_of(theta), None, ["dim"])
    p = oracle_position()
    velocity = {n: (p(*theta[n + 1]) - p(*theta[n - 1])) / (2 * TS) for n in range(1, len(t) - 1)}
    for n in range(hit + 1, hit + w):
        assert np.linalg.norm(velocity[n - w]) == 0.0
        expected = M_TIP * np.linalg.norm(velocity[n] - velocity[n - w]) / (w * TS)
        assert values["dim"][n] == pytest.approx(expected, rel=1e-6)
    assert np.all(values["dim"][w:hit + 1] == 0.0)
    assert np.max(values["dim"][hit + w + 1:]) < 1e-9


def simulate_hit(theta0, tensions, direction, peak=2.0, duration=0.005, onset=0.1, end=0.2):
    """The oracle's tip point mass (tension mode, hanging) at rest at theta0, hit by a half-sine tip force pulse."""
    params = orc.Params(actuation=1.0, theta_x_start=theta0[0], theta_y_start=theta0[1])
    inputs = orc.Inputs(T_cmd=list(tensions), pulse_onset=onset, pulse_duration=duration, pulse_peak=peak,
                        pulse_dir=tuple(direction))
    times, result = orc.TendrilOracle(params).simulate(end, TS, inputs)
    return times, np.column_stack((result["theta_x"], result["theta_y"]))


@pytest.mark.parametrize("bend, tensions, hit", [
    ((0.0, 0.0), (T0, T0, T0), (1.0, 0.0, 0.0)),
    ((0.0, 0.0), (T0, T0, T0), (0.0, 1.0, 0.0)),
    ((0.0, 0.0), (T0, T0, T0), (1.0, -1.0, 0.0)),
    ("static", (25.0, 5.0, 5.0), (0.0, 1.0, 0.0)),
    ("static", (25.0, 5.0, 5.0), (-1.0, 1.0, 1.0)),
])
def test_dim_direction_follows_a_lateral_hit(bend, tensions, hit):
    oracle = orc.TendrilOracle(orc.Params(actuation=1.0))
    theta0 = oracle.static_solve(orc.Inputs(T_cmd=list(tensions)), (0.3, 0.0)) if bend == "static" else bend
    times, theta = simulate_hit(theta0, tensions, hit)
    T = np.tile(tensions, (len(times), 1))
    values, _, direction, _ = run_online(MOVING, times, lengths_of(theta), T, ["dim"])
    J = oracle_jacobian(*theta0)
    normal = np.cross(J[:, 0], J[:, 1])
    normal /= np.linalg.norm(normal)
    observable = np.array(hit, float) - (np.array(hit, float) @ normal) * normal
    peak = int(np.nanargmax(values["dim"]))
    assert 0.1 < times[peak] < 0.13 and values["dim"][peak] > MOVING.thresholds["dim"]
    assert angle(direction[peak], observable) < 10.0


# --- MO --------------------------------------------------------------------------------------------------------------
def simulate_torque_step(torque, step_time, end=0.45, substeps=10):
    """Own RK4 of M(θ)θ̈ = R Uᵀ T(t) − K_b θ − B θ̇ − m b(θ, θ̇) + τ_ext(t) (oracle M and b), hanging, from rest at
    θ = 0, with slowly varying tensions T(t) and τ_ext a step at step_time; samples (t, θ, T) at 1 kHz."""
    dyn = oracle_dynamics()

    def tensions(t):
        return np.array([T0 + 3.0 * math.sin(2 * math.pi * 0.5 * t + a) for a in ALPHAS])

    def derivative(t, x):
        m00, m01, m11, b0, b1 = dyn(*x)
        T = tensions(t)
        Q = [R * sum(Ti * f(a) for Ti, a in zip(T, ALPHAS)) for f in (math.cos, math.sin)]
        ext = torque if t >= step_time - 1e-12 else (0.0, 0.0)
        f0 = Q[0] - K_B * x[0] - B * x[2] - M_TIP * b0 + ext[0]
        f1 = Q[1] - K_B * x[1] - B * x[3] - M_TIP * b1 + ext[1]
        a0, a1 = np.linalg.solve(M_TIP * np.array([[m00, m01], [m01, m11]]), [f0, f1])
        return np.array([x[2], x[3], a0, a1])

    count = round(end / TS)
    x = np.zeros(4)
    theta, T = np.empty((count, 2)), np.empty((count, 3))
    h = TS / substeps
    for k in range(count):
        theta[k], T[k] = x[:2], tensions(k * TS)
        for j in range(substeps):
            t = k * TS + j * h
            k1 = derivative(t, x)
            k2 = derivative(t + h / 2, x + h / 2 * k1)
            k3 = derivative(t + h / 2, x + h / 2 * k2)
            k4 = derivative(t + h, x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(count) * TS, theta, T


def low_pass(signal: np.ndarray, a: float, stages: int) -> np.ndarray:
    out = np.array(signal, float)
    for _ in range(stages):
        y = out[0]
        for k, x in enumerate(out):
            y = a * y + (1 - a) * x
            out[k] = y
    return out


@pytest.fixture(scope="module")
def torque_step():
    torque = (0.024, 0.032)                       # A = 0.04 N·m
    return torque, 0.3, simulate_torque_step(torque, 0.3)


@pytest.mark.parametrize("filtered, residual_corner", [(False, 0.0), (True, 0.0), (True, 6.0)])
@pytest.mark.parametrize("ratio", [0.2, 0.5, 0.8])
def test_mo_crosses_threshold_after_the_first_order_latency(torque_step, filtered, residual_corner, ratio):
    """Unfiltered: the crossing comes −ln(1 − ε/A)/K_O after the step, within one sample. Filtered (production: θ,
    θ̇ and the tension moment all through the 2-stage low-pass): r is the ideal A(1 − e^{−K_O t}) through that
    low-pass, so the crossing comes where that filtered curve crosses ε, within one sample. With the residual's own
    filter (`mo_filter_corner`), the output is that curve through two more stages at the residual's corner."""
    torque, step_time, (t, theta, T) = torque_step
    A = math.hypot(*torque)
    preset = MOVING if filtered else MOVING.with_settings(filter_stages=0)
    preset = preset.with_settings(mo_filter_corner=residual_corner)
    settings = preset.settings
    epsilon = ratio * A
    values, above, _, _ = run_online(preset, t, lengths_of(theta), T, ["mo"], {"mo": epsilon})
    r = values["mo"]
    after = t >= step_time - 1e-12
    crossing = t[np.argmax(after & above["mo"])]
    K = settings.mo_gain
    ideal = np.where(after, A * (1 - np.exp(-K * (t - step_time))), 0.0)
    if filtered:
        curve = low_pass(ideal, settings.filter_coefficient, settings.filter_stages)
        if residual_corner:
            curve = low_pass(curve, math.exp(-2 * math.pi * residual_corner * TS), 2)
        expected = t[np.argmax(curve >= epsilon)]
    else:
        expected = step_time - math.log(1 - ratio) / K
    assert abs(crossing - expected) <= TS + 1e-9
    quiet = (t > 0.1) & (t < step_time)
    assert np.max(r[quiet]) < 0.01 * A                          # the model explains the moving robot
    settled = curve[-1] if residual_corner else A               # the slower filter has not settled yet
    assert r[-1] == pytest.approx(settled, rel=0.02)            # r → τ_ext


@pytest.mark.parametrize("filtered", [False, True])
def test_mo_explains_free_motion(filtered):
    """Circumnutation with exact lengths and the oracle's inverse-dynamics tensions: r stays at the discretisation
    level (leaving out ∂T/∂θ alone would give 7e-4 N·m, B θ̇ or gravity ≥ 9e-3 N·m)."""
    t, dL, T = moving_run(quantum=None, noise=0.0)
    preset = MOVING if filtered else MOVING.with_settings(filter_stages=0)
    values, _, _, _ = run_online(preset, t, dL, T, ["mo"])
    assert np.nanmax(values["mo"]) < 1e-4


# --- LW --------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("tensions", [(T0, T0, T0), (25.0, 5.0, 5.0), (4.0, 16.0, 9.0), (12.0, 2.0, 30.0)])
def test_lw_is_zero_in_static_equilibrium(tensions):
    oracle = orc.TendrilOracle(orc.Params(actuation=1.0))
    theta = oracle.static_solve(orc.Inputs(T_cmd=list(tensions)), (0.2, 0.1))
    count = 100
    t = np.arange(count) * TS
    dL = lengths_of(np.tile(theta, (count, 1)))
    values, _, _, _ = run_online(PAPER, t, dL, np.tile(tensions, (count, 1)), ["lw"])
    assert np.max(values["lw"]) < 1e-12
    # with the sensors' quantisation and noise it stays at their level: |R Uᵀ n_T| + K_b |θ quantisation|
    rng = np.random.default_rng(21)
    noisy, _, _, _ = run_online(PAPER, t, lengths_of(np.tile(theta, (count, 1)), LSB),
                                tensions + rng.normal(0.0, 0.05, (count, 3)), ["lw"])
    bound = 4 * R * 0.05 * math.sqrt(1.5) + K_B * (2 / (3 * R)) * 2 * LSB / 2
    assert np.max(noisy["lw"]) < bound


@pytest.mark.parametrize("force", [(0.4, 0.0, 0.0), (0.0, -0.3, 0.1), (0.2, 0.2, -0.5)])
def test_lw_equals_the_moment_of_a_static_tip_force(force):
    from scipy.optimize import root
    tensions = (15.0, 5.0, 8.0)
    oracle = orc.TendrilOracle(orc.Params(actuation=1.0))
    inputs = orc.Inputs(T_cmd=list(tensions))
    F = np.array(force)

    def balance(theta):
        return oracle.static_residual(theta, inputs, [0.0] * 3) + oracle.tip(theta)[1].T @ F

    theta = root(balance, [0.2, 0.0], method="hybr", options={"xtol": 1e-13}).x
    assert np.max(np.abs(balance(theta))) < 1e-12
    count = 30
    values, _, _, _ = run_online(PAPER, np.arange(count) * TS, lengths_of(np.tile(theta, (count, 1))),
                                 np.tile(tensions, (count, 1)), ["lw"])
    moment = np.linalg.norm(oracle.tip(theta)[1].T @ F)
    assert values["lw"] == pytest.approx(np.full(count, moment), rel=1e-9)


# --- online = offline ------------------------------------------------------------------------------------------------
def synthetic_run(seed: int, seconds: float = 20.0, dropouts: bool = False):
    """Circumnutation with taps (velocity kinks), lengths quantised at 25 µm, minimum-norm tensions for the static
    moment plus 0.05 N noise; optionally with NaN dropouts, missing samples and a long gap."""
    rng = np.random.default_rng(seed)
    t = np.arange(round(seconds / TS)) * TS
    phase = 2 * math.pi * 0.25 * t
    theta = 0.9 * np.column_stack((np.cos(phase), np.sin(phase)))
    for onset in rng.uniform(1.0, seconds - 1.0, 8):
        theta += 0.05 * np.clip(t - onset, 0.0, 0.05)[:, None] * rng.normal(size=2)
    dL = lengths_of(theta, LSB)
    T = tensions_for(K_B * theta) + rng.normal(0.0, 0.05, (len(t), 3))
    if not dropouts:
        return t, dL, T
    for start, width in ((2000, 1), (4000, 3), (6000, 10), (8000, 11), (10000, 200)):
        dL[start:start + width] = np.nan
    T[12000:12004, 1] = np.nan
    dL[13000, 2] = np.inf
    keep = np.ones(len(t), bool)
    keep[14000:14002] = keep[16000:16080] = False
    return t[keep], dL[keep], T[keep]


@pytest.mark.parametrize("preset", [MOVING, MOVING.with_settings(mo_filter_corner=6.0)], ids=["mo", "mo-filtered"])
@pytest.mark.parametrize("dropouts", [False, True])
def test_online_and_offline_agree(dropouts, preset):
    t, dL, T = synthetic_run(31, dropouts=dropouts)
    online, _, direction, _ = run_online(preset, t, dL, T)
    offline = run_offline(preset, t, dL, T)
    for detector_id, values in online.items():
        other = offline.values[detector_id]
        assert np.array_equal(np.isnan(values), np.isnan(other)), detector_id
        assert np.nanmax(np.abs(values - other)) <= 1e-12, detector_id       # absolute, in the detector's unit
        assert np.count_nonzero(~np.isnan(values)) > 0.9 * len(t)
    other = offline.directions["dim"]
    assert np.array_equal(np.isnan(direction), np.isnan(other))
    assert np.nanmax(np.abs(direction - other)) <= 1e-12


# --- dropouts --------------------------------------------------------------------------------------------------------
def held_run(seconds=6.0):
    rng = np.random.default_rng(41)
    tensions = (25.0, 5.0, 5.0)
    theta = orc.TendrilOracle(orc.Params(actuation=1.0)).static_solve(orc.Inputs(T_cmd=list(tensions)), (0.3, 0.0))
    t = np.arange(round(seconds / TS)) * TS
    return t, lengths_of(np.tile(theta, (len(t), 1)), LSB), tensions + rng.normal(0.0, 0.05, (len(t), 3))


def moving_run(seconds=6.0, quantum=LSB, noise=0.05):
    """Circumnutation (0.9 rad at 0.25 Hz) with tensions from the oracle's inverse dynamics, 25 µm encoders."""
    dyn = oracle_dynamics()
    t = np.arange(round(seconds / TS)) * TS
    w = 2 * math.pi * 0.25
    theta = 0.9 * np.column_stack((np.cos(w * t), np.sin(w * t)))
    rate = 0.9 * w * np.column_stack((-np.sin(w * t), np.cos(w * t)))
    accel = -w * w * theta
    moment = np.empty_like(theta)
    for k in range(len(t)):
        m00, m01, m11, b0, b1 = dyn(*theta[k], *rate[k])
        inertial = M_TIP * np.array([[m00, m01], [m01, m11]]) @ accel[k] + M_TIP * np.array([b0, b1])
        moment[k] = inertial + K_B * theta[k] + B * rate[k]
    rng = np.random.default_rng(42)
    return t, lengths_of(theta, quantum), tensions_for(moment) + rng.normal(0.0, noise, (len(t), 3))


def inject_dropouts(t, dL, T):
    dL, T = dL.copy(), T.copy()
    for start, width in ((1000, 1), (1500, 2), (2000, 5), (2500, 10), (3000, 11), (3500, 300)):
        dL[start:start + width] = np.nan
    dL[4500, 0] = np.inf
    T[4200:4203] = np.nan
    T[4300:4400, 2] = np.nan
    keep = np.ones(len(t), bool)
    keep[4700:4703] = keep[5000:5060] = False
    return t[keep], dL[keep], T[keep]


@pytest.mark.parametrize("run, preset", [(held_run, STATIC), (moving_run, MOVING)])
def test_dropouts_never_raise_nor_fabricate_detections(run, preset):
    t, dL, T = run()
    clean, clean_above, _, clean_events = run_online(preset, t, dL, T)
    assert not any(a.any() for a in clean_above.values()) and not clean_events     # the premise
    t, dL, T = inject_dropouts(t, dL, T)
    values, above, _, events = run_online(preset, t, dL, T)
    assert not any(a.any() for a in above.values()) and not events
    for detector_id, v in values.items():                        # no output grows past the clean run's
        assert np.nanmax(v) <= 1.1 * np.nanmax(clean[detector_id]) + 1e-12, detector_id
    bad_lengths = ~np.isfinite(dL).all(axis=1)
    for detector_id in ("lvn_raw", "lvn", "dim", "lw", "mo"):
        assert np.all(np.isnan(values[detector_id][bad_lengths]))
    bad_tensions = ~np.isfinite(T).all(axis=1)
    assert np.all(np.isnan(values["lw"][bad_tensions])) and np.all(np.isnan(values["mo"][bad_tensions]))
    for detector_id, v in values.items():                        # each detector comes back
        assert not np.isnan(v[-100:]).any(), detector_id


def test_odd_samples_never_raise():
    estimator = Estimator(MOVING)
    detectors = build_detectors(MOVING)
    samples = [(0.0, (0.0, 0.0, 0.0), (5.0, 5.0, 5.0)), (math.nan, (0.0, 0.0, 0.0), (5.0, 5.0, 5.0)),
               (0.001, None, None), (0.002, (math.inf, 0.0, 0.0), (5.0, -math.inf, 5.0)),
               (0.002, (0.0, 0.0, 0.0), (5.0, 5.0, 5.0)), (0.0015, (0.0, 0.0, 0.0), (5.0, 5.0, 5.0)),
               (math.inf, (0.0, 0.0, 0.0), (5.0, 5.0, 5.0)), (1e9, (1e-3, 0.0, -1e-3), (5.0, 5.0, 5.0)),
               (1e9 + 0.001, (math.nan, math.nan, math.nan), (math.nan, 5.0, 5.0))]
    for t, lengths, tensions in samples:
        state = estimator.update(t, lengths, tensions)
        for detector in detectors.values():
            detector.update(state)
            assert not detector.above


def test_a_preset_may_override_the_model():
    box = load_preset("tendril", "paper1-tendril-box")
    assert box.model.s == 0.215 and box.model.R == load_preset("tendril", "tuned-static").model.R
    assert load_preset("tendril", "tuned-static").model.s == 0.931


def test_an_unknown_model_override_is_named(tmp_path):
    text = (Path(load_preset("tendril", "tuned-static").source).read_text()
            .replace("model = { s = 0.215 }", "model = { length = 0.215 }"))
    path = tmp_path / "tendril.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"presets.paper1-tendril-box.model.length: unknown key"):
        load_preset("tendril", "paper1-tendril-box", path)
