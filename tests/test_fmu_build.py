"""The built FMUs, every robot's (tests/fmu_profiles.py): fmpy's validator is clean, the shipped sources rebuild into
an identical binary behaviour, FMI 2.0 and 3.0 agree, and the model description carries every MODELS.md §4a/§4b
parameter with its unit."""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.build import build_platform_binary

from fmu_profiles import PROFILES, ROBOT_MODELS
from harness import fmus
from harness.plant import Plant, find_fmu

# MODELS.md §4a table (the sensor rows live in fixtures/sensors/): name -> (default, unit)
TENDRIL_TABLE = {
    "s": (0.931, "m"), "m_tip": (0.012, "kg"), "m_rod": (0.0, "kg"), "R": (0.005, "m"), "EI": (0.158, "N.m2"),
    "k_t": (5000.0, "N/m"), "c_t": (2.0, "N.s/m"), "T0": (5.0, "N"), "B": (6.1e-3, "N.m.s/rad"),
    "g_x": (0.0, "m/s2"), "g_y": (0.0, "m/s2"), "g_z": (9.81, "m/s2"), "T_max": (222.0, "N"),
    "tau_m": (0.01, "s"),
}
# MODELS.md §4b defaults (the sensor rows live in fixtures/sensors/)
OCTARM_TABLE = {
    "m_1": (0.8, "kg"), "m_2": (0.6, "kg"), "m_3": (0.5, "kg"), "R_1": (0.033, "m"), "R_2": (0.033, "m"),
    "R_3": (0.033, "m"), "n_par_1": (2.0, "1"), "n_par_2": (1.0, "1"), "n_par_3": (1.0, "1"), "L0": (0.30, "m"),
    "braid_angle": (1.2217304763960306, "rad"), "rest_diameter": (0.030, "m"), "k_m": (1500.0, "N/m"),
    "c_m": (30.0, "N.s/m"), "tau_p": (0.15, "s"), "gamma": (1.2, "1"), "p_max": (700e3, "Pa"),
    "p_atm": (101.3e3, "Pa"), "g_x": (0.0, "m/s2"), "g_y": (0.0, "m/s2"), "g_z": (9.81, "m/s2"),
}
# MODELS.md §4c table (the sensor rows live in fixtures/sensors/)
ARM_TABLE = {
    "m_upper": (1.5, "kg"), "com_upper": (0.15, "m"), "m_fore": (1.0, "kg"), "com_fore": (0.12, "m"),
    "upper_length": (0.30, "m"), "fore_length": (0.30, "m"), "link_radius": (0.03, "m"),
    "K_J_1": (295.0, "N.m/rad"), "K_J_2": (248.0, "N.m/rad"), "K_J_3": (106.0, "N.m/rad"), "K_J_4": (106.0, "N.m/rad"),
    "D_J_1": (0.15, "N.m.s/rad"), "D_J_4": (0.15, "N.m.s/rad"), "B_m_1": (0.02, "kg.m2"), "B_m_2": (0.02, "kg.m2"),
    "B_m_3": (0.01, "kg.m2"), "B_m_4": (0.01, "kg.m2"), "D_m_1": (0.05, "N.m.s/rad"), "D_m_3": (0.05, "N.m.s/rad"),
    "tau_C_2": (0.1, "N.m"), "tau_C_4": (0.1, "N.m"), "g_x": (9.81, "m/s2"), "g_y": (0.0, "m/s2"),
    "g_z": (0.0, "m/s2"), "skin_pitch_around": (0.0215, "m"), "skin_pitch_along": (0.022, "m"),
    "skin_first_along": (0.05, "m"), "skin_sigma": (0.010, "m"),
}
TABLES = {"Tendril": TENDRIL_TABLE, "OctArm": OCTARM_TABLE, "Arm": ARM_TABLE}
BOTH = [(model, version) for model in ROBOT_MODELS for version in (3, 2)]


@pytest.mark.parametrize("model, version", BOTH)
def test_validator_reports_nothing(built_fmus, model, version):
    path = find_fmu(model, version)
    assert fmus.validate([path]) == {path: []}


def test_cli_validate_and_list(built_fmus):
    validate = subprocess.run([sys.executable, "-m", "harness.cli", "fmus", "validate"], capture_output=True, text=True)
    assert validate.returncode == 0, validate.stdout + validate.stderr
    listing = subprocess.run([sys.executable, "-m", "harness.cli", "fmus", "list"], capture_output=True, text=True)
    paths = [Path(line) for line in listing.stdout.splitlines()]
    assert {p.name for p in paths} == {f"{model}.fmu" for model in ROBOT_MODELS}
    assert len(paths) == 2 * len(ROBOT_MODELS) and all(p.is_file() for p in paths)


@pytest.mark.parametrize("model", ROBOT_MODELS)
def test_description_has_every_table_parameter_with_unit(built_fmus, model):
    assert set(TABLES) == set(ROBOT_MODELS)
    variables = {v.name: v for v in read_model_description(str(find_fmu(model, 3))).modelVariables}
    for name, (default, unit) in TABLES[model].items():
        assert variables[name].causality == "parameter", name
        assert float(variables[name].start) == pytest.approx(default), name
        assert (variables[name].unit or "1") == unit, name  # "1": dimensionless, written without a unit
    contacts = [n for n in variables if n.startswith("obstacle_") and n.endswith("_stiffness")]
    assert len(contacts) == PROFILES[model].slots[0] and all(float(variables[n].start) == 2000.0 for n in contacts)


@pytest.mark.parametrize("model, version", BOTH)
def test_fmu_ships_sources_and_build_description(built_fmus, model, version):
    path = find_fmu(model, version)
    names = set(zipfile.ZipFile(path).namelist())
    assert {"sources/model.c", "sources/fmu_layer.c", "sources/model_config.h"} <= names
    assert ("sources/buildDescription.xml" in names) == (version == 3)
    assert f"sources/fmi{version}_api.c" in names and f"sources/fmi{5 - version}_api.c" not in names


def _swing(path: Path, model: str, steps: int = 1500) -> list[list[float]]:
    profile = PROFILES[model]
    with Plant(path) as plant:
        plant.set_parameters(profile.swing_parameters)
        plant.set_inputs(profile.swing_inputs)
        plant.initialize(0.0)
        binding = plant.bind([], list(profile.swing_outputs))
        trajectory = []
        for n in range(steps):
            binding.step(n * 1e-3, 1e-3)
            trajectory.append(list(binding.outputs))
    return trajectory


@pytest.mark.parametrize("model, version", BOTH)
def test_rebuilt_from_shipped_sources_gives_same_trajectory(tmp_path, built_fmus, model, version):
    if shutil.which("cmake") is None:
        pytest.fail("cmake is required to rebuild the FMU from its sources")
    original = find_fmu(model, version)
    unzipdir = Path(extract(str(original), unzipdir=str(tmp_path / "unzipped")))
    shutil.rmtree(unzipdir / "binaries")
    build_dir = tmp_path / "build"
    build_dir.mkdir()
    build_platform_binary(unzipdir, build_dir=build_dir,
                          cmake_options={"CMAKE_C_FLAGS:STRING": "-ffp-contract=off -fno-fast-math"})
    rebuilt = tmp_path / f"rebuilt-fmi{version}" / f"{model}.fmu"
    rebuilt.parent.mkdir()
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipdir)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    assert _swing(rebuilt, model) == _swing(original, model)


@pytest.mark.parametrize("model", ROBOT_MODELS)
def test_fmi2_and_fmi3_agree(built_fmus, model):
    a, b = _swing(find_fmu(model, 3), model), _swing(find_fmu(model, 2), model)
    moved = max(abs(x - y) for x, y in zip(a[0], a[-1]))
    assert moved > 1e-3  # the swing really moves
    assert max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra, rb)) <= 1e-12


# How each README table folds indexed variables into one row: (pattern, placeholder), applied in order.
README_FOLDS = {
    "Tendril": [(r"^obstacle_\d+_", "obstacle_<k>_"), (r"^sphere_\d+_", "sphere_<k>_")],
    "OctArm": [(r"^(obstacle|sphere)_\d+_", r"\1_<k>_"), (r"^(pulse|site|tip)_\d_", r"\1_<j>_"),
               (r"^(p_cmd|dL|p)_\d$", r"\1_<i>"),
               (r"^(s|theta_x|theta_y|ds|dtheta_x|dtheta_y|s_start|theta_x_start|theta_y_start)_\d$", r"\1_<j>")],
    "Arm": [(r"^(obstacle|sphere)_\d+_", r"\1_<k>_"), (r"^(pulse|site)_\d_(?!unobservable)", r"\1_<j>_"),
            (r"^(K_J|D_J|B_m|D_m|tau_C|q_start|tau_m|brake|tau_J|theta|q|dq|ddq|dtheta)_\d$", r"\1_<i>"),
            (r"^taxel_\d+$", "taxel_<n>")],
}


@pytest.mark.parametrize("model", ROBOT_MODELS)
def test_readme_variable_table_matches_the_model_description(built_fmus, model):
    """The README's table of each robot's variables is its model description's (names, causality, units)."""
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    start = readme.index(f"### {model} (MODELS.md")
    end = min(i for i in (readme.find("\n## ", start), readme.find("\n### ", start + 1)) if i > 0)
    rows = {m.group(1): (m.group(2), m.group(3)) for m in
            re.finditer(r"^\| `([^`]+)` \| (\w+) \| ([^|]+?) \|", readme[start:end], flags=re.MULTILINE)}
    expected = {}
    for v in read_model_description(str(find_fmu(model, 3))).modelVariables:
        if v.name == "time":
            continue
        name = v.name
        for pattern, placeholder in README_FOLDS[model]:
            name = re.sub(pattern, placeholder, name)
        expected[name] = (v.causality, v.unit or "1")
    assert rows == expected
