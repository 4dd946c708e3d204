"""Shared fixtures: the plant FMUs are built once per session when missing (a clean clone runs the suite directly);
child processes (a hub, DUT processes) that a test starts are killed when it ends."""
from __future__ import annotations

import subprocess
import sys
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


@pytest.fixture
def spawn():
    """`spawn(argv, **popen)`: a child process, killed at the test's end if it is still running."""
    started: list[subprocess.Popen] = []

    def start(argv: list[str], **popen) -> subprocess.Popen:
        started.append(subprocess.Popen(argv, **popen))
        return started[-1]

    yield start
    for process in started:
        if process.poll() is None:
            process.kill()
            process.wait()


@pytest.fixture
def start_hub(spawn):
    """`start_hub(*options)`: `harness bus hub --port 0` as its own process (it can die as a process does); the
    process and the port it listens on, read from its first line."""

    def start(*options: str) -> tuple[subprocess.Popen, int]:
        process = spawn([sys.executable, "-m", "harness.cli", "bus", "hub", "--port", "0", *options],
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = process.stdout.readline()
        if not line.startswith("hub: socketcand on"):
            process.kill()
            raise AssertionError(f"hub did not start: {line!r} {process.stderr.read()}")
        return process, int(line.rsplit(":", 1)[1])

    return start
