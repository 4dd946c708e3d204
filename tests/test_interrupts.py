"""Interrupts never lose a record: one, two or three signals (SIGINT and SIGTERM mixed) at seeded random moments of
`harness run` — the second and third while the first is being handled, as `timeout` sends them (to the child,
then its group) — each leave result.json saying "interrupted" and a CAN log python-can reads to its last step; a
signal while a plan loads (its DUT module importing) ends with exit 3, one line and a result.json saying so."""
from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from buscontract.sync import unix_to_ns
from harness.bus.recorder import read_log

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "test_plans" / "tendril" / "static-taps-reference.toml"
RUNS = 20
PARALLEL = 3                  # runs at a time (the machine has 2 cores; each run waits on its imports a while)
SIGNALS = (signal.SIGINT, signal.SIGTERM)


DURATION = 100.0             # s of virtual time: signals come at most 1.1 s after stepping starts


def short_plan(folder: Path) -> Path:
    """The reference plan run on to 100 s: every signal (at most 1.1 s after stepping starts) lands well inside it
    on a fast, quiet machine too, where the compiled step runs it at 25-75x real time (1.3-4 s of wall time)."""
    path = folder / "short.toml"
    path.write_text(STATIC.read_text().replace("duration = 4.0", f"duration = {DURATION}")
                    .replace('name = "tendril-static-taps-reference"', 'name = "short"'))
    return path


def harness_run(plan: Path, out: Path, env: dict | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "harness.cli", "run", str(plan), "--out", str(out),
                             "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=env)


class Interrupted:
    """One run and its schedule: signal kinds and the delays before each, the first counted from the moment the
    run's can.blf appears (the rig stands; stepping starts)."""

    def __init__(self, index: int, plan: Path, out: Path, rng: random.Random):
        count = rng.choice((1, 2, 3))
        self.kinds = [rng.choice(SIGNALS) for _ in range(count)]
        self.delays = [rng.uniform(0.0, 0.5)] + [rng.uniform(0.05, 0.3) for _ in range(count - 1)]
        self.out = out / f"run{index}"
        self.log = self.out / "short" / "can.blf"
        self.process = harness_run(plan, self.out)
        self.due: float | None = None          # monotonic time of the next signal, once stepping started
        self.sent = 0

    def poll(self, now: float) -> bool:
        """Send what is due; True once every signal is sent (or the process ended)."""
        if self.process.poll() is not None:
            return True
        if self.due is None:
            if not self.log.is_file():
                return False
            self.due = now + self.delays[0]
        if now >= self.due:
            self.process.send_signal(self.kinds[self.sent])
            self.sent += 1
            if self.sent == len(self.kinds):
                return True
            self.due = now + self.delays[self.sent]
        return False

    def describe(self) -> str:
        return " ".join(f"{signal.Signals(k).name}+{d:.3f}s" for k, d in zip(self.kinds, self.delays))


def test_one_two_or_three_signals_never_lose_the_result_or_the_log(tmp_path):
    plan = short_plan(tmp_path)
    rng = random.Random(20261217)
    schedules = [(index, random.Random(rng.random())) for index in range(RUNS)]
    started = time.monotonic()
    waiting: list[Interrupted] = []
    finished: list[Interrupted] = []
    while schedules or waiting:
        while schedules and len(waiting) < PARALLEL:
            index, own = schedules.pop(0)
            waiting.append(Interrupted(index, plan, tmp_path, own))
        now = time.monotonic()
        for run in [r for r in waiting if r.poll(now)]:
            waiting.remove(run)
            run.process.communicate(timeout=60)
            finished.append(run)
        if time.monotonic() - started > 240:
            for run in waiting:
                run.process.kill()
            pytest.fail("the interrupted runs did not finish within 240 s")
        time.sleep(0.002)
    for run in finished:
        stdout, stderr = run.process.communicate()
        what = f"{run.out.name} ({run.describe()}): exit {run.process.returncode}\n{stdout}{stderr}"
        assert run.sent >= 1, f"{what}: the run ended before the first signal"
        assert run.process.returncode == 3 and "Traceback" not in stderr, what
        result = json.loads((run.out / "short" / "result.json").read_text())
        assert (result["verdict"], result["reason"]) == ("error", "interrupted"), what
        for output in ("report.html", "junit.xml", "traces.parquet"):
            assert (run.out / "short" / output).is_file(), f"{what}: no {output}"
        frames = list(read_log(run.log))         # to the end: a cut container raises here
        simulated = result["timing"]["simulated_time"]
        assert simulated < DURATION, what
        if simulated > 0:                         # every step's frames are in the log, the last one included
            last = unix_to_ns(frames[-1].timestamp) / 1e9
            assert simulated - 0.002 <= last <= simulated + 0.001, f"{what}: log ends at {last}, run at {simulated}"


def test_a_signal_while_the_plan_loads_ends_with_one_line_and_a_result(tmp_path):
    """The plan's DUT module announces that it is being imported (a marker file) and then takes its time."""
    module = tmp_path / "slow_dut.py"
    marker = tmp_path / "importing"
    module.write_text(f"import pathlib, time\npathlib.Path({str(marker)!r}).touch()\ntime.sleep(60)\n"
                      "class Node:\n    pass\n")
    plan = tmp_path / "slow.toml"
    text = short_plan(tmp_path).read_text().replace('node = "harness.reference:ThresholdNode"',
                                                    'node = "slow_dut:Node"')
    plan.write_text(text.replace('name = "short"', 'name = "slow"'))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    process = harness_run(plan, tmp_path / "out", env)
    deadline = time.monotonic() + 60
    while not marker.exists():
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline, "the plan's DUT module was never imported"
        time.sleep(0.01)
    process.send_signal(signal.SIGTERM)
    time.sleep(0.05)
    process.send_signal(signal.SIGINT)        # a second one while the first is handled: ignored
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 3, stdout + stderr
    assert stderr.strip() == f"harness run: {plan}: interrupted while loading the plan", stderr
    result = json.loads((tmp_path / "out" / "slow" / "result.json").read_text())
    assert (result["verdict"], result["reason"]) == ("error", "interrupted while loading the plan")
    assert result["plan_path"] == str(plan) and result["measurements"] == []


def test_a_signal_inside_a_log_write_waits_until_the_write_is_whole(tmp_path):
    """The signal lands inside the BLF writer (here: sent by it, mid-write); it is raised once the frame is
    written, and the log closes readably."""
    import can

    from harness.bus.recorder import Recorder
    from harness.interrupts import INTERRUPTS

    recorder = Recorder(tmp_path / "cut.blf")
    blf = recorder._writer
    written = []

    class SignalledWriter:
        def on_message_received(self, message):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(10_000):          # Python runs the handler at the next check: here, inside the write
                pass
            blf.on_message_received(message)
            written.append(message)

        def stop(self):
            blf.stop()

    recorder._writer = SignalledWriter()
    with INTERRUPTS.installed():
        with pytest.raises(KeyboardInterrupt):
            recorder(can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False))
        assert written and INTERRUPTS.delivered
        os.kill(os.getpid(), signal.SIGINT)    # delivered once: a later signal is only counted
        recorder.close()
    assert [m.arbitration_id for m in read_log(tmp_path / "cut.blf")] == [0x123]
