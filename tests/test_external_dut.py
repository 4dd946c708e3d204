"""An external DUT as a new user starts it: `harness run --dut external` prints the one command that starts the
plan's DUT (and that command works, pasted as it is), a second DUT answering the same SYNC is reported naming both,
and a hub that dies is reported as the hub closing the connection — by the rig (verdict error, not a DUT timeout)
and by the DUT process (one line, no traceback)."""
from __future__ import annotations

import json
import shlex
import subprocess
import sys
import threading
from pathlib import Path

from buscontract.busspec import open_bus
from buscontract.sync import JoinTimeout, run_on_sync
from harness.dut_command import dut_command
from harness.plan.loader import load_plan
from harness.reference import ThresholdNode
from harness.runner import RunOptions, run_plan

ROOT = Path(__file__).resolve().parents[1]
PLANS = ROOT / "test_plans" / "tendril"
STATIC = PLANS / "static-taps-reference.toml"


def test_the_printed_command_names_the_plans_module_preset_and_config():
    loaded = load_plan(PLANS / "static-taps.toml")
    command = shlex.split(dut_command(loaded, "hub"))
    assert command[1:5] == ["-m", "contact.continuum", "--bus", "hub:127.0.0.1:29536"]
    assert command[command.index("--preset") + 1] == loaded.plan.dut.preset
    reference = load_plan(STATIC)
    words = shlex.split(dut_command(reference, "hub:127.0.0.1:4000/diag"))
    assert words[2:5] == ["harness.reference", "--bus", "hub:127.0.0.1:4000/diag"]
    assert json.loads(words[words.index("--config") + 1]) == dict(reference.plan.dut.config)
    assert "--preset" not in words                        # the plan names none: the module's default


def test_harness_run_prints_the_dut_command_and_the_command_works(tmp_path, start_hub, spawn):
    """The walk-through: a hub, `harness run --dut external`, and the DUT started with the line it printed."""
    _, port = start_hub()
    run = spawn([sys.executable, "-m", "harness.cli", "run", str(STATIC), "--out", str(tmp_path), "--bus",
                 f"hub:127.0.0.1:{port}", "--dut", "external", "--heartbeat-timeout", "20", "--no-progress"],
                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    first = run.stderr.readline()
    assert first.startswith("harness run: tendril-static-taps-reference waits for its DUT on "
                            f"hub:127.0.0.1:{port}; start it with:"), first + run.communicate()[1]
    command = run.stderr.readline().strip()
    dut = spawn(shlex.split(command) + ["--idle-timeout", "5"], stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    stdout, stderr = run.communicate(timeout=120)
    assert run.returncode == 0, stdout + stderr
    assert stdout.startswith("PASS  tendril-static-taps-reference")
    assert dut.wait(timeout=30) == 0, dut.stderr.read()


def dut_thread(bus, factory) -> threading.Thread:
    """A DUT stepping on SYNC in a thread; it may never see a SYNC (the rig refused it first): then it gives up."""

    def run() -> None:
        try:
            run_on_sync(factory, bus, "tendril", 500_000, idle_timeout=1.0, join_timeout=3.0)
        except JoinTimeout:
            pass

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


class _Named(ThresholdNode):
    """The reference node with a version of its own, to tell two DUTs apart in the reason."""

    def __init__(self, stepper, config, version):
        super().__init__(stepper, config=config)
        self.version = version


def test_a_second_dut_answering_the_same_sync_is_reported_naming_both():
    from harness.hub import Hub

    loaded = load_plan(STATIC)
    config = dict(loaded.plan.dut.config)
    with Hub(port=0) as hub:
        spec = f"hub:127.0.0.1:{hub.port}"
        buses = [open_bus(spec, "dut") for _ in range(2)]
        duts = [dut_thread(bus, lambda stepper, v=version: _Named(stepper, config, v))
                for bus, version in zip(buses, [(0, 1, 0), (0, 2, 0)])]
        try:
            result = run_plan(loaded, RunOptions(bus=spec, dut="external", heartbeat_timeout=10.0))
        finally:
            for thread in duts:
                thread.join(timeout=30)
            for bus in buses:
                bus.shutdown()
    assert result.verdict == "error", result.reason
    assert result.reason.startswith(f"two DUTs answer on {spec}: "), result.reason
    assert "0.1.0" in result.reason and "0.2.0" in result.reason, result.reason


def test_two_duts_of_one_version_are_found_by_the_doubled_heartbeat():
    from harness.hub import Hub

    loaded = load_plan(STATIC)
    config = dict(loaded.plan.dut.config)
    with Hub(port=0) as hub:
        spec = f"hub:127.0.0.1:{hub.port}"
        buses = [open_bus(spec, "dut") for _ in range(2)]
        duts = [dut_thread(bus, lambda stepper: ThresholdNode(stepper, config=config)) for bus in buses]
        try:
            result = run_plan(loaded, RunOptions(bus=spec, dut="external", heartbeat_timeout=10.0))
        finally:
            for thread in duts:
                thread.join(timeout=30)
            for bus in buses:
                bus.shutdown()
    assert result.verdict == "error", result.reason
    assert result.reason.startswith(f"two DUTs answer on {spec}: SYNC counter "), result.reason
    assert "was echoed twice" in result.reason and "0.1.0" in result.reason


def test_a_hub_that_dies_is_reported_by_the_rig_and_by_the_dut_in_one_line(tmp_path, start_hub, spawn):
    loaded = load_plan(STATIC)
    hub, port = start_hub()
    spec = f"hub:127.0.0.1:{port}"
    dut = spawn(shlex.split(dut_command(loaded, spec)), stderr=subprocess.PIPE, text=True)

    class KillTheHub:
        def stepped(self, run, n, t_ns):
            if n == 500:
                hub.kill()
                hub.wait()

    from harness.runner import Run

    record = Run(loaded, RunOptions(bus=spec, dut="external", heartbeat_timeout=10.0, out_dir=str(tmp_path)),
                 observers=(KillTheHub(),)).execute()
    assert dut.wait(timeout=30) == 1
    stderr = dut.stderr.read()
    assert record.verdict_error is not None
    assert record.verdict_error.startswith(f"the hub at 127.0.0.1:{port} closed the connection (t = 0.50"), \
        record.verdict_error
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith(f"python -m harness.reference: {spec}: the bus went away: "), stderr
    assert "the hub closed the connection" in lines[0]
