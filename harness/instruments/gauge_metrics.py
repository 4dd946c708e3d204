"""The force gauge's measurements (paper 1 §IV-E, the DIM against a load cell): the gauge's force in each tap — its
impulse over the tap and the detection window after it (which holds the load cell's lag), over the tap's duration,
the same quantity a detector's impulse estimate is scored against — and each force-estimating detector's mean
absolute difference from it, tap by tap, matched by time as the paper matched the two."""
from __future__ import annotations

import math
from typing import Iterable, Sequence

import numpy as np

from harness.scoring import Episode


def tap_forces(times: np.ndarray, values: np.ndarray, episodes: Sequence[Episode], window: float,
               period: float) -> list[float]:
    """Per episode: Σ readings × period over [onset, end + window] (cut at the next episode's onset) / duration
    (NaN without readings there)."""
    taken = ~np.isnan(values)
    times, values = times[taken], values[taken]
    forces = []
    for k, episode in enumerate(episodes):
        stop = min(episode.end + window, episodes[k + 1].onset if k + 1 < len(episodes) else math.inf)
        inside = (times >= episode.onset) & (times < stop)
        if not inside.any() or episode.duration <= 0:
            forces.append(math.nan)
            continue
        forces.append(float(values[inside].sum() * period / episode.duration))
    return forces


def gauge_metrics(traces: dict[str, np.ndarray], name: str, rate: float, episodes: Sequence[Episode],
                  events: Iterable[dict], window: float, force_detectors: Iterable[str]) -> dict[str, float]:
    """`gauge.taps`, `gauge.tap_force_mean|min|max` and `<detector>.gauge_error` for the gauge `name`."""
    times = np.asarray(traces[f"instrument.{name}_time"], dtype=float)
    values = np.asarray(traces[f"instrument.{name}"], dtype=float)
    taken = np.sort(times[~np.isnan(values)])
    # the readings' own spacing (a rate the steps cannot keep, e.g. 300 Hz on 1 ms steps, is not the plan's)
    period = float(np.median(np.diff(taken))) if len(taken) > 1 else 1.0 / rate
    forces = tap_forces(times, values, episodes, window, period)
    measured = [f for f in forces if not math.isnan(f)]
    out = {"gauge.taps": float(len(measured)),
           "gauge.tap_force_mean": float(np.mean(measured)) if measured else math.nan,
           "gauge.tap_force_min": float(np.min(measured)) if measured else math.nan,
           "gauge.tap_force_max": float(np.max(measured)) if measured else math.nan}
    by_onset = {episode.onset: force for episode, force in zip(episodes, forces)}
    rows = list(events)
    for detector in force_detectors:
        errors = [abs(row["force_est"] - by_onset[row["t_true"]]) for row in rows
                  if row["detector"] == detector and row["t_true"] is not None and row["force_est"] is not None
                  and not math.isnan(by_onset.get(row["t_true"], math.nan))]
        out[f"{detector}.gauge_error"] = float(np.mean(errors)) if errors else math.nan
    return out
