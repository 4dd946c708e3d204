"""Contact locations from the forearm's tactile skin (paper 2, the Kinotex skin): one watershed region of the taxel
image per contact, each located by its intensity-weighted centroid (eq. 7) in the forearm frame (DH frame 4)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from itertools import groupby

Vector = tuple[float, float, float]


@dataclass(frozen=True)
class SkinGeometry:
    """The taxel grid [m]: `columns` around the forearm, `pitch_around` apart in arc and centred on arc 0; `rows` along
    it, `pitch_along` apart, the first `first_along` from the elbow; on a link of radius `link_radius` (h). Taxel n
    (1-based) is at index n − 1 = rows·column + row. The skin does not wrap: its first and last columns never
    touch."""

    columns: int = 6
    rows: int = 10
    pitch_around: float = 0.0215
    pitch_along: float = 0.022
    first_along: float = 0.05
    link_radius: float = 0.03

    def __post_init__(self) -> None:
        if self.columns < 1 or self.rows < 1:
            raise ValueError(f"SkinGeometry: a {self.columns} × {self.rows} grid has no taxels")
        if not min(self.pitch_around, self.pitch_along, self.link_radius) > 0.0:
            raise ValueError("SkinGeometry: pitches and link radius must be positive")
        if self.columns * self.pitch_around > 2.0 * math.pi * self.link_radius:
            raise ValueError("SkinGeometry: the columns overlap around the link (the skin does not wrap)")

    @property
    def taxel_count(self) -> int:
        return self.columns * self.rows

    def point(self, arc: float, along: float) -> Vector:
        """The surface point at `arc` around and `along` the forearm, in its frame: (h cos ψ, −y, h sin ψ)."""
        angle = arc / self.link_radius
        return (self.link_radius * math.cos(angle), -along, self.link_radius * math.sin(angle))

    def normal(self, arc: float) -> Vector:
        """The outward surface normal at `arc` around the forearm: (cos ψ, 0, sin ψ)."""
        angle = arc / self.link_radius
        return (math.cos(angle), 0.0, math.sin(angle))

    @cached_property
    def positions(self) -> tuple[tuple[float, float], ...]:
        """(arc, along) [m] of each taxel, by index."""
        middle = (self.columns - 1) / 2
        return tuple(((column - middle) * self.pitch_around, self.first_along + self.pitch_along * row)
                     for column in range(self.columns) for row in range(self.rows))

    @cached_property
    def neighbours(self) -> tuple[tuple[int, ...], ...]:
        """The indices of each taxel's 3 × 3 neighbours, itself excluded (none across the skin's edges)."""
        return tuple(tuple(self.rows * around + along
                           for around in range(max(column - 1, 0), min(column + 2, self.columns))
                           for along in range(max(row - 1, 0), min(row + 2, self.rows))
                           if (around, along) != (column, row))
                     for column in range(self.columns) for row in range(self.rows))


@dataclass(frozen=True)
class TactileContact:
    """One contact on the skin: its centroid (eq. 7) as `arc` and `along` [m] and as `angle` ψ = arc/h [rad] around
    the forearm's axis, its total `force` and `peak` taxel [N], its `taxels` (1-based, ascending), and the centroid's
    surface `point` [m] and outward `normal` in the forearm frame."""

    arc: float
    along: float
    angle: float
    force: float
    peak: float
    taxels: tuple[int, ...]
    point: Vector
    normal: Vector


def find_contacts(readings: Sequence[float], geometry: SkinGeometry = SkinGeometry(), floor: float = 0.1
                  ) -> tuple[TactileContact, ...]:
    """The contacts in one skin frame (each taxel's force [N], index n − 1 for taxel n), largest total force first
    (equal forces by their taxel numbers).

    Paper 2's watershed, for any number of simultaneous contacts. Taxels at or below `floor` [N] (the noise floor)
    are never part of a contact. The seeds are the regional maxima above the floor: a taxel, or a plateau of equal
    taxels that touch (one seed), that no 3 × 3 neighbour exceeds; a flat shoulder on a flank touches a greater
    taxel, so it is no contact of its own. Every other taxel above the floor, taken in order of decreasing
    intensity, joins the region of the neighbouring member of greatest intensity not below its own (water runs
    downhill from the maximum). Ties go to the region whose seed is higher, then to the neighbour
    with the lower taxel index; a level's taxels join in rounds, each judged on the regions as they stood before the
    round, so a plateau fills from its rim inward. Apart from that last index tie, the result does not depend on
    the order the taxels are numbered in. Raises ValueError for a frame of the wrong length or with a NaN (or
    infinite) reading."""
    if not floor >= 0.0:
        raise ValueError(f"find_contacts: floor = {floor} N must be a non-negative force")
    intensities = _checked_intensities(readings, geometry)
    regions = _watershed(intensities, geometry.neighbours, floor)
    contacts = (_located(members, intensities, geometry) for members in regions)
    return tuple(sorted(contacts, key=lambda contact: (-contact.force, contact.taxels)))


def _checked_intensities(readings: Sequence[float], geometry: SkinGeometry) -> list[float]:
    if len(readings) != geometry.taxel_count:
        raise ValueError(f"find_contacts: {len(readings)} readings, but the {geometry.columns} × {geometry.rows} "
                         f"skin has {geometry.taxel_count} taxels")
    intensities = [float(value) for value in readings]
    for number, value in enumerate(intensities, 1):
        if not math.isfinite(value):
            raise ValueError(f"find_contacts: taxel {number} reads {value} (NaN or infinite: a lost skin frame)")
    return intensities


def _watershed(intensities: list[float], neighbours: tuple[tuple[int, ...], ...], floor: float
               ) -> list[list[int]]:
    """Each region's taxel indices (ascending), by region number: the seeds in order of decreasing peak."""
    wet = sorted((k for k, value in enumerate(intensities) if value > floor),
                 key=lambda k: (-intensities[k], k))
    region_of: dict[int, int] = {}
    seed_peaks = _label_seeds(wet, intensities, neighbours, region_of)
    for _, level in groupby(wet, key=intensities.__getitem__):
        _flood_level([k for k in level if k not in region_of], intensities, neighbours, region_of, seed_peaks)
    regions: list[list[int]] = [[] for _ in seed_peaks]
    for k in sorted(region_of):
        regions[region_of[k]].append(k)
    return regions


def _label_seeds(wet: list[int], intensities: list[float], neighbours: tuple[tuple[int, ...], ...],
                 region_of: dict[int, int]) -> list[float]:
    """Numbers the regional maxima among the `wet` taxels (sorted highest first) into `region_of`; returns each
    region's seed intensity, by region number."""
    seed_peaks: list[float] = []
    examined: set[int] = set()
    for start in wet:
        if start in examined:
            continue
        plateau = _plateau(start, intensities, neighbours)
        examined.update(plateau)
        level = intensities[start]
        if all(intensities[j] <= level for k in plateau for j in neighbours[k]):
            region_of.update((k, len(seed_peaks)) for k in plateau)
            seed_peaks.append(level)
    return seed_peaks


def _plateau(start: int, intensities: list[float], neighbours: tuple[tuple[int, ...], ...]) -> list[int]:
    """The taxels of `start`'s intensity connected to it through taxels of that same intensity."""
    level = intensities[start]
    plateau, frontier, seen = [start], [start], {start}
    while frontier:
        for j in neighbours[frontier.pop()]:
            if j not in seen and intensities[j] == level:
                seen.add(j)
                plateau.append(j)
                frontier.append(j)
    return plateau


def _flood_level(pending: list[int], intensities: list[float], neighbours: tuple[tuple[int, ...], ...],
                 region_of: dict[int, int], seed_peaks: list[float]) -> None:
    """Lets one intensity level's unlabelled taxels join their regions, in rounds judged on the labels as they
    stood before each round, so the outcome does not depend on the order the taxels are visited in."""
    while pending:
        joins = {}
        for k in pending:
            region = _downhill_region(k, intensities, neighbours, region_of, seed_peaks)
            if region is not None:
                joins[k] = region
        if not joins:
            break       # cannot happen (every such taxel's plateau touches a higher, labelled one): never spin
        region_of.update(joins)
        pending = [k for k in pending if k not in joins]


def _downhill_region(k: int, intensities: list[float], neighbours: tuple[tuple[int, ...], ...],
                     region_of: dict[int, int], seed_peaks: list[float]) -> int | None:
    """The region taxel k joins: that of its labelled neighbour of greatest intensity not below k's own, ties to the
    higher seed and then the lower taxel index; None while no labelled neighbour qualifies."""
    own = intensities[k]
    best_key, best_region = None, None
    for j in neighbours[k]:
        region = region_of.get(j)
        if region is not None and intensities[j] >= own:
            key = (-intensities[j], -seed_peaks[region], j)
            if best_key is None or key < best_key:
                best_key, best_region = key, region
    return best_region


def _located(members: list[int], intensities: list[float], geometry: SkinGeometry) -> TactileContact:
    """A region's contact: the eq. 7 centroid, its force and peak, and where that is on the forearm."""
    positions = geometry.positions
    force = sum(intensities[k] for k in members)
    arc = sum(intensities[k] * positions[k][0] for k in members) / force
    along = sum(intensities[k] * positions[k][1] for k in members) / force
    return TactileContact(arc=arc, along=along, angle=arc / geometry.link_radius, force=force,
                          peak=max(intensities[k] for k in members), taxels=tuple(k + 1 for k in members),
                          point=geometry.point(arc, along), normal=geometry.normal(arc))
