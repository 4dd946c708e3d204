"""contact.recorded + contact.offline over a run's own CAN log: the log gives back what the node received (frames
that failed their check as NaN), and the offline detectors with the node's event logic reproduce the node's
detections from the log alone."""
from __future__ import annotations

import numpy as np
import pytest

from contact.events import event_onsets
from contact.offline import run_offline
from contact.presets import load_preset
from contact.recorded import LogReadError, read_can_log
from harness.plan.loader import LoadedPlan, parse_plan
from harness.runner import Run, RunOptions

HOLD = {
    "plan": {"name": "log-hold", "plant": "tendril", "duration": 7.0, "seed": 5},
    "operator": {"goal": "hold", "theta": [0.0, 0.0]},
    "impact": [{"t": 1.0, "duration": 0.02, "peak_force": 0.5, "direction": [1.0, 0.0, 0.0]},
               {"t": 5.5, "duration": 0.02, "peak_force": 0.3, "direction": [0.0, -1.0, 0.0]}],
    "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static"},
}


def run(data: dict, out_dir):
    loaded = LoadedPlan(parse_plan(data, "inline.toml"), "inline.toml", "0" * 64, "")
    runner = Run(loaded, RunOptions(out_dir=str(out_dir)))
    return runner, runner.execute(), out_dir / data["plan"]["name"] / "can.blf"


def test_the_log_gives_back_what_the_node_received(tmp_path):
    faults = [{"message": "TendonLengths", "kind": "corrupt", "probability": 0.02, "bits": 3},
              {"message": "TendonTensions", "kind": "frozen", "start": 3.0, "end": 3.05}]
    runner, record, log = run({**HOLD, "fault": faults}, tmp_path)
    samples = read_can_log(log)
    assert len(samples.times) == record.step_count
    assert np.allclose(samples.times, record.traces["time"][:record.step_count], rtol=0, atol=1e-12)
    measured = np.stack([record.traces[f"measured.dL_{i}"] for i in (1, 2, 3)], axis=1)[:record.step_count]
    read = ~np.isnan(samples.lengths[:, 0])
    assert np.max(np.abs(samples.lengths[read] - measured[read])) < 1e-12      # 25 µm counts on a 1 µm raw scale
    frames = runner.dut.frames
    assert samples.rejected["TendonLengths"] == frames[("TendonLengths", "corrupted")] > 50
    assert samples.rejected["TendonTensions"] == frames[("TendonTensions", "frozen")] >= 45
    assert np.count_nonzero(~read) == samples.rejected["TendonLengths"]


def test_offline_detectors_over_the_log_reproduce_the_node_detections(tmp_path):
    _, record, log = run(HOLD, tmp_path)
    preset = load_preset("tendril", "tuned-static")
    samples = read_can_log(log)
    outputs = run_offline(preset, samples.times, samples.lengths, samples.tensions)
    for detector, threshold in preset.thresholds.items():
        online = [d.t for d in record.detections if d.detector == detector]
        offline = event_onsets(samples.times, outputs.values[detector], threshold, preset.settings, detector)
        assert len(offline) == len(online), detector
        assert np.allclose(offline, online, rtol=0, atol=1e-9), detector
    assert len([d for d in record.detections if d.detector == "dim"]) == 2


def test_a_file_that_is_not_a_can_log_is_a_clear_error(tmp_path):
    empty = tmp_path / "empty.blf"
    can_log = tmp_path / "other.asc"
    can_log.write_text("date Mon Dec 14 00:00:00.000 2026\nbase hex  timestamps absolute\n")
    with pytest.raises(LogReadError, match="other.asc: no tendril SYNC frame in the log"):
        read_can_log(can_log)
    empty.write_bytes(b"")
    with pytest.raises(LogReadError, match="empty.blf"):
        read_can_log(empty)
    with pytest.raises(LogReadError, match="missing.blf"):
        read_can_log(tmp_path / "missing.blf")
