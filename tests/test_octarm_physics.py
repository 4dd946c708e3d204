"""Physics tests of the OctArm plant FMU (MODELS.md §2, §4b) against tests/octarm_oracle.py, an independent
statement of the equations: statics solved here, eigenfrequencies from the oracle's linearisation, energy with the
gas term, the pressure transient of a contact-driven length change integrated here along the FMU's own lengths."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq, fsolve

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import octarm_oracle as oracle  # noqa: E402
from harness.plant import find_fmu  # noqa: E402
from plant_rows import plant_rows  # noqa: E402

H = 1e-3
P = oracle.Params()
Q_NAMES = [f"{name}_{j}" for j in (1, 2, 3) for name in ("s", "theta_x", "theta_y")]
RATE_NAMES = [f"{name}_{j}" for j in (1, 2, 3) for name in ("ds", "dtheta_x", "dtheta_y")]
PRESSURES = [f"p_{i}" for i in range(1, 10)]
LENGTHS = [f"dL_{i}" for i in range(1, 10)]
TIPS = [f"tip_{j}_{axis}" for j in (1, 2, 3) for axis in ("x", "y", "z")]
TIP_VELOCITIES = [f"tip_{j}_{axis}" for j in (1, 2, 3) for axis in ("vx", "vy", "vz")]
ONE_SECTION = {"sections": 1, "m_1": 0.5, "n_par_1": 1, "g_z": 0.0}
ALL_400 = {f"p_cmd_{i}": 400e3 for i in range(1, 10)}


@pytest.fixture(scope="module", params=[3, 2], ids=["fmi3", "fmi2"])
def octarm(request, built_fmus):
    return find_fmu("OctArm", request.param)


def run(path, params=None, inputs=None, steps=1, names=Q_NAMES, schedule=None):
    """Outputs after initialisation (row 0) and after each 1 ms step; schedule(n) gives inputs set before step n."""
    return plant_rows(path, params, inputs, steps, names, schedule, H)


def axial_root(pressure: float) -> float:
    """The straight muscle's length where p A0 (1 - 3L^2/b^2) = k_m (L - L0): a quadratic's positive root."""
    a, b2 = P.area, P.fiber_length ** 2
    coefficients = [-3.0 * pressure * a / b2, -P.k_m, pressure * a + P.k_m * P.L0]
    return max(np.roots(coefficients).real)


# ---------------------------------------------------------------------------------------------- statics
def test_400_kpa_extends_every_section_to_the_static_root(octarm):
    root = axial_root(400e3)
    assert 0.28 < root / P.L0 - 1.0 < 0.30  # MODELS.md: about 29 % extension
    start = run(octarm, {"g_z": 0.0}, ALL_400)[0]
    assert start[0::3] == pytest.approx([root] * 3, rel=1e-12)
    # From rest length, without the equilibrium start: the dynamics settle on the same root.
    settled = run(octarm, {"g_z": 0.0, "start_in_equilibrium": 0}, ALL_400, steps=6000)[-1]
    assert settled[0::3] == pytest.approx([root] * 3, abs=1e-7)
    assert np.abs(settled[[1, 2, 4, 5, 7, 8]]).max() < 1e-9


def _bend_statics(pressures):
    """One isolated section, g = 0: sum f_i = 0 and sum f_i u_i = 0, unknowns (s, theta_x, theta_y)."""
    one = oracle.Params(sections=1, in_parallel=(1, 1, 1))

    def residual(q):
        return oracle.generalized_muscle_force(np.array(q), np.zeros(3), pressures, one)

    return fsolve(residual, [0.35, -0.5, 0.0], xtol=1e-14)


def test_unequal_pressures_bend_one_section_by_the_static_angle(octarm):
    pressures = [400e3, 100e3, 100e3]
    expected = _bend_statics(pressures)
    assert math.degrees(math.hypot(expected[1], expected[2])) == pytest.approx(66.0, abs=1.0)  # MODELS.md
    inputs = {"p_cmd_1": 400e3, "p_cmd_2": 100e3, "p_cmd_3": 100e3}
    start = run(octarm, ONE_SECTION, inputs)[0][:3]
    assert start == pytest.approx(expected, abs=1e-10)
    assert start[1] < 0.0 and abs(start[2]) < 1e-12  # away from muscle 1 (at alpha = 0, +x)
    settled = run(octarm, {**ONE_SECTION, "start_in_equilibrium": 0}, inputs, steps=8000)[-1][:3]
    assert settled == pytest.approx(expected, abs=1e-6)


def test_gravity_sags_the_arm_the_way_it_points(octarm):
    level = {"g_x": 9.81, "g_z": 0.0}
    names = TIPS + Q_NAMES
    sag = run(octarm, level, ALL_400, names=names)[0]
    tip_x, thetas_x = sag[[0, 3, 6]], sag[[10, 13, 16]]
    assert (tip_x > 0.0).all() and (thetas_x > 0.0).all() and np.diff(tip_x).min() > 0.0
    opposite = run(octarm, {"g_x": -9.81, "g_z": 0.0}, ALL_400, names=names)[0]
    assert (opposite[[0, 3, 6]] < 0.0).all() and (opposite[[10, 13, 16]] < 0.0).all()
    # y -> -y maps the muscles (at 0, 120 and 240 degrees) onto themselves, so sideways sag mirrors exactly.
    sideways = [run(octarm, {"g_y": g, "g_z": 0.0}, ALL_400, names=names)[0] for g in (9.81, -9.81)]
    assert (sideways[0][[1, 4, 7]] > 0.0).all()
    assert sideways[1][[1, 4, 7]] == pytest.approx(-sideways[0][[1, 4, 7]], rel=1e-9)
    # Along the backbone: hanging stretches every section, upright shortens it.
    lengths = {g: run(octarm, {"g_z": g}, ALL_400)[0][0::3] for g in (9.81, 0.0, -9.81)}
    assert (lengths[9.81] > lengths[0.0]).all() and (lengths[-9.81] < lengths[0.0]).all()
    # The base section carries all three masses against 2 x 3 muscles: its stretch is the oracle's axial compliance.
    stiffness = -np.linalg.eigvalsh(_axial_stiffness(lengths[0.0][0]))[0]
    assert lengths[9.81][0] - lengths[0.0][0] == pytest.approx(sum(P.mass) * 9.81 / stiffness, rel=0.02)


def _axial_stiffness(length: float) -> np.ndarray:
    """d(sum_i f_i)/ds of the straight base section (2 muscles per group) at fixed pressure 400 kPa."""
    h = 1e-7
    forces = [3 * oracle.muscle_force(400e3, length + d, 0.0, P, 2) for d in (h, -h)]
    return np.array([[(forces[0] - forces[1]) / (2 * h)]])


# --------------------------------------------------------------------------------------------- dynamics
def _zero_crossing_frequency(signal: np.ndarray) -> float:
    """Mean frequency from the linearly interpolated zero crossings of a sampled oscillation (1 ms steps)."""
    signs = np.signbit(signal)
    index = np.nonzero(signs[1:] != signs[:-1])[0]
    times = (index - signal[index] / (signal[index + 1] - signal[index])) * H
    return (len(times) - 1) / (2.0 * (times[-1] - times[0]))


def test_eigenfrequencies_of_one_section_match_the_linearised_equations(octarm):
    params = {**ONE_SECTION, "c_m": 0.0}
    one = oracle.Params(sections=1, mass=(0.5,), in_parallel=(1,), c_m=0.0, gravity=np.zeros(3))
    pressures = np.full(3, 400e3)
    q_eq = np.array([axial_root(400e3), 0.0, 0.0])
    A = oracle.linearised(q_eq, pressures, pressures, one)
    frequencies = sorted(abs(z.imag) / (2 * math.pi) for z in np.linalg.eigvals(A) if z.imag > 1.0)
    # The two bending modes (x and y) coincide when the section is straight.
    assert len(frequencies) == 3 and frequencies[1] == pytest.approx(frequencies[0], rel=1e-6)
    bending, axial = frequencies[0], frequencies[2]
    assert bending == pytest.approx(2.3, rel=0.1) and axial == pytest.approx(19.0, rel=0.1)  # MODELS.md §4b

    free = {**params, "start_in_equilibrium": 0, "s_start_1": q_eq[0]}
    bend = run(octarm, {**free, "theta_x_start_1": 0.01}, ALL_400, steps=3000)[:, 1]
    assert _zero_crossing_frequency(bend) == pytest.approx(bending, rel=0.02)
    stretch = run(octarm, {**free, "s_start_1": q_eq[0] + 0.002}, ALL_400, steps=400)[:, 0]
    assert _zero_crossing_frequency(stretch - q_eq[0]) == pytest.approx(axial, rel=0.02)


def test_energy_with_the_gas_term_is_conserved_when_nothing_dissipates(octarm):
    commands = {f"p_cmd_{i}": 200e3 + 40e3 * i for i in range(1, 10)}
    start = {"s_start_1": 0.36, "theta_x_start_1": 0.2, "theta_y_start_1": -0.1,
             "s_start_2": 0.37, "theta_x_start_2": -0.15, "theta_y_start_2": 0.25,
             "s_start_3": 0.40, "theta_x_start_3": 0.3, "theta_y_start_3": 0.1}
    closed = {"start_in_equilibrium": 0, "c_m": 0.0, "tau_p": 1e30, **start}
    rows = run(octarm, closed, commands, steps=5000, names=Q_NAMES + RATE_NAMES + PRESSURES)
    energies = np.array([oracle.energy(r[:9], r[9:18], r[18:], P) for r in rows[::50]])
    kinetic = max(oracle.energy(r[:9], r[9:18], np.zeros(9), P) - oracle.energy(r[:9], np.zeros(9), np.zeros(9), P)
                  for r in rows[::50])
    assert kinetic > 0.05  # the arm really swings
    # The issue asks for 0.1 % over 5 s; RK4 at 0.1 ms holds it to about 1e-8 of the swing's kinetic energy.
    assert np.abs(energies - energies[0]).max() < 1e-6 * kinetic
    # The closed muscles' pressures swing by tens of kPa: the gas term carries a real share of that energy.
    assert np.ptp(rows[:, 18:], axis=0).min() > 10e3


def test_tip_velocities_are_the_derivatives_of_the_tip_positions(octarm):
    start = {"start_in_equilibrium": 0, "s_start_1": 0.33, "theta_x_start_1": 0.4, "theta_y_start_2": -0.6,
             "theta_x_start_3": 1.1, "theta_y_start_3": 0.5}
    rows = run(octarm, start, ALL_400, steps=300, names=TIPS + TIP_VELOCITIES + Q_NAMES + RATE_NAMES)
    positions, velocities = rows[:, :9], rows[:, 9:18]
    # Past the first violent 50 ms out of equilibrium, a central difference over 1 ms is good to about 1e-3.
    central = (positions[52:] - positions[50:-2]) / (2 * H)
    scale = np.abs(velocities[51:-1]).max()
    assert scale > 0.1 and np.abs(central - velocities[51:-1]).max() < 2e-3 * scale
    # And the FMU's kinematics are the oracle's (quadrature of the backbone, scipy's rotations).
    for row in rows[::60]:
        assert row[:9] == pytest.approx(oracle.tips(row[18:27], 3).ravel(), abs=1e-12)
        assert row[9:18] == pytest.approx(oracle.tip_velocities(row[18:27], row[27:36], 3).ravel(), abs=1e-8)


def test_a_5_mm_contact_driven_length_change_gives_the_gas_pressure_transient(octarm):
    """A plane pushes the tip of one section 5 mm along its axis in 20 ms: the pressure follows
    p_dot = (p_cmd - p)/tau_p - gamma (p + p_atm) V'/V L_dot along the FMU's own muscle lengths."""
    length = axial_root(400e3)
    speed, ramp = 0.25, 0.020

    def plane(n):
        pushed = speed * min(n * H, ramp)
        return {"obstacle_1_nz": -1.0, "obstacle_1_d": -(length - pushed), "obstacle_1_stiffness": 1e6,
                "obstacle_1_vz": -speed if n * H < ramp else 0.0}

    rows = run(octarm, ONE_SECTION, {**ALL_400, **plane(0)}, steps=400, schedule=plane, names=LENGTHS + PRESSURES)
    lengths, measured = P.L0 + rows[:, 0], rows[:, 9]
    predicted = [400e3]
    one = oracle.Params(sections=1)
    for n in range(len(lengths) - 1):
        middle = 0.5 * (lengths[n] + lengths[n + 1])
        step = lengths[n + 1] - lengths[n]
        p = predicted[-1]
        half = p + 0.5 * ((400e3 - p) / one.tau_p * H - one.gamma * (p + one.p_atm)
                          * oracle.volume_slope(middle, one) / oracle.volume(middle, one) * step)
        predicted.append(p + (400e3 - half) / one.tau_p * H - one.gamma * (half + one.p_atm)
                         * oracle.volume_slope(middle, one) / oracle.volume(middle, one) * step)
    shortening = length - lengths.min()
    peak = measured.max() - 400e3
    assert 0.004 < shortening < 0.0055
    assert 3e3 < peak < 5e3  # MODELS.md §4b: about 4 kPa for 5 mm
    assert np.abs(measured - np.array(predicted)).max() < 0.02 * peak
    assert measured[-1] - 400e3 < 0.25 * peak  # the regulator bleeds it off (tau_p = 0.15 s)


def test_a_start_pose_outside_the_braid_is_refused_at_initialisation(octarm):
    from harness.plant import FMUError
    with pytest.raises(FMUError, match="outside 0 < L < L0/cos"):
        run(octarm, {**ONE_SECTION, "start_in_equilibrium": 0, "s_start_1": 0.9}, {}, steps=1)
