"""Recording and replay: a run's frames go to BLF (ASC and candump on request) with virtual timestamps from
2000-01-01, read back by python-can's LogReader to the microsecond, decoded by `cantools decode` with the DBC,
byte-identical when the run repeats, and replayed onto a bus at their original timing."""
from __future__ import annotations

import subprocess
import sys

import can
import pytest

from buscontract.contract import dbc_path
from harness.robot import find_robot
from harness.bus.network import LockstepNetwork
from harness.bus.plant_nodes import SensorPublisher
from harness.bus.recorder import Recorder, RecordingError, ReplayNode, read_log
from buscontract.sync import EPOCH_UNIX_NS
from harness.bus.vtime import virtual_ns_of

MS = 1_000_000
CHANNELS = ["dL_1", "dL_2", "dL_3", "T_1", "T_2", "T_3", "u_1", "u_2", "u_3"]


def record(path, steps=50):
    """A plant-side publisher on a lockstep bus for `steps` ms; returns what the listener node received."""
    network = LockstepNetwork()
    recorder = Recorder(path)
    network.listeners.append(recorder)
    plant, listener = network.attach("plant"), network.attach("listener")
    values = [0.0, 0.0, 0.0, 5.0, 5.0, 5.0, 0.0, 0.0, 0.0]
    publisher = SensorPublisher(plant, find_robot("tendril").signal_mapping(), CHANNELS, values)
    received = []
    for step in range(steps):
        network.advance(step * MS)
        values[0], values[3] = step * 2e-6, 5.0 + 0.01 * step
        publisher.step(step * MS)
        received += listener.drain()
    network.advance(steps * MS)
    received += listener.drain()
    recorder.close()
    return received


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_log_reads_back_with_python_can(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    sent = record(path)
    logged = [m for m in read_log(path)]
    assert [(m.arbitration_id, bytes(m.data)) for m in logged] == [(m.arbitration_id, bytes(m.data)) for m in sent]
    relative = lambda messages: [virtual_ns_of(m.timestamp) - virtual_ns_of(messages[0].timestamp)  # noqa: E731
                                 for m in messages]
    assert relative(logged) == relative(sent)
    if suffix != ".asc":  # ASC headers carry the wall-clock date and unpadded milliseconds (QUIRKS.md)
        assert [virtual_ns_of(m.timestamp) for m in logged] == [virtual_ns_of(m.timestamp) for m in sent]
        assert abs(logged[0].timestamp * 1e9 - EPOCH_UNIX_NS) < 1e6   # the virtual epoch, 2000-01-01


def test_blf_is_byte_identical_when_the_run_repeats(tmp_path):
    record(tmp_path / "a.blf")
    record(tmp_path / "b.blf")
    assert (tmp_path / "a.blf").read_bytes() == (tmp_path / "b.blf").read_bytes()


def test_cantools_decodes_the_candump_log(tmp_path):
    path = tmp_path / "run.log"
    record(path, steps=12)
    result = subprocess.run([sys.executable, "-m", "cantools", "decode", str(dbc_path("tendril"))],
                            stdin=path.open(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "TendonLengths(" in result.stdout and "dL_1: 2.2e-05 m" in result.stdout
    assert "TendonTensions(" in result.stdout and "MotorPositions(" in result.stdout


def test_replay_reproduces_the_original_timing(tmp_path):
    path = tmp_path / "run.blf"
    original = record(path, steps=30)
    network = LockstepNetwork()
    player_bus, listener = network.attach("player"), network.attach("listener")
    replay = ReplayNode(path, player_bus, start_ns=virtual_ns_of(original[0].timestamp))
    received = []
    step = 0
    while not replay.done or step < 40:
        network.advance(step * 100_000)
        replay.step(step * 100_000)
        received += listener.drain()
        step += 1
    network.advance(step * 100_000 + MS)
    received += listener.drain()
    assert [(m.arbitration_id, bytes(m.data)) for m in received] == [(m.arbitration_id, bytes(m.data))
                                                                     for m in original]
    # frames go out when virtual time reaches their logged time (0.1 ms steps) and arrive one frame later
    delays = [virtual_ns_of(r.timestamp) - virtual_ns_of(o.timestamp) for r, o in zip(received, original)]
    assert all(0 <= d <= 400_000 for d in delays)


def test_bad_log_paths_are_named(tmp_path):
    with pytest.raises(RecordingError, match="run.mf4"):
        Recorder(tmp_path / "run.mf4")
    with pytest.raises(RecordingError, match="no such log file"):
        list(read_log(tmp_path / "missing.blf"))
