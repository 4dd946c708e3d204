"""The arm DUT's estimator and its `torque`, `torque_rate` and `mo` detectors (contact/arm_detectors.py): q̂ = θ − τ_J/K_J
and τ_ext = τ_g(q̂) − τ_meas on the plant FMU at rest and under a known force, the bias tracker that takes out a
sensor offset but not a contact, lost samples, the torque rate of a known ramp, and the momentum observer on the
plant driven through free motion by a PD and then pushed: silent before, J_cᵀF after, with the sensors' errors."""
from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from contact.arm_detectors import BIAS_TIME, ArmEstimator  # noqa: E402
from contact.arm_model import FOREARM, ArmKinematics  # noqa: E402
from contact.detectors import DETECTORS, build_detectors  # noqa: E402
from contact.presets import load_preset  # noqa: E402
from plant_rows import plant_rows  # noqa: E402

PRESET = replace(load_preset("arm", "paper2"), thresholds={"torque": 0.05, "torque_rate": 2.0, "mo": 0.15})
MODEL = PRESET.model
JOINTS = range(1, 5)
NAMES = [f"theta_{i}" for i in JOINTS] + [f"tau_J_{i}" for i in JOINTS] + [f"q_{i}" for i in JOINTS]


def run_estimator(rows, offsets=(0.0, 0.0, 0.0, 0.0), in_contact=lambda n: False):
    estimator, detectors = ArmEstimator(PRESET), build_detectors(PRESET)
    outputs, residuals = [], []
    for n, row in enumerate(rows):
        state = estimator.update(n * 1e-3, list(row[4:8] + np.asarray(offsets)), list(row[0:4]), in_contact(n))
        outputs.append([detector.update(state) for detector in detectors.values()])
        residuals.append(np.array(state.residual) if state.valid else np.full(4, math.nan))
    return np.array(outputs), np.array(residuals), estimator


def test_the_arm_registers_its_own_detectors():
    assert set(DETECTORS["arm"]) == {"torque", "torque_rate", "mo"}
    assert list(build_detectors(PRESET)) == ["torque", "torque_rate", "mo"]


@pytest.mark.parametrize("q0", [(0.3, 0.0, 0.0, 0.5), (-0.7, 0.4, 1.1, -0.9), (1.2, -0.5, 0.3, 1.5)])
def test_at_rest_the_link_angles_are_recovered_and_nothing_is_external(built_fmus, q0):
    from harness.plant import find_fmu

    hold = ArmKinematics(MODEL).gravity_torques(q0)          # motor torques that keep the arm where it starts
    params = {f"q_start_{i}": v for i, v in zip(JOINTS, q0)}
    rows = plant_rows(find_fmu("Arm", 3), params, {f"tau_m_{i}": hold[i - 1] for i in JOINTS}, 200, NAMES)
    outputs, residuals, estimator = run_estimator(rows)
    assert np.abs(estimator.state.link_angles - rows[-1, 8:12]).max() < 1e-12
    assert np.abs(estimator.state.external_torques).max() < 1e-9
    assert np.nanmax(outputs[PRESET.settings.warmup + 1:, 0]) < 1e-9


def test_a_force_held_on_the_forearm_is_its_jacobian_transpose_and_trips_the_torque_test(built_fmus):
    """A 3 N force from 0.5 s on the braked, well-damped arm: the residual settles at J_cᵀF (the sign of MODELS.md
    §4c: τ_ext = J_cᵀF), the bias tracker frozen by the caller while in contact."""
    from harness.plant import find_fmu

    q0, along, around = (0.2, 0.3, -0.4, 1.0), 0.15, -0.3
    direction = np.array([0.5, -0.2, 0.84])
    direction /= np.linalg.norm(direction)
    inputs = {"pulse_2_onset": 0.5, "pulse_2_duration": 1.5, "pulse_2_peak": 3.0, "pulse_2_shape": 1.0,
              "pulse_2_along": along, "pulse_2_around": around, **{f"brake_{i}": 1.0 for i in JOINTS},
              **{f"pulse_2_dir_{a}": c for a, c in zip("xyz", direction)}}
    params = {**{f"q_start_{i}": v for i, v in zip(JOINTS, q0)}, **{f"D_J_{i}": 3.0 for i in JOINTS}}
    rows = plant_rows(find_fmu("Arm", 3), params, inputs, 1800, NAMES)
    outputs, residuals, _ = run_estimator(rows, in_contact=lambda n: n >= 500)
    kinematics = ArmKinematics(MODEL)
    local = [MODEL.link_radius * math.cos(around), -along, MODEL.link_radius * math.sin(around)]
    expected = kinematics.point_jacobian(rows[1700, 8:12], FOREARM, local).T @ (3.0 * direction)
    assert np.abs(residuals[1700] - expected).max() < 2e-3
    assert np.nanmax(outputs[100:499, 0]) < 0.01 < 0.05 < outputs[1700, 0]
    onset = np.flatnonzero(outputs[:, 0] > 0.05)[0]
    assert 500 <= onset <= 520                                 # the torque test trips within 20 ms of the push


def test_the_bias_tracker_takes_out_a_sensor_offset_but_not_a_contact():
    """Still arm, ideal readings: an offset of 0.2 N·m on joint 4 (the size of 2.5 % FS non-linearity) fades with
    the tracker's time constant; the same step while the caller says "in contact" stays."""
    q = np.array([0.0, 0.0, 0.0, 0.5 * math.pi])
    gravity = ArmKinematics(MODEL).gravity_torques(q)
    theta = q + gravity / np.array(MODEL.K_J)
    rows = np.tile(np.concatenate([theta, gravity, q]), (6000, 1))
    rows[1000:, 7] += 0.2                                      # τ_meas,4 steps up at 1 s
    free, free_residuals, _ = run_estimator(rows)
    held, held_residuals, _ = run_estimator(rows, in_contact=lambda n: n >= 1000)
    assert free_residuals[1001, 3] == pytest.approx(-0.2, rel=0.01)
    decay = abs(free_residuals[1000 + int(BIAS_TIME * 1000), 3]) / 0.2
    assert decay == pytest.approx(math.exp(-1.0), rel=0.01)
    assert np.nanmax(free[4000:, 0]) < 0.01                     # 6 time constants later: no contact
    assert held_residuals[-1, 3] == pytest.approx(-0.2, abs=1e-4) and held[-1, 0] > 0.05   # (q̂ moves with τ too)


def test_lost_samples_give_no_output_and_a_long_gap_restarts_the_filters():
    q = np.array([0.1, 0.2, 0.3, 0.4])
    gravity = ArmKinematics(MODEL).gravity_torques(q)
    estimator, detectors = ArmEstimator(PRESET), build_detectors(PRESET)
    row = (list(gravity), list(q + gravity / np.array(MODEL.K_J)))
    for n in range(100):
        state = estimator.update(n * 1e-3, *row)
    assert state.settled and detectors["torque"].update(state) < 1e-9
    state = estimator.update(0.1, None, row[1])
    assert not state.valid and math.isnan(detectors["torque"].update(state))
    state = estimator.update(0.101, [math.nan, *row[0][1:]], row[1])
    assert not state.valid
    assert estimator.update(0.102, *row).settled                # a short gap is bridged
    for n in range(PRESET.settings.bridge + 1):
        estimator.update(0.2 + n * 1e-3, None, None)
    state = estimator.update(0.3, *row)
    assert state.valid and not state.settled                    # a long one restarts the warm-up
    assert math.isnan(detectors["torque_rate"].update(state))


def test_the_torque_rate_of_a_ramp_is_its_slope():
    slope = 3.0                                                 # N·m/s on joint 2 from 0.2 s
    q = np.array([0.0, 0.0, 0.0, 0.0])
    gravity = ArmKinematics(MODEL).gravity_torques(q)
    rows = np.tile(np.concatenate([q + gravity / np.array(MODEL.K_J), gravity, q]), (800, 1))
    rows[200:, 5] += slope * 1e-3 * np.arange(600)
    outputs, _, _ = run_estimator(rows)
    assert outputs[150, 1] < 1e-9
    assert outputs[700, 1] == pytest.approx(slope, rel=1e-6)    # the filters pass a ramp's slope unchanged
    assert outputs[205, 1] < slope                              # ... after their delay


PUSH = {"onset": 3.0, "duration": 0.5, "peak": 3.0, "along": 0.2, "around": 0.2, "direction": (0.0, 0.0, 1.0)}


@pytest.fixture(scope="module")
def driven(built_fmus):
    """The plant moved by MODELS.md §4c's PD with gravity compensation along a smooth four-joint trajectory, pushed
    on the forearm at 3 s: rows of θ, τ_J, q (ideal)."""
    from harness.plant import Plant, find_fmu

    kinematics, stiffness = ArmKinematics(MODEL), np.array(MODEL.K_J)
    gains, damping = np.array([2000.0, 2000.0, 800.0, 800.0]), np.array([8.9, 8.9, 4.0, 4.0])
    q0, frequency = np.array([0.3, 0.2, -0.3, 1.0]), np.array([0.3, 0.23, 0.37, 0.41])
    pulse = {"pulse_2_onset": PUSH["onset"], "pulse_2_duration": PUSH["duration"], "pulse_2_peak": PUSH["peak"],
             "pulse_2_shape": 1.0, "pulse_2_along": PUSH["along"], "pulse_2_around": PUSH["around"],
             **{f"pulse_2_dir_{a}": c for a, c in zip("xyz", PUSH["direction"])}}
    rows = []
    with Plant(find_fmu("Arm", 3)) as plant:
        plant.set_parameters({f"q_start_{i}": v for i, v in zip(JOINTS, q0)})
        plant.set_inputs(pulse)
        plant.initialize(0.0)
        for n in range(3600):
            t, ramp = n * 1e-3, 1.0 - math.exp(-n * 1e-3 / 0.3)
            target = q0 + 0.3 * ramp * np.sin(2 * np.pi * frequency * t)
            rate = 0.3 * ramp * 2 * np.pi * frequency * np.cos(2 * np.pi * frequency * t)
            gravity = kinematics.gravity_torques(target)
            theta = np.array([plant.get(f"theta_{i}") for i in JOINTS])
            theta_rate = np.array([plant.get(f"dtheta_{i}") for i in JOINTS])
            command = gravity + gains * (target + gravity / stiffness - theta) + damping * (rate - theta_rate)
            plant.set_inputs({f"tau_m_{i}": float(command[i - 1]) for i in JOINTS})
            plant.do_step(t, 1e-3)
            rows.append([plant.get(name) for name in NAMES])
    return np.array(rows)


def _sensed(rows, seed: int) -> np.ndarray:
    """fixtures/sensors/arm.toml's torque sensors and encoders, restated: 2.5 % FS non-linearity, half an LSB of
    noise, the LSB; 2^17 counts a revolution."""
    generator = np.random.default_rng(seed)
    full_scale, lsb = np.array([12.5, 10.5, 4.5, 4.5]), np.array(MODEL.torque_lsb)
    count = 2.0 * math.pi / 2 ** 17
    x = rows[:, 4:8] / full_scale
    torque = rows[:, 4:8] + 0.025 * full_scale * (1.5 * math.sqrt(3.0)) * x * (x * x - 1.0) \
        + generator.normal(0.0, lsb / 2, rows[:, 4:8].shape)
    out = rows.copy()
    out[:, 4:8] = np.round(torque / lsb) * lsb
    out[:, 0:4] = np.round(rows[:, 0:4] / count) * count
    return out


def test_the_momentum_observer_is_silent_in_free_motion_and_reads_the_push(driven):
    onset = int(PUSH["onset"] * 1000)
    outputs, _, estimator = run_estimator(driven, in_contact=lambda n: n >= onset)
    observer = build_detectors(PRESET)["mo"]                                  # the run's observer, again
    estimator = ArmEstimator(PRESET)
    residual_at = {}
    for n, row in enumerate(driven):
        observer.update(estimator.update(n * 1e-3, list(row[4:8]), list(row[0:4]), n >= onset))
        if n in (onset + 200, onset + 450):
            residual_at[n] = np.array(observer.residual)
    assert np.nanmax(outputs[100:onset, 2]) < 0.03                           # free motion: nothing external
    local = [MODEL.link_radius * math.cos(PUSH["around"]), -PUSH["along"], MODEL.link_radius * math.sin(PUSH["around"])]
    force = PUSH["peak"] * np.array(PUSH["direction"])
    for n, residual in residual_at.items():
        expected = ArmKinematics(MODEL).point_jacobian(driven[n, 8:12], FOREARM, local).T @ force
        assert np.abs(residual - expected).max() < 0.05 * np.abs(expected).max()
    # MODELS.md §6: a step of A against ε is seen after −ln(1 − ε/A)/K_O, plus the filters' delay (about 10 ms)
    step = np.abs(ArmKinematics(MODEL).point_jacobian(driven[onset, 8:12], FOREARM, local).T @ force).max()
    latency = (np.flatnonzero(outputs[onset:, 2] > PRESET.thresholds["mo"])[0]) * 1e-3
    expected_latency = -math.log(1.0 - PRESET.thresholds["mo"] / step) / PRESET.settings.mo_gain
    assert expected_latency < latency < expected_latency + 0.015


def test_the_momentum_observer_holds_its_threshold_through_the_sensors_errors(driven):
    onset = int(PUSH["onset"] * 1000)
    for seed in (1, 2, 3):
        outputs, _, _ = run_estimator(_sensed(driven, seed), in_contact=lambda n: n >= onset)
        free, pushed = outputs[100:onset - 1, 2], outputs[onset + 100:onset + 490, 2]
        assert np.nanmax(free) < PRESET.thresholds["mo"] < np.nanmin(pushed)
        assert np.nanmax(outputs[100:onset - 1, 0]) > 0.05     # while the static torque test, in motion, cannot tell
