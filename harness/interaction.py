"""How a run's contacts went, from the plant's truth alone (DESIGN.md §3: `admittance.*`, `surface.*`): the peak
force, how much the held force oscillates, how deep the robot went into an object, and how well a surface-following
goal's force setpoint was kept (docs/decisions/scoring-and-metrics.md, D-score-15..16)."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from harness.environment import Environment, assign_slots
from harness.plant_interface import XYZ
from harness.scoring import Episode
from harness.truth import largest_site_force

HELD_AFTER = 1.0         # s after an episode's onset from which its force counts as held (the transient is over)
SETPOINT_PARAMETER = "force"   # the surface goal's normal-force setpoint [N]


def peak_force(traces: dict[str, np.ndarray]) -> float:
    """`admittance.peak_force` [N]: the largest truth force magnitude on any site over the run."""
    force = largest_site_force(traces)
    return float(force.max()) if force.size else math.nan


def _held(traces: dict[str, np.ndarray], episode: Episode) -> np.ndarray:
    time = traces["time"]
    return (time >= episode.onset + HELD_AFTER - 1e-12) & (time <= episode.end + 1e-12)


def force_oscillation(traces: dict[str, np.ndarray], episodes: Sequence[Episode]) -> float:
    """`admittance.force_oscillation` [1]: over each episode's part from onset + HELD_AFTER to its end, half the
    force magnitude's peak-to-peak over its mean; the worst episode (episodes shorter than HELD_AFTER: none)."""
    force = largest_site_force(traces)
    worst = math.nan
    for episode in episodes:
        held = force[_held(traces, episode)]
        if held.size == 0 or held.mean() <= 0:
            continue
        value = float((held.max() - held.min()) / 2.0 / held.mean())
        worst = value if math.isnan(worst) else max(worst, value)
    return worst


def normal_force_error(traces: dict[str, np.ndarray], episodes: Sequence[Episode], setpoint: float) -> float:
    """`surface.normal_force_error` [1]: the mean of |F − setpoint| / setpoint over every step from onset +
    HELD_AFTER to the end of each episode, F the truth force magnitude of the site carrying the largest force (the
    force normal to the surface and its friction: the whole contact force); NaN (null) without such a step or a
    positive setpoint."""
    if not setpoint > 0:
        return math.nan
    force = largest_site_force(traces)
    held = np.zeros(len(force), dtype=bool)
    for episode in episodes:
        held |= _held(traces, episode)
    return float(np.mean(np.abs(force[held] - setpoint)) / setpoint) if held.any() else math.nan


def penetration(traces: dict[str, np.ndarray], plan, robot, interface) -> float:
    """`admittance.penetration` [m]: the deepest any site's truth contact point went into a plan object's slot
    during the run (0 if never inside). The slots' geometry is the environment script replayed on the trace's
    own truth (every object kind, a reacting flap too, sees what it saw in the run), carried to the step end with
    the velocity the plant integrated: depth r − |p − c| for a sphere, d − n·p for a half-space."""
    time = traces["time"]
    rows = len(time)
    if rows < 2:
        return math.nan
    step = float(plan.plan.step)
    environment = Environment(plan, robot, interface)
    half_spaces, spheres = assign_slots(environment.models)
    index = {name: i for i, name in enumerate(environment.input_names)}
    inputs = [0.0] * len(environment.input_names)
    reaction = [traces[f"truth.{name}"] for name in environment.reaction_names]
    sphere_fields = [[index[f"sphere_{k}_{f}"] for f in ("cx", "cy", "cz", "radius", "vx", "vy", "vz")]
                     for k in range(1, len(spheres) + 1)]
    plane_fields = [[index[f"obstacle_{k}_{f}"] for f in ("nx", "ny", "nz", "d", "vx", "vy", "vz")]
                    for k in range(1, len(half_spaces) + 1)]
    geometry = np.zeros((rows, len(sphere_fields) + len(plane_fields), 7))
    for n in range(rows - 1):
        environment.write_inputs(float(time[n]), inputs)
        for s, fields in enumerate(sphere_fields + plane_fields):
            geometry[n + 1, s] = [inputs[i] for i in fields]
        environment.observe([column[n + 1] for column in reaction])
    geometry, deepest = geometry[1:], 0.0
    for j in range(1, interface.sites + 1):
        touching = np.asarray(traces[f"truth.site_{j}_contact"])[1:] >= 0.5
        point = np.stack([traces[f"truth.site_{j}_point_{a}"] for a in XYZ], axis=1)[1:]
        for s in range(len(sphere_fields)):
            centre = geometry[:, s, 0:3] + geometry[:, s, 4:7] * step
            radius = geometry[:, s, 3]
            depth = radius - np.linalg.norm(point - centre, axis=1)
            deepest = max(deepest, float(np.max(depth, where=touching & (radius > 0), initial=0.0)))
        for s in range(len(sphere_fields), len(sphere_fields) + len(plane_fields)):
            normal, offset = geometry[:, s, 0:3], geometry[:, s, 3]
            offset = offset + np.einsum("ij,ij->i", normal, geometry[:, s, 4:7]) * step
            depth = offset - np.einsum("ij,ij->i", normal, point)
            used = touching & (np.linalg.norm(normal, axis=1) > 0)
            deepest = max(deepest, float(np.max(depth, where=used, initial=0.0)))
    return deepest
