"""The built FMUs: fmpy's validator is clean, the shipped sources rebuild into an identical binary behaviour, and the
model description carries every MODELS.md §4a parameter with its unit."""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.build import build_platform_binary

from harness import fmus
from harness.plant import Plant

# MODELS.md §4a table (the sensor rows live in fixtures/sensors/): name -> (default, unit)
TENDRIL_TABLE = {
    "s": (0.931, "m"), "m_tip": (0.012, "kg"), "m_rod": (0.0, "kg"), "R": (0.005, "m"), "EI": (0.158, "N.m2"),
    "k_t": (5000.0, "N/m"), "c_t": (2.0, "N.s/m"), "T0": (5.0, "N"), "B": (6.1e-3, "N.m.s/rad"),
    "g_x": (0.0, "m/s2"), "g_y": (0.0, "m/s2"), "g_z": (9.81, "m/s2"), "T_max": (222.0, "N"),
    "tau_m": (0.01, "s"),
}


@pytest.mark.parametrize("version", [2, 3])
def test_validator_reports_nothing(built_fmus, version, tendril_fmu, tendril_fmu2):
    path = tendril_fmu if version == 3 else tendril_fmu2
    assert fmus.validate([path]) == {path: []}


def test_cli_validate_and_list(built_fmus):
    validate = subprocess.run([sys.executable, "-m", "harness.cli", "fmus", "validate"], capture_output=True, text=True)
    assert validate.returncode == 0, validate.stdout + validate.stderr
    listing = subprocess.run([sys.executable, "-m", "harness.cli", "fmus", "list"], capture_output=True, text=True)
    paths = [Path(line) for line in listing.stdout.splitlines()]
    assert {p.name for p in paths} == {"Tendril.fmu"} and len(paths) == 2 and all(p.is_file() for p in paths)


def test_description_has_every_table_parameter_with_unit(tendril_fmu):
    variables = {v.name: v for v in read_model_description(str(tendril_fmu)).modelVariables}
    for name, (default, unit) in TENDRIL_TABLE.items():
        assert variables[name].causality == "parameter", name
        assert float(variables[name].start) == pytest.approx(default), name
        assert variables[name].unit == unit, name
    contacts = [n for n in variables if n.startswith("obstacle_") and n.endswith("_stiffness")]
    assert len(contacts) == 6 and all(float(variables[n].start) == 2000.0 for n in contacts)


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_ships_sources_and_build_description(version, tendril_fmu, tendril_fmu2):
    path = tendril_fmu if version == 3 else tendril_fmu2
    names = set(zipfile.ZipFile(path).namelist())
    assert {"sources/model.c", "sources/fmu_layer.c", "sources/model_config.h"} <= names
    assert ("sources/buildDescription.xml" in names) == (version == 3)
    assert f"sources/fmi{version}_api.c" in names and f"sources/fmi{5 - version}_api.c" not in names


def _swing(path: Path, steps: int = 1500) -> list[list[float]]:
    outputs = ["theta_x", "theta_y", "tip_x", "tip_y", "tip_z", "T_1", "site_1_impulse_x", "F_contact_x",
               "sphere_1_force", "site_1_unobservable_x"]
    with Plant(path) as plant:
        plant.set_parameters({"theta_x_start": 0.8, "theta_y_start": -0.3, "g_x": 3.0})
        plant.set_inputs({"u_cmd_1": 0.002, "pulse_1_onset": 0.2, "pulse_1_duration": 0.004, "pulse_1_peak": 0.6,
                          "obstacle_1_nx": -1.0, "obstacle_1_d": -0.35,
                          "sphere_1_cx": 0.0, "sphere_1_cy": 0.45, "sphere_1_cz": 0.6, "sphere_1_radius": 0.2})
        plant.initialize(0.0)
        binding = plant.bind([], outputs)
        trajectory = []
        for n in range(steps):
            binding.step(n * 1e-3, 1e-3)
            trajectory.append(list(binding.outputs))
    return trajectory


@pytest.mark.parametrize("version", [2, 3])
def test_rebuilt_from_shipped_sources_gives_same_trajectory(tmp_path, version, tendril_fmu, tendril_fmu2):
    if shutil.which("cmake") is None:
        pytest.fail("cmake is required to rebuild the FMU from its sources")
    original = tendril_fmu if version == 3 else tendril_fmu2
    unzipdir = Path(extract(str(original), unzipdir=str(tmp_path / "unzipped")))
    shutil.rmtree(unzipdir / "binaries")
    build_dir = tmp_path / "build"
    build_dir.mkdir()
    build_platform_binary(unzipdir, build_dir=build_dir,
                          cmake_options={"CMAKE_C_FLAGS:STRING": "-ffp-contract=off -fno-fast-math"})
    rebuilt = tmp_path / f"rebuilt-fmi{version}" / "Tendril.fmu"
    rebuilt.parent.mkdir()
    shutil.make_archive(str(rebuilt.with_suffix("")), "zip", unzipdir)
    rebuilt.with_suffix(".zip").rename(rebuilt)
    assert _swing(rebuilt) == _swing(original)


def test_fmi2_and_fmi3_agree(tendril_fmu, tendril_fmu2):
    a, b = _swing(tendril_fmu), _swing(tendril_fmu2)
    assert max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra, rb)) <= 1e-12


def test_readme_variable_table_matches_the_model_description(tendril_fmu):
    """README's table of the Tendril's variables is the model description's (names, causality, units)."""
    import re

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    rows = {m.group(1): (m.group(2), m.group(3)) for m in
            re.finditer(r"^\| `([^`]+)` \| (\w+) \| ([^|]+?) \|", readme, flags=re.MULTILINE)}
    expected = {}
    for v in read_model_description(str(tendril_fmu)).modelVariables:
        if v.name == "time" or re.match(r"(obstacle|sphere)_([2-9]|\d\d)_", v.name):
            continue
        name = v.name.replace("obstacle_1_", "obstacle_<k>_").replace("sphere_1_", "sphere_<k>_")
        expected[name] = (v.causality, v.unit or "1")
    assert {name: rows.get(name) for name in expected} == expected
