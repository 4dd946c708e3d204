"""The DUT's sensing pipeline for a continuum robot: its estimator (contact.robots), every detector of the preset
and their event logic, behind one `update` per sample — what the node needs, in the contract's terms (ns)."""
from __future__ import annotations

import math
from dataclasses import replace

from buscontract.events import ContactEvent as WireEvent
from contact.detectors import build_detectors
from contact.events import EventLogic
from contact.presets import Preset, load_preset
from contact.robots import find_continuum_robot

NAN3 = (math.nan, math.nan, math.nan)


class DetectorBank:
    """Estimator + detectors + event logic. Onsets are available at once (`onsets`), for a controller that reacts;
    events are reported when they close (`take_events`), stamped with their onset and carrying their peak."""

    def __init__(self, preset: Preset, estimator=None):
        self.preset = preset
        self.model = preset.model
        # a continuum robot's estimator by default; another robot's node brings its own (the same update/state)
        self.estimator = estimator if estimator is not None else find_continuum_robot(preset.robot).estimator(preset)
        self.detectors = build_detectors(preset)
        self.logic = {name: EventLogic.for_detector(detector, preset) for name, detector in self.detectors.items()}
        self.state = self.estimator.state
        self._pipeline = [(name, detector, self.logic[name], hasattr(detector, "direction"))
                          for name, detector in self.detectors.items()]
        self._closed: list[WireEvent] = []
        self._onsets: list[tuple[str, float]] = []

    @classmethod
    def from_preset(cls, robot: str, name: str, thresholds: dict[str, float] | None = None,
                    estimator_type=None) -> "DetectorBank":
        preset = load_preset(robot, name)
        if thresholds:
            unknown = set(thresholds) - set(preset.thresholds)
            if unknown:
                raise ValueError(f"preset {name!r} runs no detector {', '.join(sorted(unknown))} "
                                 f"(it runs {', '.join(preset.thresholds)})")
            preset = replace(preset, thresholds={**preset.thresholds, **{k: float(v) for k, v in thresholds.items()}})
        return cls(preset, None if estimator_type is None else estimator_type(preset))

    def thresholds(self) -> dict[str, float]:
        return dict(self.preset.thresholds)

    # --- per sample ------------------------------------------------------------------------------------------

    def update(self, t_ns: int, lengths, efforts, **options) -> None:
        """One sample (length changes dL [m] and the tensions [N] or pressures [Pa]; the arm's torques and motor
        angles; None where the frame was not usable); `options` go to the estimator."""
        t = t_ns * 1e-9
        state = self.estimator.update(t, lengths, efforts, **options)
        for name, detector, logic, directed in self._pipeline:
            value = detector.update(state)
            was_active = logic.active
            event = logic.update(t, value, detector.direction if directed else None)
            if logic.active and not was_active:
                self._onsets.append((name, logic.onset))
            if event is not None:
                self._closed.append(WireEvent(name, round(event.onset * 1e9), event.peak,
                                              _finite(event.direction)))

    def skip(self, t_ns: int) -> None:
        """A sample without usable lengths or tensions."""
        self.update(t_ns, None, None)

    def onsets(self) -> list[tuple[str, float]]:
        onsets, self._onsets = self._onsets, []
        return onsets

    def take_events(self) -> list[WireEvent]:
        events, self._closed = self._closed, []
        return events

    def discard_events(self) -> None:
        """Drop what the last samples produced (they followed a lost or bad frame)."""
        self._closed.clear()
        self._onsets.clear()

    # --- what the node reports -------------------------------------------------------------------------------

    @property
    def valid(self) -> bool:
        return self.state.valid

    @property
    def bends(self) -> tuple[float, ...]:
        """Every section's filtered bend (θx, θy), base to tip; NaN while the lengths are not valid."""
        bends = tuple(self.state.bends)
        return bends if self.state.valid else (math.nan,) * len(bends)

    @property
    def section_lengths(self) -> tuple[float, ...] | None:
        """Every extensible section's filtered length (None for an inextensible robot)."""
        lengths = self.state.section_lengths
        return None if lengths is None else tuple(lengths)

    def tip_position(self) -> tuple[float, float, float]:
        return self.estimator.tip_position()

    def commanded(self, values) -> None:
        """The commands the node sent after this sample (the LP's targets for the next)."""
        self.estimator.commanded(values)


    def outputs(self) -> dict[str, float]:
        return {name: detector.value for name, detector in self.detectors.items()}

    def dim_direction(self) -> tuple[float, float, float]:
        detector = self.detectors.get("dim")
        return detector.direction if detector is not None else NAN3


def _finite(direction) -> tuple[float, float, float]:
    if direction is None or any(not math.isfinite(c) for c in direction):
        return (0.0, 0.0, 0.0)
    return tuple(direction)  # type: ignore[return-value]
