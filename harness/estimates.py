"""Scoring the DUT's estimate reports against the plant's truth (DESIGN.md §3: `force.*`, `contact.location_error`,
`stiffness.*`): each report is compared with the truth at the step that sent it, and a run's error is the median
over its reports (docs/decisions/scoring-and-metrics.md, D-score-12..14). Pure functions of the reports, the trace
columns, the truth episodes and the plan's objects."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from buscontract.events import ForceReport, LocationReport, StiffnessReport
from harness.obstacles.base import ObstacleModel
from harness.plant_interface import XYZ
from harness.scoring import CONTACT_FORCE, Episode

NS_PER_S = 1e9
SETTLING = 0.05          # s after an episode's onset in which a force estimate is still settling: not scored
#: N/m: an object at least this stiff is "dangerous". Paper 2's boundary between rubber sponge (1326 N/m, safe) and
#: rubber (7224 N/m, dangerous): their geometric mean, √(1326 · 7224) ≈ 3.1e3 (MODELS.md §4c).
DANGEROUS_STIFFNESS = 3.1e3


def _median(values: list[float]) -> float:
    return float(np.median(values)) if values else math.nan


def _row(time_ns: int, step: float, rows: int) -> int | None:
    """The trace row of the step a report was sent in (its SYNC time), None outside the trace."""
    row = round(time_ns / NS_PER_S / step)
    return row if 0 <= row < rows else None


def _open_episode(t: float, episodes: Sequence[Episode], after_onset: float) -> bool:
    return any(e.onset + after_onset - 1e-12 <= t <= e.end + 1e-12 for e in episodes)


class SiteTruth:
    """Per-site truth columns of a run (force, point, contact, the unobservable axis where the site has one), and
    the site a report's link names: its index in the robot description's `sites`."""

    def __init__(self, traces: dict[str, np.ndarray], sites: Sequence[str]):
        self.sites = tuple(sites)
        self.rows = len(traces["time"])

        def vectors(j: int, quantity: str) -> np.ndarray:
            return np.stack([traces[f"truth.site_{j}_{quantity}_{a}"] for a in XYZ], axis=1)

        indices = range(1, len(self.sites) + 1)
        self.force = [vectors(j, "force") for j in indices]
        self.point = [vectors(j, "point") for j in indices]
        self.contact = [np.asarray(traces[f"truth.site_{j}_contact"]) for j in indices]
        self.axis = [vectors(j, "unobservable") if f"truth.site_{j}_unobservable_x" in traces else None
                     for j in indices]
        self.magnitude = np.stack([np.linalg.norm(f, axis=1) for f in self.force], axis=1)

    def in_contact(self, row: int) -> bool:
        return bool(self.magnitude[row].max() > CONTACT_FORCE)

    def named(self, link: str | None) -> int | None:
        """0-based site of a report's link (a value-table name), None for "none" or a name the robot lacks."""
        return self.sites.index(link) if link in self.sites else None

    def strongest(self, row: int) -> int:
        return int(np.argmax(self.magnitude[row]))


def _project_out(vector: np.ndarray, axis: np.ndarray | None) -> np.ndarray:
    if axis is None:
        return vector
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        return vector
    unit = axis / norm
    return vector - float(vector @ unit) * unit


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    cosine = float(a @ b) / (float(np.linalg.norm(a)) * float(np.linalg.norm(b)))
    return math.acos(max(-1.0, min(1.0, cosine)))


def force_errors(reports: Sequence[ForceReport], truth: SiteTruth, episodes: Sequence[Episode],
                 step: float) -> dict[str, float]:
    """`force.error` [N], `force.relative_error` [1], `force.direction_error` [rad] (medians over the scored
    reports) and `force.reports` [1] (how many were scored). A report is scored when it was sent in
    [onset + SETTLING, end] of a truth episode, at a step where some site carries more than CONTACT_FORCE, and its
    vector is available. It is compared with the truth force on the site its link names at that step (no site
    named: the site carrying the largest force); with ForceUnobservable = 1 and a site that has an unobservable
    axis, both vectors are first projected onto the plane normal to that axis. relative = error / |truth| (inf
    when the named site carries nothing); direction only where both vectors are non-zero."""
    errors, relative, directions = [], [], []
    for report in reports:
        row = _row(report.time_ns, step, truth.rows)
        estimate = np.array(report.force, dtype=float)
        if row is None or not np.all(np.isfinite(estimate)) or not truth.in_contact(row) \
                or not _open_episode(report.time_ns / NS_PER_S, episodes, SETTLING):
            continue
        site = truth.named(report.link)
        site = truth.strongest(row) if site is None else site
        actual = truth.force[site][row]
        if report.unobservable and truth.axis[site] is not None:
            axis = truth.axis[site][row]
            actual, estimate = _project_out(actual, axis), _project_out(estimate, axis)
        error = float(np.linalg.norm(estimate - actual))
        size = float(np.linalg.norm(actual))
        errors.append(error)
        relative.append(error / size if size > 0 else math.inf)
        if size > 0 and float(np.linalg.norm(estimate)) > 0:
            directions.append(_angle(estimate, actual))
    return {"force.error": _median(errors), "force.relative_error": _median(relative),
            "force.direction_error": _median(directions), "force.reports": float(len(errors))}


def location_errors(reports: Sequence[LocationReport], truth: SiteTruth, episodes: Sequence[Episode],
                    step: float) -> dict[str, float]:
    """`contact.location_error` [m]: the median distance of the valid ContactLocation reports sent in [onset, end]
    of a truth episode, at a step where some site carries more than CONTACT_FORCE, to the truth contact point of
    the site their link names (when that site is not in contact then, or none is named: of the site carrying the
    largest force); `contact.location_reports` [1] how many were scored."""
    distances = []
    for report in reports:
        row = _row(report.time_ns, step, truth.rows)
        point = np.array(report.point, dtype=float)
        if not report.valid or row is None or not np.all(np.isfinite(point)) or not truth.in_contact(row) \
                or not _open_episode(report.time_ns / NS_PER_S, episodes, 0.0):
            continue
        site = truth.named(report.link)
        if site is None or truth.contact[site][row] < 0.5:
            site = truth.strongest(row)
        distances.append(float(np.linalg.norm(point - truth.point[site][row])))
    return {"contact.location_error": _median(distances), "contact.location_reports": float(len(distances))}


def dangerous(stiffness: float) -> bool:
    """The truth class of an object (DANGEROUS_STIFFNESS)."""
    return stiffness >= DANGEROUS_STIFFNESS


def touched_objects(traces: dict[str, np.ndarray], half_spaces: Sequence[ObstacleModel],
                    spheres: Sequence[ObstacleModel]) -> tuple[list[ObstacleModel], np.ndarray, np.ndarray]:
    """Per row, the plan object whose slot carries the largest normal force (its index into the returned owners,
    -1 where no slot carries more than CONTACT_FORCE), from the slots' `<slot>_<k>_force` truth."""
    owners = list(half_spaces) + list(spheres)
    columns = [traces[f"truth.obstacle_{k}_force"] for k in range(1, len(half_spaces) + 1)]
    columns += [traces[f"truth.sphere_{k}_force"] for k in range(1, len(spheres) + 1)]
    rows = len(traces["time"])
    if not columns:
        return owners, np.full(rows, -1), np.zeros(rows)
    forces = np.stack(columns, axis=1)
    strongest = np.argmax(forces, axis=1)
    largest = forces[np.arange(rows), strongest]
    return owners, np.where(largest > CONTACT_FORCE, strongest, -1), largest


def stiffness_scores(reports: Sequence[StiffnessReport], traces: dict[str, np.ndarray], step: float,
                     half_spaces: Sequence[ObstacleModel], spheres: Sequence[ObstacleModel]) -> dict[str, float]:
    """`stiffness.relative_error` [1]: the median of |k_o − k| / k over the reports with a k_o, k the `stiffness`
    of the plan object the robot touched at the report's step (the one whose slot carries the largest force then,
    or if none does, the last one that did before it); `stiffness.class_correct` [1]: the fraction of reports
    whose StiffnessDangerous is the truth class (dangerous iff k ≥ DANGEROUS_STIFFNESS); a report without k_o (not
    available: "rigid") is correct iff the object is dangerous, whatever its flag, and has no relative error;
    `stiffness.reports` [1] how many were scored (reports before any object was touched are not)."""
    owners, touching, _ = touched_objects(traces, half_spaces, spheres)
    touched_rows = np.flatnonzero(touching >= 0)
    relative, correct = [], []
    for report in reports:
        row = min(max(round(report.time_ns / NS_PER_S / step), 0), len(touching) - 1)
        before = touched_rows[touched_rows <= row]
        if before.size == 0:
            continue
        stiffness = float(owners[touching[before[-1]]].stiffness)
        if math.isfinite(report.object_stiffness):
            if stiffness > 0:
                relative.append(abs(report.object_stiffness - stiffness) / stiffness)
            correct.append(report.dangerous == dangerous(stiffness))
        else:
            correct.append(dangerous(stiffness))
    return {"stiffness.relative_error": _median(relative),
            "stiffness.class_correct": float(np.mean(correct)) if correct else math.nan,
            "stiffness.reports": float(len(correct))}
