"""contact.recorded + contact.offline over a run's own CAN log: the log gives back the samples the node used (NaN
where it skipped one) and which of them its guard withheld, and the offline detectors with the node's event logic
reproduce the node's reported detections from the log alone — with lost, frozen, corrupted and late frames."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from contact.events import event_onsets
from contact.offline import run_offline
from contact.presets import load_preset
from contact.recorded import LogReadError, read_can_log
from harness.plan.loader import load_plan_data
from harness.runner import Run, RunOptions

HOLD = {
    "plan": {"name": "log-hold", "plant": "tendril", "duration": 7.0, "seed": 5},
    "operator": {"goal": "hold", "theta": [0.0, 0.0]},
    "impact": [{"t": 1.0, "duration": 0.02, "peak_force": 0.5, "direction": [1.0, 0.0, 0.0]},
               {"t": 5.5, "duration": 0.02, "peak_force": 0.3, "direction": [0.0, -1.0, 0.0]}],
    "dut": {"node": "contact.continuum:ContinuumNode", "preset": "tuned-static"},
}


FAULTS = [{"message": "TendonLengths", "kind": "corrupt", "probability": 0.002, "bits": 3},
          {"message": "TendonLengths", "kind": "drop", "probability": 0.001},
          {"message": "TendonTensions", "kind": "frozen", "start": 3.0, "end": 3.05},
          {"message": "TendonLengths", "kind": "delay", "delay": 0.0007, "start": 4.0, "end": 4.02},
          {"message": "MotorPositions", "kind": "corrupt", "probability": 0.02, "bits": 1}]


def run(data: dict, out_dir):
    """Run an inline plan with its CAN log in out_dir; note what the node fed its detectors at every step."""
    loaded = load_plan_data(data, "inline.toml")
    fed: list = []

    class BankWatcher:
        def built(self, run: Run) -> None:
            bank = run.dut.bank
            update = bank.update

            def watched(t_ns, lengths, tensions):
                fed.append((t_ns, lengths, tensions))
                update(t_ns, lengths, tensions)

            bank.update = watched
            bank.skip = lambda t_ns: watched(t_ns, None, None)

    runner = Run(loaded, RunOptions(out_dir=str(out_dir)), observers=(BankWatcher(),))
    record = runner.execute()
    return runner, record, out_dir / data["plan"]["name"] / "can.blf", fed


def test_the_log_gives_back_the_samples_the_node_used(tmp_path):
    runner, record, log, fed = run({**HOLD, "fault": FAULTS}, tmp_path)
    samples = read_can_log(log)
    assert len(samples.times) == len(fed) == record.step_count
    assert np.allclose(samples.times, [t_ns * 1e-9 for t_ns, _, _ in fed], rtol=0, atol=0)
    skipped = np.array([lengths is None for _, lengths, _ in fed])
    assert np.array_equal(np.isnan(samples.lengths[:, 0]), skipped)
    assert np.array_equal(np.isnan(samples.tensions[:, 0]), skipped)
    used = [(lengths, tensions) for _, lengths, tensions in fed if lengths is not None]
    assert np.array_equal(samples.lengths[~skipped], np.array([u[0] for u in used]))
    assert np.array_equal(samples.tensions[~skipped], np.array([u[1] for u in used]))
    frames = runner.dut.frames
    assert samples.rejected["TendonLengths"] == frames[("TendonLengths", "corrupted")] > 5
    assert samples.rejected["TendonTensions"] == frames[("TendonTensions", "frozen")] >= 45
    assert samples.rejected["MotorPositions"] == frames[("MotorPositions", "corrupted")] > 0
    assert 0.02 < samples.guarded.mean() < 0.5 and samples.guarded[:12].all()


def test_offline_over_the_log_reproduces_the_node_detections_with_bad_frames(tmp_path):
    # the DIM, the LVN and the LW under the swing a tap leaves: they fire all through it, so every detector's
    # onsets are there to compare and the guard has work to do
    low = {"dim": 0.12, "lvn": 0.002, "lw": 0.006}
    held = {**HOLD, "dut": {**HOLD["dut"], "config": {"thresholds": low}}}
    _, record, log, _ = run({**held, "fault": FAULTS}, tmp_path)
    preset = load_preset("tendril", "tuned-static")
    preset = replace(preset, thresholds={**preset.thresholds, **low})
    samples = read_can_log(log)
    outputs = run_offline(preset, samples.times, samples.lengths, samples.tensions)
    for detector, threshold in preset.thresholds.items():
        online = [d.t for d in record.detections if d.detector == detector]
        offline = event_onsets(samples.times, outputs.values[detector], threshold, preset.settings, detector,
                               samples.guarded)
        assert len(offline) == len(online), detector
        assert np.allclose(offline, online, rtol=0, atol=1e-9), detector
    # the guard matters here: a bad frame just before the second tap (5.5 s) withholds the DIM's event for it
    reported = {round(d.t, 6) for d in record.detections if d.detector == "dim"}
    unguarded = {round(t, 6) for t in event_onsets(samples.times, outputs.values["dim"], preset.threshold("dim"),
                                                   preset.settings)}
    second_tap = {t for t in unguarded if 5.5 <= t < 5.6}
    assert reported < unguarded and second_tap and not second_tap & reported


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
