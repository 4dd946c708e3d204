"""A run's CAN log replayed in lockstep against the plan's DUT node (harness.replay): a lockstep run replays with no
difference at all (the replay feeds the node what the in-process DUT drained, step by step, in the order it got
it), and a DUT that decides otherwise on the same frames — here its own node with another threshold — shows
every event it adds or loses and exits 1. Over a bus the replay drives the DUT on it, in its own process."""
from __future__ import annotations

import argparse
import json
import subprocess
import sys

from harness.plan.loader import load_plan_data
from harness.replay import Decisions, compare, main, replay_on_bus, replay_run
from harness.runner import RunOptions, run_plan
from harness.outputs.sinks import write_outputs

PLAN = {"plan": {"name": "replayed", "plant": "tendril", "duration": 2.0, "seed": 8},
        "operator": {"goal": "circumnutation", "bend": 0.6, "period": 2.0},
        "impact": [{"t": 1.2, "duration": 0.02, "peak_force": 0.8, "direction": [0.0, 1.0, 0.0]}],
        "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-moving"}}


def test_a_lockstep_run_replays_without_a_difference_and_another_dut_shows_its_own(tmp_path, capsys):
    loaded = load_plan_data(PLAN, "inline.json", json.dumps(PLAN))      # the run keeps it: plan.json
    folder = write_outputs(run_plan(loaded, RunOptions(out_dir=str(tmp_path))), tmp_path)
    same = replay_run(folder, loaded)
    assert same.steps == 2000 and same.command_steps == 1999 and same.realtime_events >= 1
    assert same.differences == 0 and same.lockstep_events == same.realtime_events
    assert main(argparse.Namespace(run=str(folder), out=None, bus=None, timeout=30.0)) == 0
    keener = load_plan_data({**PLAN, "dut": {**PLAN["dut"], "config": {"thresholds": {"dim": 0.05}}}}, "inline.toml")
    other = replay_run(folder, keener)
    assert other.lockstep_events > other.realtime_events             # a lower DIM threshold detects more, and sooner
    assert {e["detector"] for e in other.only_lockstep + other.only_realtime} == {"dim"}
    assert other.command_steps_differing == 0                         # tap mode is off: detections steer nothing


def test_over_the_hub_the_replay_drives_the_dut_process_itself(tmp_path, start_hub, spawn, capsys):
    """The same DUT process (serving the run, then the replay) decides the same; a DUT process with a lower
    threshold on the bus shows its own events, so the replay asked the bus, not a node of its own; with no DUT on
    the bus the replay ends in one line, exit 3; an in-process run's log is refused, exit 2."""
    _, port = start_hub()
    bus = f"hub:127.0.0.1:{port}"
    node = [sys.executable, "-m", "contact.continuum", "--bus", bus, "--preset", "tuned-moving", "--idle-timeout", "1"]
    dut = spawn(node + ["--runs", "2"], stderr=subprocess.PIPE, text=True)
    loaded = load_plan_data(PLAN, "inline.json", json.dumps(PLAN))
    run = run_plan(loaded, RunOptions(out_dir=str(tmp_path), bus=bus, dut="external", heartbeat_timeout=30.0))
    folder = write_outputs(run, tmp_path)
    same = replay_on_bus(folder, loaded, bus, 30.0)
    assert same.against.startswith(f"the DUT on {bus} (version ") and same.same_dut is True
    assert same.steps == 2000 and same.command_steps == 1999 and same.realtime_events >= 1
    assert same.differences == 0 and same.lockstep_events == same.realtime_events
    assert dut.wait(timeout=30) == 0, dut.stderr.read()
    # an in-process run's log (wire order): a DUT process would take a burst's tail after the SYNC, not before it
    in_process = write_outputs(run_plan(loaded, RunOptions(out_dir=str(tmp_path / "lockstep"))), tmp_path / "lockstep")
    capsys.readouterr()
    assert main(argparse.Namespace(run=str(in_process), out=None, bus=bus, timeout=30.0)) == 2
    assert "the run's DUT was in the rig's process" in capsys.readouterr().err
    spawn(node + ["--config", json.dumps({"thresholds": {"dim": 0.05}})], stderr=subprocess.PIPE, text=True)
    keener = tmp_path / "keener.json"
    assert main(argparse.Namespace(run=str(folder), out=str(keener), bus=bus, timeout=30.0)) == 1
    other = json.loads(keener.read_text())
    assert other["lockstep_events"] > other["realtime_events"] and other["steps"] == 2000
    assert {e["detector"] for e in other["only_lockstep"] + other["only_realtime"]} == {"dim"}
    capsys.readouterr()
    assert main(argparse.Namespace(run=str(folder), out=None, bus=f"hub:127.0.0.1:{port}", timeout=0.3)) == 3
    error = capsys.readouterr().err
    assert error.startswith(f"harness replay: the replay of {folder} ended after 0 steps: no DUT joined {bus}")
    assert len(error.strip().splitlines()) == 1


def test_a_sync_the_runs_dut_answered_too_late_is_counted_apart_not_as_another_decision():
    """A DUT that fell behind in real time leaves the run's last SYNCs unanswered when the run ends (its timing, which
    the run's own measurements judge); those steps are not compared, a command that differs still is."""
    command, ms = bytes(8), 1_000_000
    realtime = Decisions(commands={n * ms: command for n in range(10)}, answered={n * ms for n in range(10)})
    lockstep = Decisions(commands={n * ms: command for n in range(15)}, answered={n * ms for n in range(15)})
    behind = compare(realtime, lockstep, 15, 14 * ms)
    assert behind.unanswered_in_run == 4 and behind.command_steps == 10 and behind.differences == 0
    lockstep.commands[3 * ms] = bytes([1] * 8)
    other = compare(realtime, lockstep, 15, 14 * ms)
    assert other.command_steps_differing == 1 and other.first_differing_command_s == 0.003
