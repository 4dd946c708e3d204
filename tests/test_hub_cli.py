"""`harness bus hub` as users start it: bus faults from a TOML file act on the frames it bridges on the main channel
(can0) and leave other channels alone, every frame it broadcasts is recorded, and bad options exit 2 with one line."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import can
import pytest

from harness.bus.recorder import read_log


def client(port: int, channel: str = "can0") -> can.BusABC:
    return can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel=channel)


def receive(bus: can.BusABC, n: int, timeout: float = 10.0) -> list[can.Message]:
    got = []
    deadline = time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        message = bus.recv(0.5)
        if message is not None:
            got.append(message)
    return got


def test_faults_and_recording(tmp_path, start_hub):
    faults = tmp_path / "faults.toml"
    faults.write_text('[[fault]]\nkind = "silence"\nmessage = "MotorCommand"\n\n'
                      '[[fault]]\nkind = "corrupt"\nmessage = "TendonTensions"\nprobability = 1.0\n')
    log = tmp_path / "hub.blf"
    process, port = start_hub("--faults", str(faults), "--robot", "tendril", "--record", str(log))
    try:
        # a stock client's constructor returns after the hub answered its rawmode: no wait needed before traffic
        sender, receiver = client(port), client(port)
        diag_sender, diag_receiver = client(port, "diag"), client(port, "diag")
        payload = bytes(range(8))
        for can_id in (0x100, 0x201, 0x300) * 20:
            sender.send(can.Message(arbitration_id=can_id, data=payload, is_extended_id=False))
        got = receive(receiver, 40)
        diag_sender.send(can.Message(arbitration_id=0x100, data=payload, is_extended_id=False))
        diag_got = receive(diag_receiver, 1)
        for bus in (sender, receiver, diag_sender, diag_receiver):
            bus.shutdown()
    finally:
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=10) == 0
    ids = [m.arbitration_id for m in got]
    assert ids.count(0x100) == 0 and ids.count(0x201) == 20 and ids.count(0x300) == 20
    assert all(bytes(m.data) != payload for m in got if m.arbitration_id == 0x201)
    assert all(bytes(m.data) == payload for m in got if m.arbitration_id == 0x300)
    assert [(m.arbitration_id, bytes(m.data)) for m in diag_got] == [(0x100, payload)]   # faults act on can0 only
    recorded = list(read_log(log))
    assert sorted(m.arbitration_id for m in recorded) == sorted(ids + [0x100])


@pytest.mark.parametrize("args,fragment", [
    (["--host", "192.168.1.1"], "192.168.1.1"),
    (["--record", "run.mf4"], "run.mf4"),
    (["--robot", "nosuchbot", "--faults", os.devnull], "nosuchbot"),
    (["--faults", os.devnull], "--faults needs --robot"),
])
def test_bad_options_exit_2_with_one_line(args, fragment):
    result = subprocess.run([sys.executable, "-m", "harness.cli", "bus", "hub", "--port", "0", *args],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 2
    assert fragment in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "Traceback" not in result.stderr
