"""Where the DUT runs does not change what it sees (DESIGN.md §4): landed plans run once with the DUT in the rig's
process (lockstep bus) and once with the same node as its own process on the hub; the DUT's commands (the command
frames' payloads, step by step, from the two CAN logs) and its detections are the same. The external runs go at
about real time, so the plans are a few seconds long (a shortened copy of static-taps.toml for the production
node, and of the arm's forearm press for the arm's); the arm's force, location and stiffness reports match too."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import tomllib
from collections import defaultdict
from pathlib import Path

import pytest

from buscontract.contract import priority_class
from buscontract.sync import unix_to_ns
from harness.bus.recorder import read_log
from harness.plan.loader import load_plan
from harness.runner import RunOptions, execute_plan, external_bus_spec

ROOT = Path(__file__).resolve().parents[1]
PLANS = ROOT / "test_plans" / "tendril"
MAIN_CHANNEL = 1          # the logs' main bus (the in-process DUT's diagnostics are channel 2)


def shortened(source: Path, duration: float, folder: Path) -> Path:
    """A copy of a plan in `folder`, cut to `duration` seconds: the impacts that would end later are left out."""
    text = source.read_text()
    impacts = iter(tomllib.loads(text).get("impact", []))
    kept = []
    for section in re.split(r"(?m)^(?=\[)", text):          # each table with the comments that follow it
        if section.startswith("[[impact]]"):
            impact = next(impacts)
            if impact["t"] + impact["duration"] >= duration:
                continue
        if section.startswith("[plan]"):
            section, count = re.subn(r"(?m)^duration = .*$", f"duration = {duration}", section)
            assert count == 1
        kept.append(section)
    path = folder / source.name
    path.write_text("".join(kept))
    return path


def dut_command(loaded, spec: str) -> list[str]:
    """The DUT process's command line for the plan's node, preset and config."""
    module = loaded.plan.dut.node.partition(":")[0]
    command = [sys.executable, "-m", module, "--bus", external_bus_spec(spec, loaded.robot.bus), "--idle-timeout", "2"]
    if loaded.plan.dut.preset:
        command += ["--preset", loaded.plan.dut.preset]
    if loaded.plan.dut.config:
        command += ["--config", json.dumps(dict(loaded.plan.dut.config))]
    return command


def commands_per_step(log: Path, h_ns: int) -> dict[int, list[bytes]]:
    """Payloads of the command frames in a CAN log, by the step they were sent in (the DUT sends at t_n + phase;
    in process they arrive before t_n+1, the external rig logs them when it receives them, at t_n + phase)."""
    steps: dict[int, list[bytes]] = defaultdict(list)
    for message in read_log(log):
        if (message.channel == MAIN_CHANNEL and not message.is_error_frame
                and priority_class(message.arbitration_id) == "command"):
            steps[unix_to_ns(message.timestamp) // h_ns].append(bytes(message.data))
    return steps


@pytest.mark.parametrize("plan_file,duration", [
    (PLANS / "static-taps-reference.toml", None),        # the reference node, the plan as it is (4 s)
    (PLANS / "static-taps.toml", 2.0),                   # the production node, the first tap only
    (ROOT / "test_plans" / "arm" / "forearm-press.toml", 2.6),   # the arm's node: a push held for 1 s from 1 s
], ids=["reference", "continuum", "arm"])
def test_the_external_dut_sends_what_the_in_process_one_does(plan_file, duration, tmp_path):
    from harness.hub import Hub

    if duration is not None:
        plan_file = shortened(plan_file, duration, tmp_path)
    loaded = load_plan(plan_file)
    name, h_ns = loaded.plan.plan.name, round(loaded.plan.plan.step * 1e9)
    n_steps = round(loaded.plan.plan.duration * 1e9 / h_ns)
    inside = execute_plan(loaded, RunOptions(out_dir=str(tmp_path / "in-process")))
    with Hub(port=0) as hub:
        spec = f"hub:127.0.0.1:{hub.port}"
        dut = subprocess.Popen(dut_command(loaded, spec), stderr=subprocess.PIPE, text=True, cwd=ROOT)
        try:
            outside = execute_plan(loaded, RunOptions(bus=spec, dut="external", heartbeat_timeout=10.0,
                                                      out_dir=str(tmp_path / "external")))
        finally:
            assert dut.wait(timeout=60) == 0, dut.stderr.read()
    assert inside.verdict_error is None and outside.verdict_error is None, outside.verdict_error

    a = commands_per_step(tmp_path / "in-process" / name / "can.blf", h_ns)
    b = commands_per_step(tmp_path / "external" / name / "can.blf", h_ns)
    # In process the last step's command is still on the wire when the run ends (the lockstep bus is never
    # advanced past it); the external rig receives it before the last heartbeat.
    assert sorted(a) == list(range(n_steps - 1)) and sorted(b) == list(range(n_steps))
    differing = [n for n in range(n_steps - 1) if a[n] != b[n]]
    assert not differing, f"{len(differing)} steps differ, the first {differing[0]}: {a[differing[0]]} != " \
                          f"{b[differing[0]]}"
    assert all(len(a[n]) == 1 for n in a)

    assert inside.detections and outside.detections == inside.detections   # detector, time, magnitude, direction
    assert outside.dut_info["version"] == inside.dut_info["version"]       # the Version frame it joined with
    # the arm's estimate reports (force, location, stiffness), each stamped with the step that sent it
    assert (outside.forces, outside.locations, outside.stiffnesses) == \
        (inside.forces, inside.locations, inside.stiffnesses)
