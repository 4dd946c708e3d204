"""Scoring DUT detections against ground truth (DESIGN.md §3): contact episodes from the plant's truth (force above
0.05 N, episodes less than 50 ms apart merged); a true positive is the first detection in [onset, onset + W];
later detections in the same episode count as neither; a false alarm is a detection in non-contact time outside
[end, end + W]. Pure functions on plain data, so tables of synthetic cases test them directly."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from buscontract.events import DetectorTraits

CONTACT_FORCE = 0.05     # N
MERGE_GAP = 0.05         # s


@dataclass(frozen=True)
class Episode:
    onset: float
    end: float
    peak: float = 0.0
    impulse: tuple[float, float, float] = (0.0, 0.0, 0.0)
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)
    unobservable: tuple[float, float, float] | None = None   # n_c of MODELS.md §2 at the onset, if any

    @property
    def duration(self) -> float:
        return self.end - self.onset

    @property
    def mean_force(self) -> float:
        """|∫F dt| / duration: the force a detector's impulse estimate is compared with (MODELS.md §6)."""
        return math.sqrt(sum(c * c for c in self.impulse)) / self.duration if self.duration > 0 else self.peak


@dataclass(frozen=True)
class Detection:
    t: float
    detector: str
    magnitude: float = 0.0
    direction: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass
class DetectorScore:
    detector: str
    episodes: int
    true_positives: int = 0
    false_alarms: int = 0
    non_contact_time: float = 0.0
    latencies: list[float] = field(default_factory=list)
    force_errors: list[float] = field(default_factory=list)
    direction_errors: list[float] = field(default_factory=list)
    detections: int = 0
    estimates_force: bool = False         # the contract's traits: the event magnitude is a force [N]
    estimates_direction: bool = False     # the events carry a direction

    def metrics(self) -> dict[str, float]:
        nan = math.nan
        out = {
            f"{self.detector}.recall": self.true_positives / self.episodes if self.episodes else nan,
            f"{self.detector}.false_alarms": float(self.false_alarms),
            f"{self.detector}.false_alarm_rate": self.false_alarms / self.non_contact_time
            if self.non_contact_time > 0 else nan,
            f"{self.detector}.latency_median": float(np.median(self.latencies)) if self.latencies else nan,
            f"{self.detector}.latency_p95": float(np.percentile(self.latencies, 95)) if self.latencies else nan,
            f"{self.detector}.detections": float(self.detections),
        }
        if self.estimates_force:
            out[f"{self.detector}.force_error"] = float(np.mean(self.force_errors)) if self.force_errors else nan
        if self.estimates_direction:
            out[f"{self.detector}.direction_error"] = (float(np.mean(self.direction_errors))
                                                       if self.direction_errors else nan)
        return out


def episodes_from_mask(times: Sequence[float], in_contact: Sequence[bool], step: float,
                       merge_gap: float = MERGE_GAP) -> list[tuple[int, int]]:
    """Index ranges [first, last] of contact, runs less than `merge_gap` apart merged."""
    runs: list[list[int]] = []
    for i, contact in enumerate(in_contact):
        if not contact:
            continue
        if runs and (times[i] - times[runs[-1][1]]) - step < merge_gap - 1e-12:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return [(a, b) for a, b in runs]


def _angle(a: Sequence[float], b: Sequence[float]) -> float:
    na, nb = math.sqrt(sum(x * x for x in a)), math.sqrt(sum(x * x for x in b))
    if na == 0 or nb == 0:
        return math.nan
    cosine = sum(x * y for x, y in zip(a, b)) / (na * nb)
    return math.acos(max(-1.0, min(1.0, cosine)))


def _project_out(vector: Sequence[float], normal: Sequence[float] | None) -> tuple[float, ...]:
    if normal is None:
        return tuple(vector)
    along = sum(v * n for v, n in zip(vector, normal))
    return tuple(v - along * n for v, n in zip(vector, normal))


def score_detector(detector: str, episodes: Sequence[Episode], detections: Sequence[Detection],
                   duration: float, window: float, traits: DetectorTraits = DetectorTraits()
                   ) -> tuple[DetectorScore, list[dict]]:
    """Score one detector; also returns the event rows of result.json (one per episode, one per false alarm).
    Force and direction errors only where the contract's traits say its events carry them."""
    times = sorted((d for d in detections if d.detector == detector), key=lambda d: d.t)
    score = DetectorScore(detector, len(episodes), detections=len(times), estimates_force=detector in traits.force,
                          estimates_direction=detector in traits.direction)
    contact = sum(max(0.0, min(e.end, duration) - max(e.onset, 0.0)) for e in episodes)
    score.non_contact_time = max(0.0, duration - contact)
    events: list[dict] = []
    for episode in episodes:
        first = next((d for d in times if episode.onset <= d.t <= episode.onset + window), None)
        row = {"t_true": episode.onset, "t_detected": None, "detector": detector, "latency": None,
               "force_true": episode.mean_force, "force_est": None}
        if first is not None:
            score.true_positives += 1
            latency = first.t - episode.onset
            score.latencies.append(latency)
            row.update(t_detected=first.t, latency=latency, force_est=first.magnitude)
            if detector in traits.force:
                score.force_errors.append(abs(first.magnitude - episode.mean_force))
            if detector in traits.direction and any(first.direction):
                normal = episode.unobservable if detector in traits.projected else None
                score.direction_errors.append(_angle(_project_out(first.direction, normal),
                                                     _project_out(episode.impulse, normal)))
        events.append(row)
    for detection in times:
        if not any(e.onset <= detection.t <= e.end + window for e in episodes):
            score.false_alarms += 1
            events.append({"t_true": None, "t_detected": detection.t, "detector": detector, "latency": None,
                           "force_true": None, "force_est": detection.magnitude})
    return score, events


def score_all(detectors: Sequence[str], episodes: Sequence[Episode], detections: Sequence[Detection],
              duration: float, window: float, traits: DetectorTraits = DetectorTraits()
              ) -> tuple[dict[str, float], list[dict]]:
    metrics: dict[str, float] = {}
    events: list[dict] = []
    for detector in detectors:
        score, rows = score_detector(detector, episodes, detections, duration, window, traits)
        metrics.update(score.metrics())
        events.extend(rows)
    events.sort(key=lambda e: (e["t_true"] if e["t_true"] is not None else e["t_detected"], e["detector"]))
    return metrics, events
