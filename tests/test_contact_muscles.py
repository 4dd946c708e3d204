"""The OctArm DUT's model (contact/muscles.py) against the plant it never reads: its inverse statics hold the FMU
where it aims, its momentum observer is silent in free motion and sees a tap when the signals are ideal, and
finding lost pressures compares the pressures with the commands the node sent."""
from __future__ import annotations

import math

import numpy as np
import pytest

from contact.chain import ChainKinematics
from contact.muscles import MuscleStatics, generalized_muscle_force, gravity_force, muscle_lengths
from contact.presets import load_preset
from contact.sensing import DetectorBank
from harness.plant import Plant, find_fmu

PRESET = load_preset("octarm", "tuned-static")
MODEL = PRESET.model
Q_NAMES = [f"{name}_{j}" for j in (1, 2, 3) for name in ("s", "theta_x", "theta_y")]


def _plant_equilibrium(pressures, **params):
    with Plant(find_fmu("OctArm")) as plant:
        plant.set_parameters(params)
        plant.set_inputs({f"p_cmd_{i + 1}": p for i, p in enumerate(pressures)})
        plant.initialize(0.0)
        return np.array([plant.get(name) for name in Q_NAMES])


@pytest.mark.parametrize("bends, lengths", [
    ((0.0,) * 6, (0.36, 0.37, 0.38)),
    ((0.3, -0.1, -0.2, 0.25, 0.4, 0.1), (0.35, 0.36, 0.39)),
    ((-0.5, 0.2, 0.1, -0.3, 0.6, -0.4), (0.37, 0.35, 0.36)),
])
def test_inverse_statics_holds_the_plant_where_it_aims(built_fmus, bends, lengths):
    statics = MuscleStatics(MODEL)
    pressures = statics.pressures(statics.pose(bends, lengths))
    assert all(0.0 < p < MODEL.p_max for p in pressures)
    reached = _plant_equilibrium(pressures)
    assert reached == pytest.approx(statics.pose(bends, lengths), abs=1e-7)
    # the DUT's own balance: its muscles and gravity cancel at the pose
    pose = statics.pose(bends, lengths)
    muscles = generalized_muscle_force(MODEL, pose, [0.0] * 9, pressures)
    gravity = gravity_force(MODEL, ChainKinematics(pose))
    assert max(abs(m + g) for m, g in zip(muscles, gravity)) < 1e-9 < max(abs(m) for m in muscles)


def test_nominal_lengths_give_the_nominal_mean_pressure(built_fmus):
    statics = MuscleStatics(MODEL)
    bends = (0.2, 0.0, -0.1, 0.3, 0.5, -0.2)
    lengths = statics.nominal_lengths(bends)
    pressures = statics.pressures(statics.pose(bends, lengths))
    for j in range(3):
        assert sum(pressures[3 * j: 3 * j + 3]) / 3 == pytest.approx(MODEL.p_nominal, rel=1e-9)
    straight = statics.nominal_lengths((0.0,) * 6)
    assert _plant_equilibrium([MODEL.p_nominal] * 9)[0::3] == pytest.approx(straight, abs=1e-9)


def _swing(pulse_peak: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plant's ideal lengths and pressures while it swings from a bent start (and a tap at 1 s)."""
    start = {"start_in_equilibrium": 0, "theta_x_start_3": 0.3, "theta_y_start_2": -0.2, "s_start_1": 0.36,
             "s_start_2": 0.37, "s_start_3": 0.37}
    with Plant(find_fmu("OctArm")) as plant:
        plant.set_parameters(start)
        plant.set_inputs({**{f"p_cmd_{i}": 3e5 for i in range(1, 10)}, "pulse_3_onset": 1.0,
                          "pulse_3_duration": 0.02, "pulse_3_peak": pulse_peak, "pulse_3_dir_y": 1.0,
                          "pulse_3_dir_x": 0.0})
        plant.initialize(0.0)
        names = [f"dL_{i}" for i in range(1, 10)] + [f"p_{i}" for i in range(1, 10)]
        binding = plant.bind([], names)
        rows = []
        for n in range(1500):
            binding.step(n * 1e-3, 1e-3)
            rows.append(list(binding.outputs))
    rows = np.array(rows)
    return (np.arange(1, 1501) * 1e-3), rows[:, :9], rows[:, 9:]


def test_the_momentum_observer_is_silent_in_free_motion_and_sees_a_tap(built_fmus):
    times, lengths, pressures = _swing(2.0)
    bank = DetectorBank.from_preset("octarm", "tuned-static")
    outputs = []
    for t, L, p in zip(times, lengths, pressures):
        bank.update(round(t * 1e9), list(L), list(p))
        outputs.append(bank.detectors["mo"].value)
    outputs = np.array(outputs)
    swinging, tapped = outputs[(times > 0.2) & (times < 1.0)], outputs[(times >= 1.0) & (times < 1.1)]
    # a violent swing (the distal section let go 0.3 rad from rest): the model explains it but for the filters'
    # lag, a few hundredths of a newton
    assert np.isfinite(swinging).all() and swinging.max() < 0.03
    assert tapped.max() > 20 * swinging.max()
    assert 0.3 * 2.0 < tapped.max() < 2.0                            # the observer's low-pass of a 20 ms tap


def test_the_observers_residual_filter_smooths_r_and_nothing_else(built_fmus):
    """`mo_filter_corner` on the OctArm: r itself is the unfiltered observer's, sample for sample, and the output is
    the distal tip force of r through two first-order stages from zero, F = (J Jᵀ)⁻¹ J r̃ (numpy here)."""
    times, lengths, pressures = _swing(2.0)
    plain, smoothed = DetectorBank(PRESET), DetectorBank(PRESET.with_settings(mo_filter_corner=6.0))
    a = math.exp(-2.0 * math.pi * 6.0 * PRESET.settings.sample_time)
    stages = [np.zeros(9), np.zeros(9)]
    compared = 0
    for t, L, p in zip(times, lengths, pressures):
        for bank in (plain, smoothed):
            bank.update(round(t * 1e9), list(L), list(p))
        output = smoothed.detectors["mo"].value
        if not math.isfinite(output):
            continue
        r = np.array(plain.detectors["mo"].residual)
        assert np.array_equal(r, smoothed.detectors["mo"].residual)
        stages[0] = a * stages[0] + (1 - a) * r
        stages[1] = a * stages[1] + (1 - a) * stages[0]
        J = np.array(plain.state.chain.jacobians[-1])
        force = np.linalg.solve(J @ J.T, J @ stages[1])
        assert output == pytest.approx(np.linalg.norm(force), rel=1e-9, abs=1e-12)
        compared += 1
    assert compared > 1000


def test_lost_pressures_compare_the_pressures_with_the_last_commands():
    bank = DetectorBank.from_preset("octarm", "tuned-static")
    quiet, lengths = [3e5] * 9, [0.07] * 9
    for n in range(80):
        bank.update(n * 1_000_000, lengths, quiet)
        bank.commanded(quiet)
    assert bank.detectors["lp"].value == pytest.approx(0.0, abs=1e-6)
    bank.commanded([3e5] * 6 + [3e5 + 3000.0, 3e5 - 4000.0, 3e5])   # the distal section's commands change
    bank.update(80 * 1_000_000, lengths, quiet)
    assert bank.detectors["lp"].value == pytest.approx(5000.0, rel=1e-9)


def test_lost_pressures_need_a_command_to_compare_with():
    bank = DetectorBank.from_preset("octarm", "tuned-static")
    for n in range(80):
        bank.update(n * 1_000_000, [0.07] * 9, [3e5] * 9)
    assert math.isnan(bank.detectors["lp"].value)


def test_muscle_lengths_follow_the_bend_away_from_each_muscle():
    lengths = muscle_lengths(MODEL, [0.3, 0.1, 0.0, 0.32, 0.0, 0.2, 0.34, -0.1, -0.1])
    assert lengths[:3] == pytest.approx([0.3 - 0.033 * 0.1, 0.3 + 0.033 * 0.05, 0.3 + 0.033 * 0.05])
    assert lengths[3:6] == pytest.approx([0.32, 0.32 - 0.033 * 0.2 * math.sqrt(3) / 2,
                                          0.32 + 0.033 * 0.2 * math.sqrt(3) / 2])


def test_nominal_lengths_converge_for_any_bend():
    """Secant steps from the axial balance, a section stopping when its step vanishes (a converged section once
    divided by a zero change)."""
    import random

    statics, rng = MuscleStatics(MODEL), random.Random(3)
    for _ in range(150):
        bends = [rng.uniform(-1.2, 1.2) for _ in range(6)]
        lengths = statics.nominal_lengths(bends)
        pressures = statics.pressures(statics.pose(bends, lengths))
        means = [sum(pressures[3 * j: 3 * j + 3]) / 3 for j in range(3)]
        assert means == pytest.approx([MODEL.p_nominal] * 3, rel=1e-6), bends
