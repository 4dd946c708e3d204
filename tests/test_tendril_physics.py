"""Physics tests of the Tendril plant FMU against an independent oracle (MODELS.md sec. 2, 3, 4a).

The oracle (tests/tendril_oracle.py) derives the equations of motion with sympy from the Lagrangian of the tip
point mass (closed-form p(theta)), and integrates them with its own RK4; the closed-form statics, the small-
oscillation frequency and the energy are computed here from the parameters and the FMU's outputs.

Communication step h = 1 ms throughout (except the 'short step' contact checks).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import tendril_oracle as orc  # noqa: E402
from harness.plant import FMUError  # noqa: E402
from tendril_oracle import Inputs, Params, TendrilOracle, U_DIRS  # noqa: E402

H = 1e-3
P0 = Params()                     # the FMU's documented defaults
K_B = P0.EI / P0.s
THETA = ["theta_x", "theta_y"]


# ------------------------------------------------------------------------------------------------------------
# fixtures and helpers
# ------------------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmu_paths(built_fmus):
    """Both FMUs (built once per session by tests/conftest.py's `built_fmus` when missing)."""
    from harness.plant import find_fmu
    paths = {v: Path(find_fmu("Tendril", fmi_version=v)) for v in (2, 3)}
    for p in paths.values():
        assert p.exists(), p
    return paths


class Runner:
    def __init__(self, paths):
        self.paths = paths

    def run(self, params=None, inputs=None, n_steps=1, names=THETA, schedule=None, fmi=3, h=H,
            with_initial=False):
        """Fresh Plant, parameters, inputs, initialize at t=0, n_steps steps of h; outputs after every step
        (row 0 = after initialize if with_initial). schedule: {step index: inputs set before that step}."""
        from harness.plant import Plant
        plant = Plant(self.paths[fmi])
        try:
            plant.set_parameters(dict(params or {}))
            if inputs:
                plant.set_inputs(dict(inputs))
            plant.initialize(start_time=0.0)
            rows = []
            if with_initial:
                rows.append(plant.get_many(list(names)))
            for k in range(n_steps):
                if schedule and k in schedule:
                    plant.set_inputs(dict(schedule[k]))
                plant.do_step(k * h, h)
                rows.append(plant.get_many(list(names)))
        finally:
            plant.close()
        arr = np.asarray(rows, dtype=float)
        return {nm: arr[:, j] for j, nm in enumerate(names)}


@pytest.fixture(scope="module")
def fmu(fmu_paths):
    return Runner(fmu_paths)


@pytest.fixture(scope="module")
def outputs(fmu_paths):
    """Every output, from the model description (the table's rig-facing rows come from fmus/common/rig_interface.h)."""
    from harness.plant import read_variables
    return [name for name, v in read_variables(fmu_paths[3]).items() if v.causality == "output"]


@pytest.fixture(scope="module")
def oracle_model():
    orc.derive()            # sympy derivation once per module (lru_cache)
    return orc


def make_oracle(params: dict) -> TendrilOracle:
    return TendrilOracle(P0.updated(params))


def tendon_vector_sum(T):
    return np.array([sum(t * u[0] for t, u in zip(T, U_DIRS)), sum(t * u[1] for t, u in zip(T, U_DIRS))])


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def obstacle_inputs(k, n, d, v=(0.0, 0.0, 0.0), stiffness=None, damping=None):
    out = {f"obstacle_{k}_nx": n[0], f"obstacle_{k}_ny": n[1], f"obstacle_{k}_nz": n[2], f"obstacle_{k}_d": d,
           f"obstacle_{k}_vx": v[0], f"obstacle_{k}_vy": v[1], f"obstacle_{k}_vz": v[2]}
    if stiffness is not None:
        out[f"obstacle_{k}_stiffness"] = stiffness
    if damping is not None:
        out[f"obstacle_{k}_damping"] = damping
    return out


# ------------------------------------------------------------------------------------------------------------
# 0. the oracle checks itself (independent of the FMU)
# ------------------------------------------------------------------------------------------------------------
def test_oracle_kinematics_against_mpmath(oracle_model):
    """The lambdified position/Jacobian/mass matrix/bias equal high-precision finite differences of the
    closed-form p(theta); b(theta, theta_d, g=0) = J^T h (point-mass Euler-Lagrange); both series/closed
    branches agree at the switch."""
    import mpmath as mp
    mp.mp.dps = 40
    d = orc.derive()
    s = P0.s

    def p_mp(tx, ty):
        T = mp.sqrt(tx * tx + ty * ty)
        return [s * tx * (1 - mp.cos(T)) / T**2, s * ty * (1 - mp.cos(T)) / T**2, s * mp.sin(T) / T]

    rng = np.random.default_rng(1)
    for th in [(0.3, -0.2), (1.1, 0.4), (-0.05, 0.02), (2.0, -1.5), (0.999, 0.0447)]:
        th_dot = rng.normal(size=2)
        r = d["f_kin"](th[0], th[1], s, 1.0)
        pm = p_mp(mp.mpf(th[0]), mp.mpf(th[1]))
        assert np.allclose(r[0:3], [float(x) for x in pm], rtol=0, atol=1e-14)
        J = np.array(r[3:9]).reshape(3, 2)
        Jm = np.array([[float(mp.diff(lambda a: p_mp(a, mp.mpf(th[1]))[i], mp.mpf(th[0]))),
                        float(mp.diff(lambda b: p_mp(mp.mpf(th[0]), b)[i], mp.mpf(th[1])))] for i in range(3)])
        assert np.max(np.abs(J - Jm)) < 1e-13
        # second derivative along the straight path theta + theta_dot * t
        hm = [float(mp.diff(lambda t: p_mp(th[0] + th_dot[0] * t, th[1] + th_dot[1] * t)[i], 0, 2))
              for i in range(3)]
        hv = np.array(d["f_bias"](th[0], th[1], th_dot[0], th_dot[1], s, 1.0))
        assert np.max(np.abs(hv - hm)) < 1e-12
        m00, m01, m11, b0, b1 = d["f_dyn"](th[0], th[1], th_dot[0], th_dot[1], s, 1.0, 0.0, 0.0, 0.0)
        assert np.allclose([[m00, m01], [m01, m11]], J.T @ J, rtol=1e-13, atol=1e-16)
        assert np.allclose([b0, b1], J.T @ hv, rtol=1e-12, atol=1e-15)
        # gravity enters b as -J^T g
        g = np.array([1.0, -2.0, 9.81])
        _, _, _, c0, c1 = d["f_dyn"](th[0], th[1], 0.0, 0.0, s, 1.0, *g)
        assert np.allclose([c0, c1], -J.T @ g, rtol=1e-13, atol=1e-15)
    # the two numerical branches of C, S and derivatives meet at u = U_SERIES
    for name, f in orc.NUMERIC.items():
        lo, hi = f(orc.U_SERIES * (1 - 1e-12)), f(orc.U_SERIES * (1 + 1e-12))
        assert abs(lo - hi) <= 1e-11 * max(1.0, abs(lo)), name
    # M(0) = m s^2/4 I exactly as the limit
    M0 = TendrilOracle(P0).mass_matrix((0.0, 0.0))
    assert np.allclose(M0, P0.m_tip * P0.s**2 / 4 * np.eye(2), rtol=1e-15)


def test_oracle_energy_and_integrator(oracle_model):
    """Oracle alone: with B = c_t = 0 (position mode, tendons taut) its energy is conserved to 1e-9 relative,
    its RK4 agrees with DOP853 (rtol 1e-12), and its linear stiffness is K_b + 1.5 k_t R^2."""
    pr = dict(actuation=0.0, B=0.0, c_t=0.0, theta_x_start=0.15, theta_y_start=-0.05, dtheta_y_start=0.3)
    o = make_oracle(pr)
    x = o.initial_state()
    inp = Inputs()
    E0 = o.energy(x)
    Emin = o.energy(np.zeros(10))
    Es = []
    for k in range(1000):
        x = o.step(x, k * H, H, inp)
        Es.append(o.energy(x))
    assert max(abs(e - E0) for e in Es) < 1e-9 * (E0 - Emin)
    sol = o.simulate_ivp(1.0, inp, t_eval=[1.0])
    assert np.max(np.abs(sol.y[:4, -1] - x[:4])) < 1e-9
    # linearised stiffness from the oracle's static residual (gravity off)
    o2 = make_oracle(dict(actuation=0.0, g_z=0.0))
    eps = 1e-7
    Kxx = -(o2.static_residual((eps, 0), inp, [0, 0, 0])[0] - o2.static_residual((-eps, 0), inp, [0, 0, 0])[0]) / (2 * eps)
    assert Kxx == pytest.approx(K_B + 1.5 * P0.k_t * P0.R**2, rel=1e-8)


# ------------------------------------------------------------------------------------------------------------
# 1. statics, tension mode
# ------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("T", [(10.0, 5.0, 5.0), (5.0, 10.0, 5.0), (5.0, 5.0, 10.0), (0.0, 12.0, 3.0)])
def test_statics_tension_mode(fmu, T):
    """g = 0, tension mode: theta settles at R sum T_i u_i / K_b (1 %); it bends toward the big tendon."""
    params = {"g_z": 0.0, "actuation": 1.0, "B": 0.05}
    inputs = {f"T_cmd_{i}": T[i - 1] for i in (1, 2, 3)}
    names = THETA + ["dtheta_x", "dtheta_y", "T_1", "T_2", "T_3", "L_1", "L_2", "L_3"]
    r = fmu.run(params, inputs, n_steps=3000, names=names)
    th = np.array([r["theta_x"][-1], r["theta_y"][-1]])
    expected = P0.R * tendon_vector_sum(T) / K_B
    err = np.linalg.norm(th - expected) / np.linalg.norm(expected)
    assert err < 0.01, f"theta {th} expected {expected} (rel err {err:.3g})"
    if T[0] == 10.0 or T[1] == 10.0 or T[2] == 10.0:
        k = int(np.argmax(T))
        assert float(unit(th) @ np.array(U_DIRS[k])) > 0.999
    for i in (1, 2, 3):
        assert r[f"T_{i}"][-1] == pytest.approx(T[i - 1], abs=1e-12)
        u = U_DIRS[i - 1]
        assert r[f"L_{i}"][-1] == pytest.approx(P0.s - P0.R * (u[0] * th[0] + u[1] * th[1]), abs=1e-12)


def test_tension_command_is_clamped(fmu):
    """Tension mode: T_i = clamp(T_cmd_i, 0, T_max)."""
    params = {"g_z": 0.0, "actuation": 1.0, "T_max": 20.0}
    r = fmu.run(params, {"T_cmd_1": -3.0, "T_cmd_2": 50.0, "T_cmd_3": 7.5}, n_steps=2,
                names=["T_1", "T_2", "T_3"])
    assert (r["T_1"][-1], r["T_2"][-1], r["T_3"][-1]) == (0.0, 20.0, 7.5)


# ------------------------------------------------------------------------------------------------------------
# 2. statics, position mode
# ------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ucmd", [(0.5e-3, 0.0, 0.0), (0.3e-3, -0.2e-3, 0.6e-3), (0.0, 0.0, -0.7e-3)])
def test_statics_position_mode_taut(fmu, ucmd):
    """(K_b + 1.5 k_t R^2) theta = k_t R sum u_mot_i u_i when all tendons stay taut (1 %)."""
    params = {"g_z": 0.0, "actuation": 0.0, "B": 0.06}
    expected = P0.k_t * P0.R * tendon_vector_sum(ucmd) / (K_B + 1.5 * P0.k_t * P0.R**2)
    for i, u in enumerate(U_DIRS):      # precondition: the prediction keeps every tendon taut
        assert -P0.R * (u[0] * expected[0] + u[1] * expected[1]) + ucmd[i] + P0.T0 / P0.k_t > 2e-4
    inputs = {f"u_cmd_{i}": ucmd[i - 1] for i in (1, 2, 3)}
    names = THETA + ["u_1", "u_2", "u_3", "T_1", "T_2", "T_3"]
    r = fmu.run(params, inputs, n_steps=3000, names=names)
    th = np.array([r["theta_x"][-1], r["theta_y"][-1]])
    err = np.linalg.norm(th - expected) / np.linalg.norm(expected)
    assert err < 0.01, f"theta {th} expected {expected} (rel err {err:.3g})"
    for i in (1, 2, 3):
        assert r[f"u_{i}"][-1] == pytest.approx(ucmd[i - 1], abs=1e-9)
        u = U_DIRS[i - 1]
        e = -P0.R * (u[0] * th[0] + u[1] * th[1]) + ucmd[i - 1] + P0.T0 / P0.k_t
        assert r[f"T_{i}"][-1] == pytest.approx(P0.k_t * e, rel=1e-6)


@pytest.mark.parametrize("g_z,ucmd", [(0.0, (-2e-3, 0.0, 0.0)), (9.81, (-2e-3, 0.5e-3, 0.0)),
                                      (0.0, (0.0, -1.5e-3, -1.5e-3))])
def test_statics_position_mode_slack(fmu, oracle_model, g_z, ucmd):
    """A tendon goes slack: the FMU settles where the oracle's root solve of the full piecewise balance
    (with gravity through the oracle's J) says (1 %), and the slack tendons' tension is exactly 0."""
    params = {"g_z": g_z, "actuation": 0.0, "B": 0.06}
    o = make_oracle(params)
    inp = Inputs(u_cmd=list(ucmd))
    expected = o.static_solve(inp)
    slack = [i for i, u in enumerate(U_DIRS)
             if -P0.R * (u[0] * expected[0] + u[1] * expected[1]) + ucmd[i] + P0.T0 / P0.k_t < 0]
    assert slack, "scenario must have a slack tendon"
    inputs = {f"u_cmd_{i}": ucmd[i - 1] for i in (1, 2, 3)}
    r = fmu.run(params, inputs, n_steps=3000, names=THETA + ["T_1", "T_2", "T_3"])
    th = np.array([r["theta_x"][-1], r["theta_y"][-1]])
    err = np.linalg.norm(th - expected) / np.linalg.norm(expected)
    assert err < 0.01, f"theta {th} expected {expected} (rel err {err:.3g})"
    for i in slack:
        assert r[f"T_{i + 1}"][-1] == 0.0


# ------------------------------------------------------------------------------------------------------------
# 3. dynamics against the independent integration
# ------------------------------------------------------------------------------------------------------------
SWINGS = {
    "hanging": dict(actuation=1.0, theta_x_start=1.0),
    "lateral_gravity_whirl": dict(actuation=1.0, theta_x_start=1.0, dtheta_y_start=0.8, g_x=9.81),
}


@pytest.mark.parametrize("case", list(SWINGS))
def test_swing_matches_oracle(fmu, oracle_model, case):
    """1 rad swing, equal tensions, gravity on: theta(t) at every 1 ms step over 2 s within 1e-6 rad."""
    params = SWINGS[case]
    n = 2000
    r = fmu.run(params, None, n_steps=n, names=THETA)
    _, ref = make_oracle(params).simulate(n * H)
    dev = max(np.max(np.abs(r["theta_x"] - ref["theta_x"])), np.max(np.abs(r["theta_y"] - ref["theta_y"])))
    assert np.max(np.abs(ref["theta_x"])) > 0.5          # it really swings
    assert dev <= 1e-6, f"max |theta_fmu - theta_oracle| = {dev:.3g} rad"


def test_position_mode_rod_mass_dynamics_match_oracle(fmu, oracle_model):
    """Position mode with motor lag, tendon damping, m_rod = 0.01 kg (4 Gauss points), a command change that
    slackens a tendon, lateral gravity: theta and motor positions within 1e-6 over 1 s."""
    params = dict(actuation=0.0, m_rod=0.01, theta_x_start=0.3, dtheta_y_start=-0.5, g_y=3.0)
    sched = {0: {"u_cmd_1": 1e-3, "u_cmd_2": -2.5e-3, "u_cmd_3": 0.0},
             400: {"u_cmd_1": -1e-3, "u_cmd_2": 0.5e-3, "u_cmd_3": 2e-3}}
    names = THETA + ["u_1", "u_2", "u_3", "T_2"]
    n = 1000
    r = fmu.run(params, None, n_steps=n, names=names, schedule=sched)
    _, ref = make_oracle(params).simulate(n * H, schedule=sched, names=names)
    assert np.min(ref["T_2"]) == 0.0                      # the slack branch is exercised
    dev = max(np.max(np.abs(r[k] - ref[k])) for k in names[:5])
    assert dev <= 1e-6, f"max deviation {dev:.3g}"


# ------------------------------------------------------------------------------------------------------------
# 4. small-oscillation frequency
# ------------------------------------------------------------------------------------------------------------
def _zero_crossing_frequency(t, y):
    idx = np.where(np.sign(y[:-1]) * np.sign(y[1:]) < 0)[0]
    tc = t[idx] - y[idx] * (t[idx + 1] - t[idx]) / (y[idx + 1] - y[idx])
    return (len(tc) - 1) / 2.0 / (tc[-1] - tc[0])


def test_small_oscillation_frequency(fmu):
    """Position mode, g = 0, B = 0, c_t = 0: f = sqrt((K_b + 1.5 k_t R^2)/M(0))/2pi (~1.87 Hz) within 1 %."""
    params = dict(actuation=0.0, g_z=0.0, B=0.0, c_t=0.0, theta_x_start=0.01)
    n = 5000
    r = fmu.run(params, None, n_steps=n, names=["theta_x"])
    t = (np.arange(n) + 1) * H
    f = _zero_crossing_frequency(t, r["theta_x"])
    f_expected = math.sqrt((K_B + 1.5 * P0.k_t * P0.R**2) / (P0.m_tip * P0.s**2 / 4)) / (2 * math.pi)
    assert 1.85 < f_expected < 1.88
    assert f == pytest.approx(f_expected, rel=0.01), f"f = {f:.5f} Hz, expected {f_expected:.5f} Hz"


# ------------------------------------------------------------------------------------------------------------
# 5. energy from the FMU's truth outputs
# ------------------------------------------------------------------------------------------------------------
def test_energy_conserved_without_damping(fmu):
    """B = c_t = 0, contact off, position mode with taut tendons, gravity on: kinetic + bending + tendon springs
    + gravity computed from the outputs stays within 0.1 % of the oscillation energy over 10 s."""
    u0 = 3e-3
    params = dict(actuation=0.0, B=0.0, c_t=0.0, theta_x_start=0.6, dtheta_y_start=0.8)
    inputs = {"u_cmd_1": u0, "u_cmd_2": u0, "u_cmd_3": u0}
    names = ["tip_x", "tip_y", "tip_z", "tip_vx", "tip_vy", "tip_vz", "theta_x", "theta_y",
             "L_1", "L_2", "L_3", "u_1", "u_2", "u_3", "T_1", "T_2", "T_3"]
    n_settle, n = 500, 10500                 # motors settle (tau_m = 10 ms) during the first 0.5 s
    r = fmu.run(params, inputs, n_steps=n, names=names)
    sl = slice(n_settle, None)
    m, kt = P0.m_tip, P0.k_t
    g = np.array([P0.g_x, P0.g_y, P0.g_z])
    ke = 0.5 * m * (r["tip_vx"] ** 2 + r["tip_vy"] ** 2 + r["tip_vz"] ** 2)
    vb = 0.5 * K_B * (r["theta_x"] ** 2 + r["theta_y"] ** 2)
    vg = -m * (g[0] * r["tip_x"] + g[1] * r["tip_y"] + g[2] * r["tip_z"])
    vt = np.zeros(n)
    for i in (1, 2, 3):
        e = r[f"L_{i}"] - P0.s + r[f"u_{i}"] + P0.T0 / kt
        assert np.min(e[sl]) > 0, "tendons must stay taut"
        assert np.max(np.abs(kt * e[sl] - r[f"T_{i}"][sl])) < 1e-6     # c_t = 0: T = k_t e
        vt += 0.5 * kt * e**2
    E = (ke + vb + vg + vt)[sl]
    E_eq = 3 * 0.5 * kt * (u0 + P0.T0 / kt) ** 2 - m * P0.g_z * P0.s      # rest at theta = 0
    E_osc = E[0] - E_eq
    assert E_osc > 0.05
    drift = np.max(np.abs(E - E[0]))
    assert drift <= 1e-3 * E_osc, f"energy drift {drift:.3g} J of {E_osc:.4g} J ({drift / E_osc:.3g})"


# ------------------------------------------------------------------------------------------------------------
# 6. straight configuration, tiny bends, the series/closed-form switch
# ------------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mag", [0.0, 1e-12, 1e-6])
@pytest.mark.parametrize("mode", [0.0, 1.0])
def test_straight_and_tiny_bends_finite_and_accurate(fmu, outputs, oracle_model, mag, mode):
    """All outputs finite after initialize and after steps at |theta| = 0, 1e-12, 1e-6 (with and without
    initial rates); theta within 1e-9 of the oracle after 20 steps (the path passes through the straight pose);
    at theta = 0 at rest with g along the backbone the tip stays at (0, 0, s)."""
    direction = unit((0.6, -0.8))
    for rates in [(0.0, 0.0), (0.3, -0.2)]:
        params = dict(actuation=mode, theta_x_start=mag * direction[0], theta_y_start=mag * direction[1],
                      dtheta_x_start=rates[0], dtheta_y_start=rates[1])
        r = fmu.run(params, None, n_steps=20, names=outputs, with_initial=True)
        bad = [k for k, v in r.items() if not np.all(np.isfinite(v))]
        assert not bad, f"non-finite outputs {bad}"
        _, ref = make_oracle(params).simulate(20 * H)
        dev = max(np.max(np.abs(r["theta_x"][1:] - ref["theta_x"])),
                  np.max(np.abs(r["theta_y"][1:] - ref["theta_y"])))
        assert dev < 1e-9, f"deviation {dev:.3g} rad"
        if mag == 0.0 and rates == (0.0, 0.0):
            # only the round-off of sum_i T_i u_i (~1e-15 N) may move it
            assert np.all(np.abs(r["theta_x"]) < 1e-15) and np.all(np.abs(r["theta_y"]) < 1e-15)
            assert np.allclose(r["tip_z"], P0.s, rtol=0, atol=1e-15)
            assert np.all(np.abs(r["tip_x"]) < 1e-15) and np.all(np.abs(r["tip_y"]) < 1e-15)
        if mag > 0:
            # initial tip position: s*theta/2 to leading order
            assert r["tip_x"][0] == pytest.approx(P0.s * params["theta_x_start"] * 0.5, rel=1e-6)


@pytest.mark.parametrize("mode", [1.0, 0.0])
def test_continuity_across_series_switch(fmu, outputs, mode):
    """Runs starting at |theta| = 0.5 -+ 1e-9 (and -+ 3e-9), one step: in tension mode the outputs differ by
    < 1e-8; in both modes the step across 0.5 matches the neighbouring differences (no jump > 1e-10 * scale)."""
    direction = unit((math.cos(0.7), math.sin(0.7)))
    runs = []
    for dr in (-3e-9, -1e-9, 1e-9, 3e-9):
        th = (0.5 + dr) * direction
        params = dict(actuation=mode, theta_x_start=th[0], theta_y_start=th[1],
                      dtheta_x_start=0.3, dtheta_y_start=-0.2)
        runs.append(fmu.run(params, None, n_steps=1, names=outputs, with_initial=True))
    for k in outputs:
        for row in (0, 1):
            a, b, c, d = (run[k][row] for run in runs)
            if mode == 1.0:
                assert abs(c - b) < 1e-8, f"{k}[{row}]: {b!r} vs {c!r}"
            jump = (c - b) - 0.5 * ((b - a) + (d - c))
            assert abs(jump) <= 1e-10 * max(1.0, abs(b)), f"{k}[{row}]: jump {jump:.3g} ({a!r} {b!r} {c!r} {d!r})"


# ------------------------------------------------------------------------------------------------------------
# 7. contact
# ------------------------------------------------------------------------------------------------------------
CONTACT_NAMES = ["tip_x", "tip_y", "tip_z", "tip_vx", "tip_vy", "tip_vz", "F_contact_x", "F_contact_y",
                 "F_contact_z", "site_1_contact", "site_1_point_x", "site_1_point_y", "site_1_point_z",
                 "site_1_impulse_x", "site_1_impulse_y", "site_1_impulse_z"]
CONTACT_PARAMS = dict(actuation=1.0, theta_x_start=0.3, theta_y_start=0.1, dtheta_x_start=0.5,
                      dtheta_y_start=-0.2)


def _tip0():
    pos, J = make_oracle(CONTACT_PARAMS).tip((CONTACT_PARAMS["theta_x_start"], CONTACT_PARAMS["theta_y_start"]))
    return pos, J @ np.array([CONTACT_PARAMS["dtheta_x_start"], CONTACT_PARAMS["dtheta_y_start"]])


def _hunt_crossley(r, obstacles, h, exponent=1.0):
    """Expected force from the FMU's own tip outputs after a step of h: planes moved by n.v*h."""
    pos = np.array([r["tip_x"][-1], r["tip_y"][-1], r["tip_z"][-1]])
    vel = np.array([r["tip_vx"][-1], r["tip_vy"][-1], r["tip_vz"][-1]])
    F = np.zeros(3)
    for ob in obstacles:
        n, v = np.asarray(ob["n"]), np.asarray(ob["v"])
        delta = ob["d"] + float(n @ v) * h - float(n @ pos)
        if delta > 0:
            ddot = float(n @ (v - vel))
            F += max(0.0, ob["k"] * delta**exponent * (1 + 1.5 * ob["alpha"] * ddot)) * n
    return F


CONTACT_CASES = {
    # name: (exponent, [(index, normal, penetration at t=0, plane velocity, k, alpha)])
    "wall_tilted_moving": (1.0, [(1, (-1.0, 0.2, -0.3), 5e-3, (-0.05, 0.02, 0.01), 2000.0, 0.3)]),
    "exponent_1_5": (1.5, [(4, (-0.7, -0.7, 0.1), 2e-3, (0.1, 0.0, -0.03), 1e4, 0.5)]),
    "two_planes": (1.0, [(1, (-1.0, 0.0, 0.0), 3e-3, (0.0, 0.0, 0.0), 2000.0, 0.3),
                         (6, (0.0, -1.0, 0.0), 1e-3, (0.0, 0.04, 0.0), 5000.0, 0.2)]),
}


@pytest.mark.parametrize("case", list(CONTACT_CASES))
def test_contact_force_hunt_crossley(fmu, case):
    """After one short step (1e-8 s) the reported F_contact equals the Hunt-Crossley force for the penetration
    and relative velocity computed from the FMU's own tip outputs (1e-6 relative); flag 1; contact point = tip."""
    exponent, spec = CONTACT_CASES[case]
    p0, _ = _tip0()
    inputs, obstacles = {}, []
    for idx, n, pen, v, k, alpha in spec:
        n = unit(n)
        d = float(n @ p0) + pen
        inputs.update(obstacle_inputs(idx, n, d, v, stiffness=k, damping=alpha))
        obstacles.append(dict(n=n, d=d, v=v, k=k, alpha=alpha))
    params = dict(CONTACT_PARAMS, contact_exponent=exponent)
    hs = 1e-8
    r = fmu.run(params, inputs, n_steps=1, names=CONTACT_NAMES, h=hs)
    F_exp = _hunt_crossley(r, obstacles, hs, exponent)
    F = np.array([r["F_contact_x"][-1], r["F_contact_y"][-1], r["F_contact_z"][-1]])
    assert np.linalg.norm(F_exp) > 0.5
    rel = np.linalg.norm(F - F_exp) / np.linalg.norm(F_exp)
    assert rel <= 1e-6, f"F_contact {F} expected {F_exp} (rel {rel:.3g})"
    assert r["site_1_contact"][-1] == 1.0
    for a in "xyz":
        assert r[f"site_1_point_{a}"][-1] == pytest.approx(r[f"tip_{a}"][-1], abs=1e-12)


@pytest.mark.parametrize("mu", [0.3, 0.8])
def test_contact_friction_opposes_slip(fmu, mu):
    """Regularised Coulomb friction: a plane sliding under the tip adds -mu F_n tanh(|v_t|/v_eps) v_t/|v_t|,
    with v_t the tip's tangential velocity relative to the plane (1e-6 relative)."""
    p0, _ = _tip0()
    n = unit((-1.0, 0.0, -1.0))
    plane_velocity = np.array([0.03, 0.05, -0.03])  # tangential to n: the plane slides, it does not advance
    d = float(n @ p0) + 1.5e-3
    params = dict(CONTACT_PARAMS, friction_mu=mu, friction_v_eps=2e-3)
    hs = 1e-8
    r = fmu.run(params, obstacle_inputs(3, n, d, tuple(plane_velocity)), n_steps=1, names=CONTACT_NAMES, h=hs)
    tip = np.array([r[f"tip_{a}"][-1] for a in "xyz"])
    tip_velocity = np.array([r[f"tip_v{a}"][-1] for a in "xyz"])
    relative = tip_velocity - plane_velocity
    tangential = relative - (relative @ n) * n
    normal_force = 2000.0 * (d - n @ tip) * (1.0 + 1.5 * 0.3 * (n @ (plane_velocity - tip_velocity)))
    slip = np.linalg.norm(tangential)
    expected = normal_force * n - mu * normal_force * math.tanh(slip / 2e-3) * tangential / slip
    force = np.array([r[f"F_contact_{a}"][-1] for a in "xyz"])
    assert slip > 0.01 and normal_force > 1.0
    assert np.linalg.norm(force - expected) <= 1e-6 * np.linalg.norm(expected), (force, expected)
    assert (force - normal_force * n) @ tangential < 0  # friction opposes the slip


def test_contact_off_when_clear_or_separating(fmu):
    """Plane 1 mm clear of the tip: force exactly 0, flag 0. Plane penetrated but receding fast enough that
    1 + 1.5 alpha delta_dot < 0: force exactly 0 (max(0, .))."""
    p0, v0 = _tip0()
    n = unit((-1.0, 0.0, 0.0))
    names = ["F_contact_x", "F_contact_y", "F_contact_z", "site_1_contact", "site_1_impulse_x", "site_1_impulse_y",
             "site_1_impulse_z"]
    r = fmu.run(CONTACT_PARAMS, obstacle_inputs(2, n, float(n @ p0) - 1e-3), n_steps=1, names=names, h=1e-8)
    assert [r[k][-1] for k in names] == [0.0] * 7
    # receding wall: delta_dot = n.(v_obs - v_tip) = -(3 - v_tip_x) < -2.22 m/s
    r = fmu.run(CONTACT_PARAMS, obstacle_inputs(2, n, float(n @ p0) + 2e-3, (3.0, 0.0, 0.0)), n_steps=1,
                names=names, h=1e-8)
    assert [r[k][-1] for k in names[:3]] == [0.0] * 3


def test_contact_moving_plane_over_a_full_step(fmu, oracle_model):
    """A plane with a normal velocity, one 1 ms step: the reported force uses the plane where it is at the end
    of the step (d + n.v h, obstacle_k_d being the pose at the step start) and the FMU's tip outputs (1e-6);
    the step's impulse and the state agree with the oracle's RK4 (1e-6 relative / 1e-9 rad)."""
    p0, _ = _tip0()
    n = unit((-1.0, 0.1, 0.0))
    v = (-0.2, 0.0, 0.05)
    d = float(n @ p0) + 2e-3
    inputs = obstacle_inputs(3, n, d, v)
    names = CONTACT_NAMES + THETA
    r = fmu.run(CONTACT_PARAMS, inputs, n_steps=1, names=names)
    F_exp = _hunt_crossley(r, [dict(n=n, d=d, v=v, k=2000.0, alpha=0.3)], H)
    F = np.array([r["F_contact_x"][-1], r["F_contact_y"][-1], r["F_contact_z"][-1]])
    rel = np.linalg.norm(F - F_exp) / np.linalg.norm(F_exp)
    assert rel <= 1e-6, f"F_contact {F} expected {F_exp} (rel {rel:.3g})"
    o = make_oracle(CONTACT_PARAMS)
    inp = Inputs.from_fmu_dict(inputs)
    x = o.step(o.initial_state(), 0.0, H, inp)
    I = np.array([r["site_1_impulse_x"][-1], r["site_1_impulse_y"][-1], r["site_1_impulse_z"][-1]])
    relI = np.linalg.norm(I - x[7:10]) / np.linalg.norm(x[7:10])
    assert relI <= 1e-6, f"impulse {I} expected {x[7:10]} (rel {relI:.3g})"
    assert max(abs(r["theta_x"][-1] - x[0]), abs(r["theta_y"][-1] - x[1])) < 1e-9


# ------------------------------------------------------------------------------------------------------------
# 8. force pulse
# ------------------------------------------------------------------------------------------------------------
PULSES = {
    "half_sine_off_grid": dict(onset=0.10035, duration=2e-3, shape=0.0, dir=(1.0, 0.0, 0.0)),
    "half_sine_on_grid": dict(onset=0.1, duration=2e-3, shape=0.0, dir=(1.0, 0.0, 0.0)),
    "half_sine_tilted": dict(onset=0.05071, duration=3e-3, shape=0.0, dir=(0.6, 0.0, 0.8)),
    "rect_on_grid": dict(onset=0.1, duration=5e-3, shape=1.0, dir=(1.0, 0.0, 0.0)),
    "rect_off_grid": dict(onset=0.100035, duration=5e-3, shape=1.0, dir=(0.0, 1.0, 0.0)),
}


@pytest.mark.parametrize("case", list(PULSES))
def test_force_pulse_impulse(fmu, case):
    """Sum over the steps of impulse = peak*duration*2/pi (half-sine) or peak*duration (rectangle), 1 %, along
    the pulse direction; zero outside the pulse; a step wholly inside a rectangle gives exactly peak*h;
    F_external at a step end inside the pulse is the pulse value at that time."""
    pc = PULSES[case]
    peak = 0.5
    inputs = {"pulse_1_onset": pc["onset"], "pulse_1_duration": pc["duration"], "pulse_1_peak": peak,
              "pulse_1_dir_x": pc["dir"][0], "pulse_1_dir_y": pc["dir"][1], "pulse_1_dir_z": pc["dir"][2],
              "pulse_1_shape": pc["shape"]}
    n = int(round((pc["onset"] + pc["duration"]) / H)) + 20
    names = ["site_1_impulse_x", "site_1_impulse_y", "site_1_impulse_z", "F_external_x", "F_external_y",
             "F_external_z"]
    r = fmu.run({"actuation": 1.0}, inputs, n_steps=n, names=names)
    t_end = (np.arange(n) + 1) * H
    total = peak * pc["duration"] * (2 / math.pi if pc["shape"] == 0.0 else 1.0)
    for j, a in enumerate("xyz"):
        imp = r[f"site_1_impulse_{a}"]
        expected = total * pc["dir"][j]
        got = float(np.sum(imp))
        if expected == 0.0:
            assert np.all(imp == 0.0), a
        else:
            assert got == pytest.approx(expected, rel=0.01), f"sum impulse_{a} = {got:.6g}, expected {expected:.6g}"
        before = t_end <= pc["onset"] - 1e-12
        after = t_end - H >= pc["onset"] + pc["duration"] + 1e-12
        assert np.all(imp[before] == 0.0) and np.all(imp[after] == 0.0)
        inside = (t_end - H >= pc["onset"]) & (t_end <= pc["onset"] + pc["duration"])
        if pc["shape"] == 1.0 and expected != 0.0:
            assert np.any(inside)
            assert np.allclose(imp[inside], peak * H * pc["dir"][j], rtol=1e-12, atol=0)
        strict = (t_end > pc["onset"] + 1e-9) & (t_end < pc["onset"] + pc["duration"] - 1e-9)
        assert np.any(strict)
        if pc["shape"] == 1.0:
            F_exp = peak * pc["dir"][j] * np.ones(strict.sum())
        else:
            F_exp = peak * pc["dir"][j] * np.sin(math.pi * (t_end[strict] - pc["onset"]) / pc["duration"])
        assert np.allclose(r[f"F_external_{a}"][strict], F_exp, rtol=0, atol=1e-9)


def test_pulse_and_wall_dynamics_match_oracle(fmu, oracle_model):
    """A swing into a wall with a half-sine pulse during contact-free flight: theta, the contact force and the
    per-step impulse agree with the oracle (RK4 cut at the pulse edges) to 1e-6 over 0.8 s."""
    params = dict(actuation=1.0, theta_x_start=0.5, dtheta_y_start=0.4)
    p_wall = -0.12                          # wall at x = -0.12 (normal +x into free space)
    inputs = obstacle_inputs(2, (1.0, 0.0, 0.0), p_wall)
    inputs.update({"pulse_1_onset": 0.10035, "pulse_1_duration": 2e-3, "pulse_1_peak": 0.5,
                   "pulse_1_dir_x": 0.0, "pulse_1_dir_y": 1.0, "pulse_1_dir_z": 0.0, "pulse_1_shape": 0.0})
    names = THETA + ["F_contact_x", "site_1_impulse_x", "site_1_impulse_y", "site_1_contact"]
    n = 800
    r = fmu.run(params, inputs, n_steps=n, names=names)
    _, ref = make_oracle(params).simulate(n * H, inputs=Inputs.from_fmu_dict(inputs), names=names)
    assert np.max(ref["site_1_contact"]) == 1.0 and np.max(ref["F_contact_x"]) > 0.5
    dev = {k: float(np.max(np.abs(r[k] - ref[k]))) for k in names}
    assert dev["theta_x"] <= 1e-6 and dev["theta_y"] <= 1e-6, dev
    assert dev["F_contact_x"] <= 1e-6 * np.max(np.abs(ref["F_contact_x"])), dev
    assert dev["site_1_impulse_x"] <= 1e-6 * np.max(np.abs(ref["site_1_impulse_x"])), dev
    assert dev["site_1_impulse_y"] <= 1e-6 * np.max(np.abs(ref["site_1_impulse_y"])), dev
    assert np.array_equal(r["site_1_contact"], ref["site_1_contact"])


# ------------------------------------------------------------------------------------------------------------
# 9. FMI 2.0 vs FMI 3.0
# ------------------------------------------------------------------------------------------------------------
def test_fmi2_and_fmi3_identical(fmu, outputs):
    """Same scenario (position mode swing, wall contact, pulse, command change) through both FMUs: every output
    agrees to 1e-12 at every step."""
    params = dict(actuation=0.0, theta_x_start=0.8, dtheta_y_start=0.5, m_rod=0.005)
    inputs = obstacle_inputs(1, (1.0, 0.0, 0.0), -0.1)
    inputs.update({"pulse_1_onset": 0.20035, "pulse_1_duration": 2e-3, "pulse_1_peak": 0.5, "pulse_1_dir_x": 0.0,
                   "pulse_1_dir_y": 1.0, "pulse_1_dir_z": 0.0, "pulse_1_shape": 0.0, "u_cmd_1": 1e-3})
    sched = {300: {"u_cmd_2": -1e-3, "u_cmd_3": 2e-3}}
    n = 1000
    r2 = fmu.run(params, inputs, n_steps=n, names=outputs, schedule=sched, fmi=2, with_initial=True)
    r3 = fmu.run(params, inputs, n_steps=n, names=outputs, schedule=sched, fmi=3, with_initial=True)
    assert np.max(r3["site_1_contact"]) == 1.0 and np.max(np.abs(r3["site_1_impulse_y"])) > 0
    worst = max(outputs, key=lambda k: float(np.max(np.abs(r2[k] - r3[k]))))
    diff = float(np.max(np.abs(r2[worst] - r3[worst])))
    assert diff <= 1e-12, f"max |FMI2 - FMI3| = {diff:.3g} in {worst}"


# ------------------------------------------------------------------------------------------------------------
# 10. sphere obstacles (docs/fmu-interface.md): delta = r - |x - c|, n = (x - c)/|x - c|, delta_dot = -n.(v - v_c)
# ------------------------------------------------------------------------------------------------------------
SITE_NAMES = ["site_1_contact"] + [f"site_1_{q}_{a}" for q in ("ref", "force", "point", "impulse") for a in "xyz"]
SPHERE_NAMES = CONTACT_NAMES + ["sphere_1_force", "sphere_2_force", "F_external_x", "F_external_y",
                                "F_external_z"] + [n for n in SITE_NAMES if n not in CONTACT_NAMES]
SWING_PARAMS = dict(actuation=1.0, theta_x_start=0.6, dtheta_y_start=0.3)   # hanging swing, equal tensions


def sphere_inputs(k, c, radius, v=(0.0, 0.0, 0.0), stiffness=None, damping=None):
    out = {f"sphere_{k}_cx": c[0], f"sphere_{k}_cy": c[1], f"sphere_{k}_cz": c[2], f"sphere_{k}_radius": radius,
           f"sphere_{k}_vx": v[0], f"sphere_{k}_vy": v[1], f"sphere_{k}_vz": v[2]}
    if stiffness is not None:
        out[f"sphere_{k}_stiffness"] = stiffness
    if damping is not None:
        out[f"sphere_{k}_damping"] = damping
    return out


def _sphere_in_the_swing(radius, theta_x=-0.3, lateral=0.015):
    """A sphere whose surface the swinging tip (SWING_PARAMS) meets near theta_x, slightly off its path."""
    pos, J = make_oracle(SWING_PARAMS).tip((theta_x, 0.0))
    tangent = unit(J[:, 0])                      # the tip moves along -tangent there
    return pos - radius * tangent + np.array([0.0, lateral, 0.0])


def _vector(r, prefix, row=-1):
    return np.array([r[f"{prefix}{a}"][row] for a in "xyz"])


SPHERE_CASES = {
    # name: (exponent, [(slot, direction of x - c, penetration at t = 0, radius, centre velocity, k, alpha)])
    "static": (1.0, [(1, (-1.0, 0.2, -0.3), 3e-3, 0.05, (0.0, 0.0, 0.0), 2000.0, 0.3)]),
    "moving_exponent_1_5": (1.5, [(2, (0.3, -0.9, 0.2), 2e-3, 0.2, (0.1, -0.05, 0.02), 1e4, 0.5)]),
    "two_spheres": (1.0, [(1, (-1.0, 0.0, 0.0), 1e-3, 0.02, (0.0, 0.0, 0.0), 2000.0, 0.3),
                          (2, (0.0, -1.0, 0.2), 4e-3, 1.0, (0.0, 0.3, 0.0), 5000.0, 0.2)]),
}


@pytest.mark.parametrize("case", list(SPHERE_CASES))
def test_sphere_force_hunt_crossley(fmu, case):
    """After one short step (1e-8 s) the force of spheres placed at a known penetration is the closed-form
    Hunt-Crossley k delta^n (1 + 1.5 alpha delta_dot) along (x - c)/|x - c|, with the centre moved by v_c h and
    delta_dot = -n.(v - v_c) from the FMU's tip outputs (1e-9); penetration and direction are the ones placed;
    sphere_k_force is the normal force; the site truth is the tip's (flag 1, point = ref = tip, force = F_contact)."""
    exponent, spec = SPHERE_CASES[case]
    p0, _ = _tip0()
    inputs, spheres = {}, []
    for slot, direction, pen, radius, v, k, alpha in spec:
        c = p0 - (radius - pen) * unit(direction)
        inputs.update(sphere_inputs(slot, c, radius, v, stiffness=k, damping=alpha))
        spheres.append((slot, unit(direction), pen, c, radius, np.asarray(v), k, alpha))
    hs = 1e-8
    r = fmu.run(dict(CONTACT_PARAMS, contact_exponent=exponent), inputs, n_steps=1, names=SPHERE_NAMES, h=hs)
    tip, tip_v = _vector(r, "tip_"), _vector(r, "tip_v")
    total = np.zeros(3)
    for slot, direction, pen, c, radius, v, k, alpha in spheres:
        offset = tip - (c + v * hs)
        delta = radius - np.linalg.norm(offset)
        n = offset / np.linalg.norm(offset)
        assert delta == pytest.approx(pen, abs=1e-8) and np.linalg.norm(n - direction) < 1e-6
        normal_force = k * delta**exponent * (1.0 + 1.5 * alpha * -(n @ (tip_v - v)))
        assert r[f"sphere_{slot}_force"][-1] == pytest.approx(normal_force, rel=1e-9)
        total += normal_force * n
    force = _vector(r, "F_contact_")
    assert np.linalg.norm(total) > 0.5
    assert np.linalg.norm(force - total) <= 1e-9 * np.linalg.norm(total), (force, total)
    assert r["site_1_contact"][-1] == 1.0
    assert np.array_equal(_vector(r, "site_1_force_"), force + _vector(r, "F_external_"))
    assert np.array_equal(_vector(r, "site_1_point_"), tip) and np.array_equal(_vector(r, "site_1_ref_"), tip)


@pytest.mark.parametrize("mu", [0.3, 0.8])
def test_sphere_friction_opposes_slip(fmu, mu):
    """The half-space's regularised Coulomb law on a sphere: -mu F_n tanh(|v_t|/v_eps) v_t/|v_t|, v_t the tip's
    velocity relative to the centre, tangential to the sphere's normal (1e-9 relative)."""
    p0, _ = _tip0()
    direction, radius, pen = unit((-1.0, 0.0, -1.0)), 0.1, 1.5e-3
    velocity = np.array([0.03, 0.05, -0.03])              # tangential to the normal: the sphere slides by
    c = p0 - (radius - pen) * direction
    params = dict(CONTACT_PARAMS, friction_mu=mu, friction_v_eps=2e-3)
    hs = 1e-8
    r = fmu.run(params, sphere_inputs(1, c, radius, tuple(velocity)), n_steps=1, names=SPHERE_NAMES, h=hs)
    tip, tip_v = _vector(r, "tip_"), _vector(r, "tip_v")
    offset = tip - (c + velocity * hs)
    n = offset / np.linalg.norm(offset)
    relative = tip_v - velocity
    tangential = relative - (relative @ n) * n
    normal_force = 2000.0 * (radius - np.linalg.norm(offset)) * (1.0 + 1.5 * 0.3 * -(n @ relative))
    slip = np.linalg.norm(tangential)
    expected = normal_force * n - mu * normal_force * math.tanh(slip / 2e-3) * tangential / slip
    force = _vector(r, "F_contact_")
    assert slip > 0.01 and normal_force > 1.0
    assert np.linalg.norm(force - expected) <= 1e-9 * np.linalg.norm(expected), (force, expected)
    assert r["sphere_1_force"][-1] == pytest.approx(normal_force, rel=1e-9)


def test_sphere_inactive_clear_and_at_its_centre(fmu):
    """Radius 0 disables a slot even with its centre on the tip (a negative one is outside the declared range and
    refused when set); a sphere 1 mm clear gives exactly
    0; a tip exactly at the centre gets a finite force k r (1 + 1.5 alpha delta_dot) along +z (the documented
    fallback normal), and the run stays finite."""
    names = SPHERE_NAMES + THETA
    r0 = fmu.run(CONTACT_PARAMS, None, n_steps=0, names=["tip_x", "tip_y", "tip_z", "tip_vz"], with_initial=True)
    tip, tip_vz = _vector(r0, "tip_", 0), r0["tip_vz"][0]
    r = fmu.run(CONTACT_PARAMS, sphere_inputs(1, tip, 0.0), n_steps=1, names=names, with_initial=True)
    assert np.all(r["sphere_1_force"] == 0.0) and np.all(r["site_1_contact"] == 0.0)
    with pytest.raises(FMUError, match="sphere_1_radius = -0.1: outside its declared range"):
        fmu.run(CONTACT_PARAMS, sphere_inputs(1, tip, -0.1), n_steps=1, names=names)
    r = fmu.run(CONTACT_PARAMS, sphere_inputs(2, tip + np.array([0.0, 0.0, 0.051]), 0.05), n_steps=1, names=names,
                h=1e-8)
    assert [r[k][-1] for k in ("sphere_2_force", "F_contact_x", "F_contact_y", "F_contact_z", "site_1_contact")] \
        == [0.0] * 5
    r = fmu.run(CONTACT_PARAMS, sphere_inputs(1, tip, 0.01), n_steps=5, names=names, with_initial=True)
    assert all(np.all(np.isfinite(v)) for v in r.values())
    expected = 2000.0 * 0.01 * (1.0 + 1.5 * 0.3 * -tip_vz)
    assert r["sphere_1_force"][0] == pytest.approx(expected, rel=1e-12)
    assert np.array_equal(_vector(r, "F_contact_", 0), np.array([0.0, 0.0, r["sphere_1_force"][0]]))


@pytest.mark.parametrize("exponent,stiffness", [(1.0, 2000.0), (1.5, 1e5)])
def test_undamped_sphere_bounce_conserves_energy(fmu, exponent, stiffness):
    """Frictionless, alpha = 0, a fixed sphere in the path of an undamped swing (B = 0, equal tensions, gravity
    on): kinetic + bending + gravity + the contact potential k delta^(n+1)/(n+1), from the outputs, is the same
    after the bounce as before it and drifts during it by less than 2e-4 of the oscillation energy (the contact
    held > 50 % of it); with a 4x finer substep the drift falls below 3e-6 (it is integration error)."""
    radius = 0.05
    c = _sphere_in_the_swing(radius)
    params = dict(SWING_PARAMS, B=0.0, contact_exponent=exponent)
    inputs = sphere_inputs(1, c, radius, stiffness=stiffness, damping=0.0)
    names = ["tip_x", "tip_y", "tip_z", "tip_vx", "tip_vy", "tip_vz", "theta_x", "theta_y", "sphere_1_force",
             "site_1_contact"]
    m, g = P0.m_tip, np.array([P0.g_x, P0.g_y, P0.g_z])

    def energy(substep):
        r = fmu.run(dict(params, substep=substep), inputs, n_steps=500, names=names, with_initial=True)
        pos, vel = np.stack([r[f"tip_{a}"] for a in "xyz"], 1), np.stack([r[f"tip_v{a}"] for a in "xyz"], 1)
        delta = np.maximum(radius - np.linalg.norm(pos - c, axis=1), 0.0)
        contact = stiffness * delta ** (exponent + 1) / (exponent + 1)
        E = 0.5 * m * np.sum(vel**2, 1) + 0.5 * K_B * (r["theta_x"]**2 + r["theta_y"]**2) - m * pos @ g + contact
        return r, E, contact

    r, E, contact = energy(P0.substep)
    touching = np.flatnonzero(r["site_1_contact"])
    assert len(touching) >= 3 and np.all(np.diff(touching) == 1) and touching[-1] < len(E) - 1, touching
    assert np.array_equal(touching, np.flatnonzero(r["sphere_1_force"]))
    E_osc = E[0] - (-m * P0.g_z * P0.s)                       # above rest at theta = 0
    assert np.max(contact) > 0.5 * E_osc
    assert abs(E[touching[-1] + 1] - E[touching[0] - 1]) <= 2e-4 * E_osc
    assert np.max(np.abs(E - E[0])) <= 2e-4 * E_osc
    _, E_fine, _ = energy(P0.substep / 4)
    assert np.max(np.abs(E_fine - E_fine[0])) <= 3e-6 * E_osc


def test_large_sphere_tends_to_the_tangent_half_space(fmu):
    """A sphere whose surface is the tangent plane of a half-space at the tip (same penetration and normal there)
    gives the half-space's force history to O(1/r): over 60 ms of a tip bouncing off it the largest force
    difference shrinks 10x per 10x radius, down to < 2e-6 of the peak at r = 100 m."""
    p0, v0 = _tip0()
    n = unit(-unit(v0) + np.array([0.0, 0.3, 0.0]))          # the tip runs obliquely into it
    pen = 1e-3
    names = ["F_contact_x", "F_contact_y", "F_contact_z", "site_1_contact"]
    plane = fmu.run(CONTACT_PARAMS, obstacle_inputs(1, n, float(n @ p0) + pen), n_steps=60, names=names)
    F_plane = np.stack([plane[k] for k in names[:3]], 1)
    peak = np.max(np.linalg.norm(F_plane, axis=1))
    assert peak > 1.0 and 0 < np.sum(plane["site_1_contact"]) < 60       # it bounces off
    errors = []
    for radius in (1.0, 10.0, 100.0):
        sphere = fmu.run(CONTACT_PARAMS, sphere_inputs(1, p0 - (radius - pen) * n, radius), n_steps=60, names=names)
        F_sphere = np.stack([sphere[k] for k in names[:3]], 1)
        errors.append(float(np.max(np.linalg.norm(F_sphere - F_plane, axis=1))) / peak)
    assert errors[2] < 2e-6, errors
    for coarse, fine in zip(errors, errors[1:]):
        assert 7.0 < coarse / fine < 13.0, errors


@pytest.mark.parametrize("theta", [(0.0, 0.0), (1e-9, -2e-9), (0.3, 0.1), (0.5 - 1e-9, 0.0), (0.4, -0.3001),
                                   (2.0, -1.5), (-3.0, 1.0)])
def test_site_unobservable_direction(fmu, oracle_model, theta):
    """site_1_unobservable = J_theta_x x J_theta_y / |.| of the oracle's sympy Jacobian at the FMU's theta
    (1e-12), a unit vector orthogonal to both columns; the tip tangent +z when straight."""
    names = THETA + [f"site_1_unobservable_{a}" for a in "xyz"]
    params = dict(actuation=1.0, theta_x_start=theta[0], theta_y_start=theta[1], dtheta_x_start=0.4)
    r = fmu.run(params, None, n_steps=3, names=names, with_initial=True)
    oracle = make_oracle(params)
    for row in range(len(r["theta_x"])):
        _, J = oracle.tip((r["theta_x"][row], r["theta_y"][row]))
        expected = np.cross(J[:, 0], J[:, 1])
        expected /= np.linalg.norm(expected)
        got = _vector(r, "site_1_unobservable_", row)
        assert np.max(np.abs(got - expected)) < 1e-12, (row, got, expected)
    if theta == (0.0, 0.0):
        assert np.array_equal(_vector(r, "site_1_unobservable_", 0), np.array([0.0, 0.0, 1.0]))


def test_site_unobservable_is_zero_where_the_rank_is_lost(fmu):
    """At T = 2 pi the section's J_theta has rank 1 (the tip circle closes): no single direction, the 0 vector."""
    r = fmu.run(dict(actuation=1.0, theta_x_start=2 * math.pi), None, n_steps=0,
                names=[f"site_1_unobservable_{a}" for a in "xyz"], with_initial=True)
    assert [r[f"site_1_unobservable_{a}"][0] for a in "xyz"] == [0.0, 0.0, 0.0]


def test_site_impulse_is_the_integral_of_site_force(fmu):
    """A sphere bounce and a tilted half-sine pulse: site_1_impulse of each 1 ms step equals Simpson's rule on
    site_1_force sampled every 10 us by a second run with the same 10 us substeps (1e-5 of the largest impulse);
    site_1_contact (at the step end) is 1 only in steps with an impulse, which it misses only where a contact
    ended inside the step (once per episode)."""
    from scipy.integrate import simpson
    radius = 0.05
    params = dict(SWING_PARAMS, substep=1e-5)
    inputs = sphere_inputs(1, _sphere_in_the_swing(radius), radius)
    inputs.update({"pulse_1_onset": 0.10036, "pulse_1_duration": 2.5e-3, "pulse_1_peak": 0.5,
                   "pulse_1_dir_x": 0.0, "pulse_1_dir_y": 0.6, "pulse_1_dir_z": 0.8})
    n, fine = 300, 100
    coarse = fmu.run(params, inputs, n_steps=n, names=[f"site_1_impulse_{a}" for a in "xyz"] + ["site_1_contact"])
    sampled = fmu.run(params, inputs, n_steps=n * fine, names=[f"site_1_force_{a}" for a in "xyz"], h=H / fine,
                      with_initial=True)
    impulse = np.stack([coarse[f"site_1_impulse_{a}"] for a in "xyz"], 1)
    force = np.stack([sampled[f"site_1_force_{a}"] for a in "xyz"], 1)
    quadrature = np.array([simpson(force[k * fine:(k + 1) * fine + 1], dx=H / fine, axis=0) for k in range(n)])
    largest = np.max(np.abs(impulse))
    assert largest > 1e-3
    assert np.max(np.abs(impulse - quadrature)) <= 1e-5 * largest
    touched, flagged = np.any(impulse != 0.0, axis=1), coarse["site_1_contact"] == 1.0
    assert np.sum(flagged) >= 5 and np.all(touched[flagged]) and np.sum(touched & ~flagged) == 2


def test_moving_sphere_bounce_matches_oracle(fmu, oracle_model):
    """A sphere moving into the swing (its centre input advanced every step, as the rig does), with damping:
    theta, the contact force and the per-step impulse agree with the oracle's own sphere model to 1e-6."""
    radius, v = 0.04, np.array([0.2, 0.0, 0.05])
    c0 = _sphere_in_the_swing(radius, theta_x=-0.2) - v * 0.3
    inputs = sphere_inputs(2, c0, radius, tuple(v))
    schedule = {k: dict(zip(("sphere_2_cx", "sphere_2_cy", "sphere_2_cz"), c0 + v * k * H)) for k in range(500)}
    names = THETA + ["F_contact_x", "F_contact_y", "site_1_impulse_x", "site_1_impulse_z", "site_1_contact"]
    r = fmu.run(SWING_PARAMS, inputs, n_steps=500, names=names, schedule=schedule)
    _, ref = make_oracle(SWING_PARAMS).simulate(500 * H, inputs=Inputs.from_fmu_dict(inputs), schedule=schedule,
                                                names=names)
    assert np.max(ref["site_1_contact"]) == 1.0 and np.max(np.abs(ref["F_contact_x"])) > 0.5
    dev = {k: float(np.max(np.abs(r[k] - ref[k]))) for k in names}
    assert dev["theta_x"] <= 1e-6 and dev["theta_y"] <= 1e-6, dev
    for k in names[2:6]:
        assert dev[k] <= 1e-6 * np.max(np.abs(ref[k])), dev
    assert np.array_equal(r["site_1_contact"], ref["site_1_contact"])
