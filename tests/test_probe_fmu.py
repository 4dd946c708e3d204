"""The Probe test robot (tests/robots/probe/fmu/), built from outside fmus/ with fmus/cmake/AddFmu.cmake by
harness.fmus.build_project: a clean validator, the rig-facing interface of docs/fmu-interface.md, and its physics
against closed forms — the damped harmonic oscillator (sympy-checked), static deflection F/k, Hunt–Crossley at a
known penetration, a static wall equilibrium, and momentum balance under a pulse."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
import sympy as sp
from fmpy import read_model_description

from harness import fmus
from harness.plant import Plant, find_fmu

H = 1e-3
M, K, C = 0.2, 400.0, 2.0                     # the Probe's documented defaults
XYZ = "xyz"


@pytest.fixture
def probe(probe_fmu_dir, monkeypatch):
    """Path of the FMI 3.0 Probe, found the way the rig finds any FMU (HARNESS_FMU_PATH)."""
    monkeypatch.setenv("HARNESS_FMU_PATH", str(probe_fmu_dir))
    return find_fmu("Probe", 3)


def run(path, params=None, inputs=None, n_steps=1, names=(), h=H, with_initial=False):
    """Fresh instance: parameters, inputs, initialise at 0, n_steps steps of h; outputs after each step."""
    rows = []
    with Plant(path) as plant:
        plant.set_parameters(dict(params or {}))
        plant.set_inputs(dict(inputs or {}))
        plant.initialize(0.0)
        if with_initial:
            rows.append(plant.get_many(list(names)))
        for n in range(n_steps):
            plant.do_step(n * h, h)
            rows.append(plant.get_many(list(names)))
    table = np.asarray(rows, dtype=float)
    return {name: table[:, j] for j, name in enumerate(names)}


def vector(r, prefix, row=-1):
    return np.array([r[f"{prefix}{a}"][row] for a in XYZ])


def test_built_from_outside_fmus_and_validates(probe_fmu_dir, probe):
    paths = fmus.list_fmus([probe_fmu_dir])
    assert sorted(p.relative_to(probe_fmu_dir).as_posix() for p in paths) == ["fmi2/Probe.fmu", "fmi3/Probe.fmu"]
    assert fmus.validate(paths) == {p: [] for p in paths}
    assert probe == probe_fmu_dir / "fmi3" / "Probe.fmu"


def test_exposes_the_rig_facing_interface(probe):
    """One site without unobservable outputs, one pulse, half-space slots 1-2 and sphere slot 1, all Float64 with the
    interface's causality and units; the robot's own sensors and command."""
    variables = {v.name: v for v in read_model_description(str(probe)).modelVariables}
    expected = {"site_1_contact": ("output", None)}
    for a in XYZ:
        expected.update({f"site_1_ref_{a}": ("output", "m"), f"site_1_force_{a}": ("output", "N"),
                         f"site_1_point_{a}": ("output", "m"), f"site_1_impulse_{a}": ("output", "N.s"),
                         f"pulse_1_dir_{a}": ("input", None), f"F_cmd_{a}": ("input", "N"),
                         f"pos_{a}": ("output", "m"), f"vel_{a}": ("output", "m/s"),
                         f"spring_force_{a}": ("output", "N")})
    expected.update({"pulse_1_onset": ("input", "s"), "pulse_1_duration": ("input", "s"),
                     "pulse_1_peak": ("input", "N"), "pulse_1_shape": ("input", None)})
    for k in (1, 2):
        for f, unit in [("nx", None), ("ny", None), ("nz", None), ("d", "m"), ("vx", "m/s"), ("vy", "m/s"),
                        ("vz", "m/s"), ("stiffness", "N/m"), ("damping", "s/m"), ("stiffening", "m")]:
            expected[f"obstacle_{k}_{f}"] = ("input", unit)
        expected[f"obstacle_{k}_force"] = ("output", "N")
    for f, unit in [("cx", "m"), ("cy", "m"), ("cz", "m"), ("radius", "m"), ("vx", "m/s"), ("vy", "m/s"),
                    ("vz", "m/s"), ("stiffness", "N/m"), ("damping", "s/m"), ("stiffening", "m")]:
        expected[f"sphere_1_{f}"] = ("input", unit)
    expected["sphere_1_force"] = ("output", "N")
    assert {n: (variables[n].causality, variables[n].unit) for n in expected if n in variables} == expected
    assert all(v.type == "Float64" for v in variables.values())
    groups = [n for n in variables if re.match(r"(site|pulse|obstacle|sphere)_\d+_", n)]
    assert set(groups) == {n for n in expected if re.match(r"(site|pulse|obstacle|sphere)_\d+_", n)}
    assert variables["substep"].causality == "parameter"
    assert (float(variables["m"].start), float(variables["k"].start), float(variables["c"].start)) == (M, K, C)
    assert float(variables["sphere_1_stiffness"].start) == 2000.0


@pytest.fixture(scope="module")
def oscillator():
    """x(t) of m x'' + c x' + k x = 0 in closed form, checked by sympy against the ODE and the initial values."""
    t, m, k, c, x0, v0 = sp.symbols("t m k c x0 v0", positive=True)
    omega = sp.sqrt(k / m)
    zeta = c / (2 * sp.sqrt(k * m))
    omega_d = omega * sp.sqrt(1 - zeta**2)
    x = sp.exp(-zeta * omega * t) * (x0 * sp.cos(omega_d * t)
                                     + (v0 + zeta * omega * x0) / omega_d * sp.sin(omega_d * t))
    values = {m: sp.Rational(1, 5), k: 400, c: 2}            # the defaults, exactly (underdamped: zeta = 0.11)
    residual = (m * sp.diff(x, t, 2) + c * sp.diff(x, t) + k * x).subs(values)
    assert sp.simplify(residual) == 0
    assert sp.simplify(x.subs(t, 0)) == x0 and sp.simplify(sp.diff(x, t).subs(t, 0)) == v0
    position = sp.lambdify((t, x0, v0), x.subs(values), "numpy")
    velocity = sp.lambdify((t, x0, v0), sp.diff(x, t).subs(values), "numpy")
    return position, velocity


def test_free_oscillation_is_the_damped_harmonic_solution(probe, oscillator):
    """From (x0, v0) in every axis, with no force: position and velocity at every 1 ms step over 1.5 s within
    1e-8 of the amplitude of the closed form; the spring output is -k x."""
    position, velocity = oscillator
    x0, v0 = np.array([0.01, -0.004, 0.002]), np.array([0.0, 0.3, -0.1])
    params = {f"pos_{a}_start": x0[i] for i, a in enumerate(XYZ)} | {f"vel_{a}_start": v0[i] for i, a in enumerate(XYZ)}
    n = 1500
    names = [f"{q}_{a}" for q in ("pos", "vel", "spring_force") for a in XYZ]
    r = run(probe, params, None, n, names, with_initial=True)
    t = np.arange(n + 1) * H
    for i, a in enumerate(XYZ):
        amplitude = math.hypot(x0[i], v0[i] / math.sqrt(K / M))
        assert np.max(np.abs(r[f"pos_{a}"] - position(t, x0[i], v0[i]))) <= 1e-8 * amplitude, a
        assert np.max(np.abs(r[f"vel_{a}"] - velocity(t, x0[i], v0[i]))) <= 1e-8 * amplitude * math.sqrt(K / M), a
        assert np.array_equal(r[f"spring_force_{a}"], -K * r[f"pos_{a}"])
    assert abs(r["pos_x"][-1]) < 0.01 * x0[0]                 # it really decayed (e^(-zeta omega t) = 5.5e-4)


def test_static_deflection_under_command_and_gravity(probe):
    """A constant F_cmd and gravity: the mass settles at (F + m g)/k (1e-9 m) and the spring holds -(F + m g)."""
    force, gravity = np.array([1.0, -2.0, 0.5]), np.array([0.0, 0.0, -9.81])
    params = {f"g_{a}": gravity[i] for i, a in enumerate(XYZ)}
    inputs = {f"F_cmd_{a}": force[i] for i, a in enumerate(XYZ)}
    names = [f"{q}_{a}" for q in ("pos", "vel", "spring_force") for a in XYZ] + ["site_1_contact"]
    r = run(probe, params, inputs, 4000, names)
    expected = (force + M * gravity) / K
    assert np.max(np.abs(vector(r, "pos_") - expected)) < 1e-9
    assert np.max(np.abs(vector(r, "vel_"))) < 1e-7
    assert np.max(np.abs(vector(r, "spring_force_") + force + M * gravity)) < 1e-6
    assert np.all(r["site_1_contact"] == 0.0)                  # a command is not a contact


SITE = ["site_1_contact"] + [f"site_1_{q}_{a}" for q in ("ref", "force", "point", "impulse") for a in XYZ]


@pytest.mark.parametrize("exponent", [1.0, 1.5])
def test_wall_force_is_hunt_crossley(probe, exponent):
    """The mass moving into a moving tilted wall at 2 mm penetration: after a 1e-8 s step the contact force is
    k_c delta^n (1 + 1.5 alpha delta_dot) n with delta, delta_dot from the outputs and the wall moved by v h
    (1e-9); obstacle_1_force is its magnitude; the site truth is the mass's."""
    n = np.array([-1.0, 0.3, 0.2]) / math.sqrt(1.13)
    wall_v, v0 = np.array([0.05, 0.0, -0.02]), np.array([0.4, -0.1, 0.0])
    d = 2e-3                                                   # the mass starts at the origin: delta = d
    k_c, alpha = 5000.0, 0.4
    params = {"contact_exponent": exponent} | {f"vel_{a}_start": v0[i] for i, a in enumerate(XYZ)}
    inputs = {"obstacle_1_nx": n[0], "obstacle_1_ny": n[1], "obstacle_1_nz": n[2], "obstacle_1_d": d,
              "obstacle_1_vx": wall_v[0], "obstacle_1_vy": wall_v[1], "obstacle_1_vz": wall_v[2],
              "obstacle_1_stiffness": k_c, "obstacle_1_damping": alpha}
    hs = 1e-8
    r = run(probe, params, inputs, 1, [f"{q}_{a}" for q in ("pos", "vel") for a in XYZ] + SITE +
            ["obstacle_1_force", "obstacle_2_force", "sphere_1_force"], h=hs)
    pos, vel = vector(r, "pos_"), vector(r, "vel_")
    delta = d + n @ wall_v * hs - n @ pos
    normal_force = k_c * delta**exponent * (1.0 + 1.5 * alpha * (n @ (wall_v - vel)))
    assert delta == pytest.approx(d, abs=1e-8) and normal_force > 0.3
    assert r["obstacle_1_force"][-1] == pytest.approx(normal_force, rel=1e-9)
    assert np.linalg.norm(vector(r, "site_1_force_") - normal_force * n) <= 1e-9 * normal_force
    assert (r["obstacle_2_force"][-1], r["sphere_1_force"][-1], r["site_1_contact"][-1]) == (0.0, 0.0, 1.0)
    assert np.array_equal(vector(r, "site_1_point_"), pos) and np.array_equal(vector(r, "site_1_ref_"), pos)


def test_sphere_force_is_hunt_crossley(probe):
    """The mass 3 mm inside a moving sphere: k_c delta (1 + 1.5 alpha delta_dot) along (x - c)/|x - c|, with
    delta = r - |x - c(t)| and delta_dot = -n.(v - v_c) from the outputs (1e-9)."""
    direction, radius, v0, v_c = np.array([0.6, 0.0, -0.8]), 0.03, np.array([-0.2, 0.1, 0.3]), np.array([0.1, 0, 0])
    centre = -(radius - 3e-3) * direction
    params = {f"vel_{a}_start": v0[i] for i, a in enumerate(XYZ)}
    inputs = {f"sphere_1_c{a}": centre[i] for i, a in enumerate(XYZ)} | {f"sphere_1_v{a}": v_c[i] for i, a in
                                                                          enumerate(XYZ)} | {"sphere_1_radius": radius}
    hs = 1e-8
    r = run(probe, params, inputs, 1, [f"{q}_{a}" for q in ("pos", "vel") for a in XYZ] + SITE + ["sphere_1_force"],
            h=hs)
    offset = vector(r, "pos_") - (centre + v_c * hs)
    n = offset / np.linalg.norm(offset)
    normal_force = 2000.0 * (radius - np.linalg.norm(offset)) * (1.0 + 1.5 * 0.3 * -(n @ (vector(r, "vel_") - v_c)))
    assert np.linalg.norm(n - direction) < 1e-6 and normal_force > 5.0
    assert r["sphere_1_force"][-1] == pytest.approx(normal_force, rel=1e-9)
    assert np.linalg.norm(vector(r, "site_1_force_") - normal_force * n) <= 1e-9 * normal_force


def test_wall_equilibrium_in_closed_form(probe):
    """F_cmd pushes the mass into the wall x < w (slot 2): at rest -k x - k_c (x - w) + F = 0, so
    x = (F + k_c w)/(k + k_c) and the wall holds k_c (x - w) (1e-9)."""
    F, w, k_c = 2.0, 1e-3, 2000.0
    names = ["pos_x", "pos_y", "pos_z", "vel_x", "obstacle_2_force", "site_1_force_x", "site_1_contact"]
    r = run(probe, None, {"F_cmd_x": F, "obstacle_2_nx": -1.0, "obstacle_2_d": -w}, 4000, names)
    x = (F + k_c * w) / (K + k_c)
    assert r["pos_x"][-1] == pytest.approx(x, abs=1e-9)
    assert r["obstacle_2_force"][-1] == pytest.approx(k_c * (x - w), rel=1e-6)
    assert r["site_1_force_x"][-1] == pytest.approx(-k_c * (x - w), rel=1e-6)
    assert (r["pos_y"][-1], r["pos_z"][-1], r["site_1_contact"][-1]) == (0.0, 0.0, 1.0)


@pytest.mark.parametrize("shape,share", [(1.0, 1.0), (0.0, 2 / math.pi)])
def test_pulse_momentum_balance(probe, shape, share):
    """A free mass (k = c = 0) hit by a pulse off the step grid: m v after it = peak duration share dir (rectangle
    exactly, 1e-12; half-sine 2/pi, 1e-9) = the sum of site_1_impulse; site_1_contact is 1 while it acts."""
    direction = np.array([0.0, 0.6, 0.8])
    onset, duration, peak = 0.01037, 4.5e-3, 0.5
    inputs = {"pulse_1_onset": onset, "pulse_1_duration": duration, "pulse_1_peak": peak, "pulse_1_shape": shape}
    inputs |= {f"pulse_1_dir_{a}": 2.0 * direction[i] for i, a in enumerate(XYZ)}        # normalised by the FMU
    names = [f"vel_{a}" for a in XYZ] + SITE
    r = run(probe, {"k": 0.0, "c": 0.0}, inputs, 30, names)
    expected = peak * duration * share * direction
    tolerance = 1e-12 if shape == 1.0 else 1e-9
    assert np.max(np.abs(M * vector(r, "vel_") - expected)) <= tolerance
    impulse = np.stack([r[f"site_1_impulse_{a}"] for a in XYZ], 1)
    assert np.max(np.abs(impulse.sum(0) - expected)) <= tolerance
    t_end = (np.arange(30) + 1) * H
    assert np.array_equal(r["site_1_contact"] == 1.0, (t_end > onset) & (t_end <= onset + duration))


def test_fmi2_and_fmi3_agree(probe_fmu_dir, probe):
    params = {"pos_x_start": 0.01, "vel_y_start": 0.2, "g_z": -9.81}
    inputs = {"obstacle_1_nz": 1.0, "obstacle_1_d": -0.004, "F_cmd_x": 0.3, "sphere_1_cx": 0.0, "sphere_1_cy": 0.01,
              "sphere_1_cz": 0.0, "sphere_1_radius": 0.008, "pulse_1_onset": 0.05, "pulse_1_duration": 0.01,
              "pulse_1_peak": 1.0}
    with Plant(probe) as plant:
        names = plant.names("output")
    a = run(probe, params, inputs, 400, names)
    b = run(probe_fmu_dir / "fmi2" / "Probe.fmu", params, inputs, 400, names)
    assert max(np.max(np.abs(a[n] - b[n])) for n in names) <= 1e-12
    assert np.max(a["obstacle_1_force"]) > 0 and np.max(a["sphere_1_force"]) > 0
