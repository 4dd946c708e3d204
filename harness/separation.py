"""A detector's separation over a run: how far its output on contact stands above its output in free motion, from
the per-sample diagnostics the DUT sends on `diag` (the cross-robot figure of paper 1's resolution remark)."""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from harness.scoring import Episode

FREE_MOTION_PERCENTILE = 99.0


def detector_separations(traces: Mapping[str, np.ndarray], episodes: Sequence[Episode], window: float,
                     diag_signals: Mapping[str, str]) -> dict[str, float | None]:
    """`<detector>.separation` for every detector whose output the diag channel carries: the smallest contact peak (the
    output's maximum over [onset, end + window] of each truth episode) ÷ the output's 99th percentile outside every
    such interval (free motion, the swing a contact leaves included). None without a contact, without free motion,
    or where free motion leaves the output at 0 (a still, noise-free reading)."""
    time = traces["time"]
    in_contact = np.zeros(len(time), dtype=bool)
    intervals = []
    for episode in episodes:
        inside = (time >= episode.onset) & (time <= episode.end + window)
        intervals.append(inside)
        in_contact |= inside
    out: dict[str, float | None] = {}
    for detector, signal in diag_signals.items():
        values = traces.get(f"diag.{signal}")
        out[f"{detector}.separation"] = None if values is None else _separation(values, intervals, ~in_contact)
    return out


def _separation(values: np.ndarray, intervals: list[np.ndarray], free: np.ndarray) -> float | None:
    free_values = values[free & np.isfinite(values)]
    if not intervals or free_values.size == 0:
        return None
    floor = float(np.percentile(free_values, FREE_MOTION_PERCENTILE))
    peaks = []
    for inside in intervals:
        contact = values[inside & np.isfinite(values)]
        if contact.size == 0:
            return None
        peaks.append(float(contact.max()))
    return min(peaks) / floor if floor > 0.0 else None
