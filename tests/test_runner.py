"""The lockstep runner end to end: determinism, independence of random streams, the reference DUT in process and
in another process through the hub, a disabled or blinded DUT failing the right expectation, ground truth from the
plant, golden traces, interrupted runs, and JUnit that validates. An external DUT joins before SYNC 0 (no test
waits for it with a sleep); one that does not join, does not answer or speaks another contract major ends in
error."""
from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import xmlschema

from harness.bus.recorder import read_log
from harness.plan.loaded import LoadedPlan
from harness.plan.loader import PlanError, load_plan, load_plan_data
from harness.outputs.sinks import write_outputs
from harness.runner import RunOptions, execute_plan, run_plan
from harness.traces import read_table
from harness.truth import truth_episodes

ROOT = Path(__file__).resolve().parents[1]
STATIC = ROOT / "test_plans" / "tendril" / "static-taps-reference.toml"
GOLDEN = ROOT / "test_plans" / "tendril" / "golden-swing.toml"
JUNIT_XSD = Path(__file__).parent / "data" / "junit.xsd"


def with_changes(loaded: LoadedPlan, **sections) -> LoadedPlan:
    """The plan with some sections replaced (through the schema and its checks, as a file would be)."""
    data = loaded.plan.model_dump(exclude_none=True)
    for key, value in sections.items():
        data[key] = value
    return load_plan_data(data, loaded.path, loaded.text)


@pytest.fixture(scope="module")
def static_plan() -> LoadedPlan:
    return load_plan(STATIC)


def without_timing(result_json: dict) -> dict:
    return {k: v for k, v in result_json.items() if k != "timing"}


def test_same_plan_and_seed_give_identical_logs_and_results(static_plan, tmp_path):
    outputs = []
    for attempt in range(2):
        result = run_plan(static_plan, RunOptions(out_dir=str(tmp_path)))
        folder = write_outputs(result, tmp_path)
        outputs.append(((folder / "can.blf").read_bytes(), without_timing(json.loads((folder / "result.json")
                                                                                     .read_text())),
                        (folder / "traces.parquet").read_bytes()))
    assert outputs[0][0] == outputs[1][0] and len(outputs[0][0]) > 10_000
    assert outputs[0][1] == outputs[1][1]
    assert outputs[0][2] == outputs[1][2]
    other_seed = run_plan(static_plan, RunOptions(seed=8))
    assert other_seed.seed == 8


def test_adding_a_fault_leaves_other_streams_alone(static_plan):
    plain = execute_plan(static_plan, RunOptions())
    extra = with_changes(static_plan, fault=[{"signal": "T_3", "kind": "noise", "sigma": 0.5}])
    faulted = execute_plan(extra, RunOptions())
    for channel in ("T_1", "T_2", "dL_1", "dL_2"):
        assert np.array_equal(plain.traces[f"measured.{channel}"], faulted.traces[f"measured.{channel}"])
    assert not np.array_equal(plain.traces["measured.T_3"], faulted.traces["measured.T_3"])
    assert [d.t for d in plain.detections] == [d.t for d in faulted.detections]


def test_reference_dut_passes_in_process(static_plan):
    result = run_plan(static_plan)
    assert result.verdict == "pass", result.reason
    assert result.measurement("lvn_raw.recall").value == 1.0
    assert result.measurement("safety.command_timeouts").value == 0
    assert result.measurement("bus.load_max").value < 0.7


BLIND = {"node": "harness.reference:ThresholdNode", "config": {
    "contract": "tendril", "command_message": "MotorCommand", "command": [0.0, 0.0, 0.0], "message": "TendonLengths", "signal": "dL_2", "mode": "deviation", "threshold": 1.0, "detector": "lvn_raw"}}


def test_a_blind_dut_fails_naming_the_metric(static_plan):
    result = run_plan(with_changes(static_plan, dut=BLIND))
    assert result.verdict == "fail"
    assert "lvn_raw.recall" in result.reason and "REQ-RIG-01" in result.reason


def test_without_a_dut_detector_metrics_are_refused_and_the_plant_is_held(static_plan):
    with pytest.raises(PlanError, match=r"expect\[0\].metric: no producer computes 'lvn_raw.recall'"):
        with_changes(static_plan, dut={"node": "none"})
    result = run_plan(with_changes(static_plan, dut={"node": "none"}, expect=[]))
    assert result.measurement("safety.command_timeouts").value >= 1   # nobody commands: the plant is held


@pytest.mark.parametrize("fault,lost", [
    ({"signal": "dL_2", "kind": "dropout"}, False),
    ({"message": "TendonLengths", "kind": "silence"}, True),
])
def test_a_fault_that_blinds_the_dut_fails_the_right_expectation(static_plan, fault, lost):
    result = run_plan(with_changes(static_plan, fault=[fault]))
    assert result.verdict == "fail"
    assert [m.name for m in result.failed_measurements] == ["lvn_raw.recall"]
    assert (result.measurement("bus.frames_lost").value > 0) == lost


def test_reference_dut_passes_as_its_own_process_through_the_hub(static_plan, tmp_path):
    from harness.hub import Hub

    config = json.dumps(static_plan.plan.dut.config)
    with Hub(port=0) as hub:
        # no sleep: the rig waits (heartbeat_timeout) for the DUT to announce itself before SYNC 0
        dut = subprocess.Popen([sys.executable, "-m", "harness.reference", "--bus", f"hub:127.0.0.1:{hub.port}",
                                "--config", config, "--idle-timeout", "5"], stderr=subprocess.PIPE, text=True)
        try:
            result = run_plan(static_plan, RunOptions(bus=f"hub:127.0.0.1:{hub.port}", dut="external",
                                                      out_dir=str(tmp_path), heartbeat_timeout=10.0))
        finally:
            assert dut.wait(timeout=30) == 0, dut.stderr.read()
    assert result.verdict == "pass", result.reason
    assert result.measurement("lvn_raw.recall").value == 1.0
    assert result.provenance["dut_version"] == "0.1.0"            # from the Version frame it joined with
    frames = [m for m in read_log(tmp_path / static_plan.plan.plan.name / "can.blf")]
    assert len({m.arbitration_id for m in frames}) >= 5   # SYNC, sensors, commands, heartbeat, events


def test_no_external_dut_ends_in_error_saying_how_to_start_one(static_plan):
    from harness.hub import Hub

    with Hub(port=0) as hub:
        spec = f"hub:127.0.0.1:{hub.port}"
        result = run_plan(static_plan, RunOptions(bus=spec, dut="external", heartbeat_timeout=0.3))
    assert result.verdict == "error" and result.reason.startswith("DUT timeout: no DUT joined")
    assert spec in result.reason and f"python -m harness.reference --bus {spec}" in result.reason


class _Silent:
    """A DUT node that joins and then never answers a SYNC."""

    version = (0, 0, 1)

    def step(self, now_ns: int) -> None:
        pass


def test_external_dut_that_joins_but_never_answers_ends_in_error(static_plan):
    from buscontract.busspec import open_bus
    from buscontract.sync import run_on_sync
    from harness.hub import Hub

    with Hub(port=0) as hub:
        spec = f"hub:127.0.0.1:{hub.port}"
        bus = open_bus(spec, "dut")
        steps = []
        dut = threading.Thread(target=lambda: steps.append(
            run_on_sync(lambda stepper: _Silent(), bus, "tendril", 500_000, idle_timeout=1.0, join_timeout=30.0)))
        dut.start()
        try:
            result = run_plan(static_plan, RunOptions(bus=spec, dut="external", heartbeat_timeout=1.0))
        finally:
            dut.join(timeout=30)
            bus.shutdown()
    assert result.verdict == "error" and "did not echo SYNC counter 0" in result.reason, result.reason
    assert result.provenance["dut_version"] == "0.0.1" and steps == [1]


def test_a_baseline_run_with_an_external_dut_is_refused_before_it_starts(static_plan):
    plan = with_changes(static_plan, plan={**static_plan.plan.plan.model_dump(), "baseline": True})
    with pytest.raises(ValueError, match="plan.baseline: a baseline run needs an in-process DUT"):
        run_plan(plan, RunOptions(bus="hub:127.0.0.1:9", dut="external"))


def test_an_external_dut_of_another_contract_major_is_refused(static_plan):
    """The DUT says (Version frame) it was built against contract 2.0; this rig speaks 1.x: verdict error, and
    no SYNC is ever sent."""
    import can

    from buscontract.busspec import open_bus
    from buscontract.sync import SyncConvention
    from harness.hub import Hub

    class Future:
        version, contract_version = (3, 0, 0), (2, 0)

    convention = SyncConvention.for_robot("tendril")
    frames = [can.Message(arbitration_id=i, data=d, is_extended_id=False) for i, d in convention.announcement(Future)]
    stop, seen = threading.Event(), []

    def announce(bus) -> None:   # as a DUT process does until its first SYNC (paced, not a synchronisation)
        while not stop.is_set():
            for frame in frames:
                bus.send(frame)
            while (message := bus.recv(0.05)) is not None:
                seen.append(message.arbitration_id)

    with Hub(port=0) as hub:
        spec = f"hub:127.0.0.1:{hub.port}"
        bus = open_bus(spec, "dut")
        dut = threading.Thread(target=announce, args=(bus,))
        dut.start()
        try:
            result = run_plan(static_plan, RunOptions(bus=spec, dut="external", heartbeat_timeout=10.0))
        finally:
            stop.set()
            dut.join(timeout=10)
            bus.shutdown()
    assert result.verdict == "error", result.reason
    assert "contract 2.0" in result.reason and "major" in result.reason and spec in result.reason
    assert convention.sync.frame_id not in seen


def test_truth_impulse_of_a_scripted_half_sine(static_plan):
    plan = with_changes(static_plan, impact=[{"t": 1.00035, "duration": 0.002, "peak_force": 0.5,
                                              "direction": [0.0, 1.0, 0.0]}], expect=[])
    record = execute_plan(plan, RunOptions())
    (episode,) = truth_episodes(record.traces, 0.001, plan.interface)
    assert np.linalg.norm(episode.impulse) == pytest.approx(0.5 * 0.002 * 2 / np.pi, rel=0.01)
    assert abs(episode.onset - 1.001) < 0.0015 and episode.impulse[1] > 0


def test_golden_trace_detects_a_perturbed_plant_and_update_repairs_it(tmp_path):
    """A plant parameter off by 5 % fails the golden comparison naming signal and time; `harness golden update`
    rewrites the file; the perturbed plant then passes. (On a copy of the plan and its golden file.)"""
    golden_file = tmp_path / "golden.parquet"
    loaded = load_plan(GOLDEN)
    shutil.copy(ROOT / loaded.plan.golden.trace, golden_file)
    text = GOLDEN.read_text().replace(loaded.plan.golden.trace, str(golden_file))
    plan_file = tmp_path / "golden-swing.toml"
    plan_file.write_text(text)
    assert run_plan(load_plan(plan_file)).verdict == "pass"
    plan_file.write_text(text.replace("params = { theta_x_start", "params = { EI = 0.15, theta_x_start"))
    result = run_plan(load_plan(plan_file))
    assert result.verdict == "fail" and result.golden["signal"] in loaded.plan.golden.signals
    assert result.reason.startswith(f"golden: {result.golden['signal']} deviates") and result.golden["time"] > 0
    update = subprocess.run([sys.executable, "-m", "harness.cli", "golden", "update", str(plan_file), "--out",
                             str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT)
    assert update.returncode == 0, update.stderr
    assert "golden" in (tmp_path / "out" / "tendril-golden-swing" / "report.html").read_text()
    assert run_plan(load_plan(plan_file)).verdict == "pass"


def test_sigterm_leaves_a_readable_log_and_an_interrupted_result(tmp_path):
    plan = tmp_path / "long.toml"
    plan.write_text(STATIC.read_text().replace("duration = 4.0", "duration = 30.0")
                    .replace('name = "tendril-static-taps-reference"', 'name = "long-run"'))
    process = subprocess.Popen([sys.executable, "-m", "harness.cli", "run", str(plan), "--out", str(tmp_path),
                                "--no-progress"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               cwd=ROOT)
    log = tmp_path / "long-run" / "can.blf"
    # SIGTERM once the run is well under way: its log holds a first flushed container (BLF writes 128 KiB of
    # objects at a time, some 2000 frames), polled with a deadline
    _poll_while_running(process, lambda: log.is_file() and log.stat().st_size > 1024, deadline_s=120.0)
    process.send_signal(signal.SIGTERM)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 3, stdout + stderr
    result = json.loads((tmp_path / "long-run" / "result.json").read_text())
    assert result["verdict"] == "error" and result["reason"] == "interrupted"
    frames = list(read_log(tmp_path / "long-run" / "can.blf"))
    assert len(frames) > 1000 and frames[-1].timestamp > frames[0].timestamp
    assert 0 < result["timing"]["simulated_time"] < 30.0


def _poll_while_running(process: subprocess.Popen, condition, deadline_s: float) -> None:
    """Return once `condition()` holds; fail if the process ends first or the deadline passes."""
    deadline = time.monotonic() + deadline_s
    while not condition():
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"condition not reached within {deadline_s:g} s")
        try:
            process.wait(timeout=0.02)          # the poll interval; returns early only if the process ended
        except subprocess.TimeoutExpired:
            continue
        pytest.fail(f"the process ended before the condition held: {process.communicate()}")


def test_junit_validates_against_the_schema(static_plan, tmp_path):
    schema = xmlschema.XMLSchema(str(JUNIT_XSD))
    passing = write_outputs(run_plan(static_plan), tmp_path / "a")
    failing = write_outputs(run_plan(with_changes(static_plan, dut=BLIND)), tmp_path / "b")
    for folder in (passing, failing):
        schema.validate(str(folder / "junit.xml"))
    text = (failing / "junit.xml").read_text()
    assert "<failure" in text and "lvn_raw.recall" in text
