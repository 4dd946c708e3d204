"""The Tendril DUT node through the rig: lost, frozen and corrupted sensor frames are counted, reported on the bus
and never become contact events; the node holds the commanded bend by inverse statics; it answers every SYNC and runs as its own
process on the hub."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.bus.recorder import read_log
from harness.plan.loaded import LoadedPlan
from harness.plan.loader import load_plan_data
from harness.runner import Run, RunOptions, run_plan

QUIET_HOLD = {
    "plan": {"name": "quiet-hold", "plant": "tendril", "duration": 3.0, "seed": 3},
    "operator": {"goal": "hold", "theta": [0.0, 0.0]},
    # thresholds a quiet hold's noise could reach (tuned-static's own LVN and LW sit above a tap's swing)
    "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static",
            "config": {"thresholds": {"lw": 0.006, "lvn": 0.002, "dim": 0.12}}},
}


def plan(data: dict) -> LoadedPlan:
    return load_plan_data(data, "inline.toml")


def test_bad_sensor_frames_are_counted_reported_and_never_become_events(tmp_path):
    faults = [{"message": "TendonLengths", "kind": "corrupt", "probability": 0.03, "bits": 3},
              {"message": "TendonLengths", "kind": "drop", "probability": 0.03, "burst": 2},
              {"message": "TendonLengths", "kind": "frozen", "start": 1.5, "end": 1.6},
              {"message": "TendonTensions", "kind": "corrupt", "probability": 0.03, "bits": 5}]
    run = Run(plan({**QUIET_HOLD, "fault": faults}), RunOptions(out_dir=str(tmp_path)))
    record = run.execute()
    assert record.verdict_error is None
    frames = run.dut.frames
    assert frames[("TendonLengths", "corrupted")] > 30 and frames[("TendonTensions", "corrupted")] > 30
    assert frames[("TendonLengths", "frozen")] >= 90
    assert frames[("TendonLengths", "lost")] > 30
    assert record.detections == []
    assert run.dut.events_sent == 0
    # Reported over the bus: SensorFrameStatus every 100 ms, the last one at 2.9 s of the 3 s run. Oracle: the
    # frames on the wire (the run's log) whose CRC-8/AUTOSAR, computed by crccheck, does not match.
    on_wire = sum(_bad_checksum(m) for m in read_log(tmp_path / "quiet-hold" / "can.blf"))
    held, reported = run.dut.frame_status(), record.safety
    assert on_wire - 2 <= held.corrupted <= on_wire                        # the last step's frames may be unread
    assert 0 < held.corrupted - reported["dut.frames_corrupted"] <= 10     # the last 100 ms are not reported yet
    dropped = sum(f.counts.get("dropped", 0) for f in run.bus_faults.all)
    assert held.missing >= dropped and 0 < reported["dut.frames_missing"] <= held.missing
    assert reported["dut.frames_frozen"] == held.frozen == frames[("TendonLengths", "frozen")]
    assert reported["dut.frames_wrong_length"] == 0


def _bad_checksum(message) -> bool:
    from crccheck.crc import Crc8Autosar

    from buscontract.codec import codecs_for
    from buscontract.contract import dbc_attribute

    codecs = codecs_for("tendril")
    for name in ("TendonLengths", "TendonTensions"):
        if message.arbitration_id == codecs[name].frame_id:
            data_id = int(dbc_attribute(codecs[name].message, "E2EDataId"))
            data = bytes(message.data)
            return Crc8Autosar.calc(data_id.to_bytes(2, "little") + data[:7]) != data[7]
    return False


def test_every_detector_the_node_runs_is_scored_and_a_silent_one_has_recall_zero():
    """No expectation names any detector here: the result still scores all five the preset runs. The raw LVN at the
    paper's 0.05 m/s never fires on a 0.4 N tap at 25 µm encoders (at most one count per sample), so recall 0."""
    tap = {"t": 1.0, "duration": 0.02, "peak_force": 0.4, "direction": [1.0, 0.0, 0.0]}
    result = run_plan(plan({**QUIET_HOLD, "impact": [tap]}), RunOptions())
    values = {m.name: m.value for m in result.measurements}
    assert values["truth.episodes"] == 1
    assert {f"{d}.recall" for d in ("lw", "lvn_raw", "lvn", "dim", "mo")} <= set(values)
    assert values["lvn_raw.recall"] == 0.0 and values["lvn_raw.detections"] == 0
    assert values["dim.recall"] == values["lvn.recall"] == values["mo.recall"] == 1.0


def test_the_same_corruption_would_look_like_contact_without_the_checks():
    """Control: the corrupted lengths themselves carry jumps far above the raw-LVN threshold."""
    faults = [{"message": "TendonLengths", "kind": "corrupt", "probability": 0.03, "bits": 3}]
    run = Run(plan({**QUIET_HOLD, "fault": faults}), RunOptions())
    run.execute()
    from buscontract.codec import codecs_for
    codec = codecs_for("tendril")["TendonLengths"]
    clean = codec.encode([0.0, 0.0, 0.0, 0, 0])
    damaged = bytearray(clean)
    damaged[1] ^= 0x40
    jump = max(abs(v) for v in codec.decode(bytes(damaged))[:3])
    assert jump / 1e-3 > run.dut.thresholds["lvn_raw"]   # a 1 ms sample with this jump would fire the raw LVN


def test_the_node_holds_a_bend_by_inverse_statics():
    data = {**QUIET_HOLD, "operator": {"goal": "hold", "theta": [0.3, -0.2], "at": 0.0},
            "plant": {"params": {"B": 0.06}}}
    record = Run(plan(data), RunOptions()).execute()
    theta = np.stack([record.traces["truth.theta_x"], record.traces["truth.theta_y"]], axis=1)
    # the DUT's model matches the plant here, so the held bend is the goal up to the encoders' 25 um (≈ 3 mrad)
    assert np.allclose(theta[-1], [0.3, -0.2], atol=0.01)
    assert record.safety["safety.command_timeouts"] == 0


def test_the_node_runs_as_its_own_process_on_the_hub(tmp_path):
    from harness.hub import Hub

    data = {**QUIET_HOLD, "plan": {**QUIET_HOLD["plan"], "duration": 1.0},
            "impact": [{"t": 0.5, "duration": 0.02, "peak_force": 0.8, "direction": [1.0, 0.0, 0.0]}],
            "dut": {"node": "external"},
            "expect": [{"metric": "mo.recall", "op": ">=", "value": 1.0}]}
    with Hub(port=0) as hub:
        dut = subprocess.Popen([sys.executable, "-m", "contact.continuum", "--bus", f"hub:127.0.0.1:{hub.port}",
                                "--preset", "tuned-static", "--idle-timeout", "5"], stderr=subprocess.PIPE, text=True)
        try:   # no sleep: the node announces itself until SYNC 0 and the rig waits for it (the join)
            result = run_plan(plan(data), RunOptions(bus=f"hub:127.0.0.1:{hub.port}", dut="external",
                                                     heartbeat_timeout=10.0))
        finally:
            assert dut.wait(timeout=30) == 0, dut.stderr.read()
    assert result.verdict == "pass", result.reason
    from contact.continuum import CONTRACT_VERSION, VERSION

    assert result.provenance["dut_version"] == ".".join(map(str, VERSION))
    assert result.dut["contract"] == ".".join(map(str, CONTRACT_VERSION))


def test_online_and_offline_agree_on_a_recorded_run():
    """A rig run with taps, a dropout and lost frames: the detectors over its recorded measured traces, online
    (sample by sample, as in the node) and offline (vectorised), agree within 1e-12."""
    from contact.offline import run_offline
    from contact.presets import load_preset
    from contact.sensing import DetectorBank

    data = {**QUIET_HOLD, "impact": [{"t": 1.0, "duration": 0.02, "peak_force": 0.6, "direction": [0.0, 1.0, 0.0]}],
            "fault": [{"signal": "dL_2", "kind": "dropout", "start": 2.0, "end": 2.005},
                      {"signal": "T_1", "kind": "dropout", "start": 2.5, "end": 2.6}]}
    traces = Run(plan(data), RunOptions()).execute().traces
    times = traces["time"]
    lengths = np.stack([traces[f"measured.dL_{i}"] for i in (1, 2, 3)], axis=1)
    tensions = np.stack([traces[f"measured.T_{i}"] for i in (1, 2, 3)], axis=1)
    preset = load_preset("tendril", "tuned-static")
    offline = run_offline(preset, times, lengths, tensions)
    bank = DetectorBank(preset)
    online = {name: [] for name in bank.detectors}
    for row in range(len(times)):
        bank.update(round(times[row] * 1e9), tuple(lengths[row]), tuple(tensions[row]))
        for name, value in bank.outputs().items():
            online[name].append(value)
    for name, values in online.items():
        values = np.array(values)
        assert np.array_equal(np.isnan(values), np.isnan(offline.values[name])), name
        finite = ~np.isnan(values)
        assert finite.sum() > 2000, name
        assert np.max(np.abs(values[finite] - offline.values[name][finite])) <= 1e-12, name


def test_the_version_frame_names_the_contract_the_node_was_written_against(tmp_path):
    """The node's CONTRACT_VERSION is its own constant; this repository's DBC must be the contract it names."""
    from buscontract.codec import codecs_for
    from buscontract.contract import contract_version, load_database
    from contact.continuum import CONTRACT_VERSION, VERSION

    assert CONTRACT_VERSION == contract_version(load_database("tendril"))
    run_plan(plan({**QUIET_HOLD, "plan": {**QUIET_HOLD["plan"], "duration": 1.1}}), RunOptions(out_dir=str(tmp_path)))
    codec = codecs_for("tendril")["Version"]
    frames = [m for m in read_log(tmp_path / "quiet-hold" / "can.blf") if m.arbitration_id == codec.frame_id]
    assert len(frames) == 2                                        # at 0 s and 1 s
    major, minor, *software, _build = codec.decode(bytes(frames[0].data))
    assert (major, minor) == CONTRACT_VERSION and tuple(software) == VERSION
