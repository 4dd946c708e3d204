"""Findings of the paper-1 Tendril plans that one plan's expectations cannot state: in the box, every strike of the
flap — the flap swinging back into the tendril after its tape broke — is a DIM true positive; a plate tap is one
contact; coarse encoders cost the DIM more recall than the LVN in this plant."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from harness.obstacles.flap import Flap
from harness.plan.loader import load_plan
from harness.result import build_result
from harness.runner import Run, RunOptions, execute_plan
from harness.truth import truth_episodes

PLANS = Path(__file__).resolve().parents[1] / "test_plans" / "tendril"


def run_watching_the_flap(loaded):
    """Run the plan and note the flap's angular rate at every step (the environment's own state)."""
    rates: list[float] = []

    class FlapWatcher:
        def stepped(self, run: Run, n: int, t_ns: int) -> None:
            rates.append(next(m for m in run.environment.models if isinstance(m, Flap)).rate)

    return Run(loaded, RunOptions(), observers=(FlapWatcher(),)).execute(), np.array(rates)


def test_every_flap_strike_is_found_by_the_dim():
    loaded = load_plan(PLANS / "box.toml")
    record, rates = run_watching_the_flap(loaded)
    result = build_result(loaded, RunOptions(), record)
    flap_slot = 4                                  # three fixed walls come first, the flap is the fourth half-space
    time = record.traces["time"][:-1]
    force = record.traces[f"truth.obstacle_{flap_slot}_force"][:-1]
    touching = np.where(force > 0.05)[0]
    starts = touching[np.r_[0, np.where(np.diff(touching) > 300)[0] + 1]]
    strikes = [time[i] for i in starts if rates[i - 1] < -0.1]     # the flap closing onto the tendril
    assert len(strikes) >= 2
    found = [e["t_true"] for e in result.events if e["detector"] == "dim" and e["t_detected"] is not None
             and e["t_true"] is not None]
    for strike in strikes:
        assert any(abs(t_true - strike) < 0.05 for t_true in found), (strike, found)


def test_one_plate_stroke_is_one_contact_episode():
    """The plate-tap plan's premise: each stroke touches the tip once (no bounce back onto the plate) for 6-7 ms,
    at the time the plan's comment gives, pushing along the stroke's normal, with the peaks the comment gives."""
    loaded = load_plan(PLANS / "static-plate-taps.toml")
    record = execute_plan(loaded, RunOptions())
    episodes = truth_episodes(record.traces, loaded.plan.plan.step, loaded.interface)
    plates = loaded.plan.impact
    assert len(episodes) == len(plates) == 5
    for episode, plate, expected_onset in zip(episodes, plates, [1.0 + 5 * i for i in range(5)]):
        assert abs(episode.onset - expected_onset) < 0.01
        assert 0.005 <= episode.duration <= 0.008
        assert 0.35 < episode.peak < 1.0
        impulse = np.array(episode.impulse)
        assert impulse @ np.array(plate.normal) > 0.999 * np.linalg.norm(impulse)


def _recalls_at_no_false_alarm(loaded, detectors: tuple[str, ...], taps: list[float]) -> dict[str, float]:
    """Fraction of taps each detector finds at the lowest threshold that gives it no false alarm in free motion
    (the fair comparison between detectors: each at its own floor), from one run's recorded measurements, offline."""
    from contact.offline import run_offline
    from contact.presets import load_preset

    traces = execute_plan(loaded, RunOptions()).traces
    time = traces["time"]
    lengths = np.stack([traces[f"measured.dL_{i}"] for i in (1, 2, 3)], axis=1)
    tensions = np.stack([traces[f"measured.T_{i}"] for i in (1, 2, 3)], axis=1)
    outputs = run_offline(load_preset("tendril", loaded.plan.dut.preset), time, lengths, tensions).values
    free = time > 3.0
    for tap in taps:
        free &= ~((time >= tap - 0.01) & (time < tap + 0.6))
    recalls = {}
    for detector in detectors:
        values = outputs[detector]
        floor = np.nanmax(values[free])
        peaks = [np.nanmax(values[(time >= tap) & (time < tap + 0.08)]) for tap in taps]
        recalls[detector] = float(np.mean([peak > 1.02 * floor for peak in peaks]))
    return recalls


def test_resolution_loss_hits_the_dim_harder_than_the_lvn():
    """A stress test beyond paper 1 (which never coarsened an encoder: its resolution remark compares the Tendril's
    R = 5 mm with the OctArm's 33 mm at one encoder): at 4× coarser encoders the DIM loses more than the filtered
    LVN, and MODELS.md §3 says why: the DIM's quantisation floor ∝ q_L/(w T_s²) crosses the taps at 100 µm. The
    paper's own LVN (eq. 6, raw) has nothing to lose in motion: one count per sample is its floor at either
    resolution."""
    fine, coarse = load_plan(PLANS / "moving-taps.toml"), load_plan(PLANS / "moving-taps-100um.toml")
    taps = [impact.t for impact in fine.plan.impact]
    detectors = ("dim", "lvn", "lvn_raw")
    at_25um = _recalls_at_no_false_alarm(fine, detectors, taps)
    at_100um = _recalls_at_no_false_alarm(coarse, detectors, taps)
    assert at_25um["dim"] == 1.0 and at_100um["dim"] == 0.0
    assert at_25um["lvn"] - at_100um["lvn"] <= 0.2 and at_100um["lvn"] >= 0.5
    assert at_25um["lvn_raw"] == at_100um["lvn_raw"] == 0.0


def test_a_dim_roc_from_the_moving_run_log_without_a_rerun(tmp_path):
    """Threshold sweep of the DIM over the moving-taps run's own CAN log (contact.recorded + contact.offline + the
    node's event logic), scored against the run's truth: the plan's threshold (0.25 N) is a point of the curve with
    recall 1 and no false alarm; below the free-motion floor (0.195 N away from the taps, 0.214 N over the whole run
    with the start-up) false alarms appear and grow as the threshold falls, far above it taps are lost. Deep below the floor recall drops again: the detector is already in
    an event, or in the refractory time after one, when a tap arrives — false alarms mask taps."""
    from contact.events import event_onsets
    from contact.offline import run_offline
    from contact.presets import load_preset
    from contact.recorded import read_can_log
    from harness.scoring import Detection, score_detector

    loaded = load_plan(PLANS / "moving-taps.toml")
    record = Run(loaded, RunOptions(out_dir=str(tmp_path))).execute()
    episodes = truth_episodes(record.traces, loaded.plan.plan.step, loaded.interface)
    preset = load_preset("tendril", loaded.plan.dut.preset)
    samples = read_can_log(tmp_path / loaded.plan.plan.name / "can.blf")
    dim = run_offline(preset, samples.times, samples.lengths, samples.tensions, ["dim"]).values["dim"]
    curve = []
    for threshold in (0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5):
        onsets = event_onsets(samples.times, dim, threshold, preset.settings, "dim", samples.guarded)
        score, _ = score_detector("dim", episodes, [Detection(t, "dim") for t in onsets], record.duration,
                                  loaded.plan.plan.window)
        metrics = score.metrics()
        curve.append((threshold, metrics["dim.recall"], metrics["dim.false_alarms"]))
    recalls, false_alarms = [c[1] for c in curve], [c[2] for c in curve]
    assert false_alarms == sorted(false_alarms, reverse=True) and false_alarms[0] > 10 * false_alarms[2] > 0
    above_floor = recalls[2:]                                    # from 0.2 N up
    assert above_floor == sorted(above_floor, reverse=True) and recalls[-1] < 1.0
    assert dict((t, (r, f)) for t, r, f in curve)[0.25] == (1.0, 0.0)
    assert recalls[0] < recalls[1] == 1.0                         # masking by false alarms at 0.1 N
