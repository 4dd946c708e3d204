"""Ground truth of a run from the plant's own outputs (the rig-facing FMU interface, docs/fmu-interface.md), never
from the script and never from kinematics of the rig's own: contact episodes with their onset, end, peak force,
impulse, contact point and the direction the robot cannot feel there."""
from __future__ import annotations

import re

import numpy as np

from harness.plant_interface import XYZ, PlantInterface
from harness.scoring import CONTACT_FORCE, Episode, episodes_from_mask

_SITE_FORCE = re.compile(r"^truth\.site_(\d+)_force_x$")


def _vectors(traces: dict[str, np.ndarray], site: int, quantity: str) -> np.ndarray:
    return np.stack([traces[f"truth.site_{site}_{quantity}_{a}"] for a in XYZ], axis=1)


def truth_episodes(traces: dict[str, np.ndarray], step: float, interface: PlantInterface) -> list[Episode]:
    """Episodes of contact at any site (|force| > CONTACT_FORCE; DESIGN.md's merging). An episode's force, impulse,
    point and unobservable direction are those of the site that carries the largest force at the episode's peak."""
    time = traces["time"]
    sites = range(1, interface.sites + 1)
    forces = np.stack([np.linalg.norm(_vectors(traces, j, "force"), axis=1) for j in sites], axis=1)
    magnitude = forces.max(axis=1)
    episodes = []
    for first, last in episodes_from_mask(time, magnitude > CONTACT_FORCE, step):
        peak = first + int(np.argmax(magnitude[first:last + 1]))
        site = int(np.argmax(forces[peak])) + 1
        stop = min(last + 2, len(time))
        impulse = tuple(float(v) for v in _vectors(traces, site, "impulse")[first:stop].sum(axis=0))
        point = tuple(float(v) for v in _vectors(traces, site, "point")[peak])
        unobservable = None
        if interface.unobservable[site - 1]:
            unobservable = tuple(float(v) for v in _vectors(traces, site, "unobservable")[first])
        episodes.append(Episode(float(time[first]), float(time[last]), float(magnitude[peak]), impulse, point,
                                unobservable))
    return episodes


def largest_site_force(traces: dict[str, np.ndarray]) -> np.ndarray:
    """|force| of the site carrying the most, per row, with the sites found from the trace's own columns (the
    report is rebuilt from the trace file alone)."""
    sites = sorted(int(m[1]) for name in traces if (m := _SITE_FORCE.match(name)))
    if not sites:
        return np.zeros(len(traces["time"]))
    return np.stack([np.linalg.norm(_vectors(traces, j, "force"), axis=1) for j in sites], axis=1).max(axis=1)
