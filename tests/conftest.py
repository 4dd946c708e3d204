"""Shared fixtures: the plant FMUs are built once per session when missing (a clean clone runs the suite directly)."""
from __future__ import annotations

from pathlib import Path

import pytest

from harness import fmus
from harness.bus.network import LockstepNetwork
from harness.plant import find_fmu


@pytest.fixture(scope="session")
def built_fmus():
    return fmus.ensure_built()


@pytest.fixture(scope="session")
def tendril_fmu(built_fmus):
    return find_fmu("Tendril", 3)


@pytest.fixture(scope="session")
def tendril_fmu2(built_fmus):
    return find_fmu("Tendril", 2)


@pytest.fixture(scope="session")
def probe_fmu_dir(tmp_path_factory):
    """The Probe test robot (tests/robots/probe/fmu/) built from outside fmus/ into a temporary folder: the folder
    holding fmi3/Probe.fmu and fmi2/Probe.fmu, for HARNESS_FMU_PATH."""
    root = tmp_path_factory.mktemp("probe")
    source = Path(__file__).resolve().parent / "robots" / "probe" / "fmu"
    fmus.build_project(source, root / "fmus", root / "cmake")
    return root / "fmus"


@pytest.fixture(autouse=True)
def _close_lockstep_networks(monkeypatch):
    """Every LockstepNetwork a test makes is closed after it, so no bus endpoint is left un-shut-down."""
    made: list[LockstepNetwork] = []
    original = LockstepNetwork.__init__

    def tracking_init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        made.append(self)

    monkeypatch.setattr(LockstepNetwork, "__init__", tracking_init)
    yield
    for network in made:
        network.close()
