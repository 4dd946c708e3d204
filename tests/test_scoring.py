"""Scoring against ground truth on synthetic episodes and detections: a table of cases with the exact recall, false
alarms and latencies DESIGN.md §3 prescribes (TP = first detection in [onset, onset + W]; later ones in the episode
count as neither; false alarm = a detection in non-contact time outside [end, end + W]; episodes < 50 ms apart
merge)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from buscontract.events import DetectorTraits, detector_traits
from harness.scoring import Detection, Episode, episodes_from_mask, score_detector

W = 0.1
EPISODES = [Episode(1.0, 1.02), Episode(2.0, 2.3), Episode(3.0, 3.01)]

CASES = {
    # name: (detection times, recall, false alarms, latencies)
    "on time": ([1.01, 2.05, 3.0], 1.0, 0, [0.01, 0.05, 0.0]),
    "early (before onset)": ([0.99, 2.0, 3.0], 2 / 3, 1, [0.0, 0.0]),
    "late (after onset + W, still in contact)": ([1.0, 2.2, 3.0], 2 / 3, 0, [0.0, 0.0]),
    "late, in the grace after the end": ([1.09, 2.0, 3.05], 1.0, 0, [0.09, 0.0, 0.05]),
    "double in one episode": ([1.0, 1.01, 2.0, 2.05, 3.0], 1.0, 0, [0.0, 0.0, 0.0]),
    "between episodes": ([1.0, 1.5, 2.0, 2.6, 3.0], 1.0, 2, [0.0, 0.0, 0.0]),
    "just outside the grace": ([1.0, 1.12 + 1e-9, 2.0, 3.0], 1.0, 1, [0.0, 0.0, 0.0]),
    "missed everything": ([], 0.0, 0, []),
    "only false alarms": ([0.5, 1.5, 2.5, 4.0], 0.0, 4, []),
    "exactly at onset + W": ([1.1, 2.1, 3.1], 1.0, 0, [0.1, 0.1, 0.1]),
}


@pytest.mark.parametrize("name", list(CASES))
def test_scoring_table(name):
    times, recall, false_alarms, latencies = CASES[name]
    score, events = score_detector("dim", EPISODES, [Detection(t, "dim") for t in times], duration=5.0, window=W)
    metrics = score.metrics()
    assert metrics["dim.recall"] == pytest.approx(recall)
    assert metrics["dim.false_alarms"] == false_alarms
    assert score.latencies == pytest.approx(latencies)
    contact_time = sum(e.duration for e in EPISODES)
    assert metrics["dim.false_alarm_rate"] == pytest.approx(false_alarms / (5.0 - contact_time))
    if latencies:
        assert metrics["dim.latency_median"] == pytest.approx(float(np.median(latencies)))
    else:
        assert math.isnan(metrics["dim.latency_median"])
    assert len([e for e in events if e["t_true"] is None]) == false_alarms


def test_other_detectors_are_not_counted():
    score, _ = score_detector("lw", EPISODES, [Detection(1.0, "dim"), Detection(2.0, "lw")], 5.0, W)
    assert score.true_positives == 1 and score.detections == 1


@pytest.mark.parametrize("mask,expected", [
    ([0, 1, 1, 0, 0, 1, 0], [(1, 5)]),                       # 20 ms without contact: merged
    ([1, 0, 0, 0, 0, 0, 0, 1], [(0, 0), (7, 7)]),             # 60 ms without contact: separate
    ([1, 0, 0, 0, 0, 1], [(0, 5)]),                           # 40 ms without contact: merged
    ([0, 0, 0], []),
])
def test_episode_merging(mask, expected):
    step = 0.01
    times = [i * step for i in range(len(mask))]
    assert episodes_from_mask(times, [bool(m) for m in mask], step) == expected


DIM_TRAITS = DetectorTraits(force=frozenset({"dim"}), direction=frozenset({"dim"}), projected=frozenset({"dim"}))


def test_the_contract_says_which_detectors_estimate_force_and_direction():
    traits = detector_traits("tendril")
    assert traits.force == {"dim", "torque"} and traits.direction == {"dim"} and traits.projected == {"dim"}
    episode = Episode(1.0, 1.02, impulse=(0.006, 0.0, 0.0))
    score, _ = score_detector("lw", [episode], [Detection(1.005, "lw", 0.3, (1.0, 0.0, 0.0))], 5.0, W, traits)
    assert "lw.force_error" not in score.metrics() and "lw.direction_error" not in score.metrics()


def test_force_and_direction_error_for_force_detectors():
    episode = Episode(1.0, 1.02, impulse=(0.006, 0.0, 0.0), unobservable=(0.0, 0.0, 1.0))
    detection = Detection(1.005, "dim", magnitude=0.25, direction=(0.0, 1.0, 0.5))
    score, _ = score_detector("dim", [episode], [detection], 5.0, W, DIM_TRAITS)
    assert score.force_errors == pytest.approx([abs(0.25 - 0.3)])
    # projected onto the plane normal to n_c = z: (0, 1, 0) against (1, 0, 0): 90 degrees
    assert score.direction_errors == pytest.approx([math.pi / 2])
