"""The arm DUT's estimator and its `torque` and `torque_rate` detectors (contact/arm_detectors.py): q̂ = θ − τ_J/K_J and
τ_ext = τ_g(q̂) − τ_meas on the plant FMU at rest and under a known force, the bias tracker that takes out a sensor
offset but not a contact, lost samples, and the torque rate of a known ramp."""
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

PRESET = replace(load_preset("arm", "paper2"), thresholds={"torque": 0.05, "torque_rate": 2.0})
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
    assert set(DETECTORS["arm"]) == {"torque", "torque_rate"}
    assert list(build_detectors(PRESET)) == ["torque", "torque_rate"]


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
