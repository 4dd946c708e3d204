"""Contact events from one detector's output stream: an event opens when the output exceeds the threshold, closes
when it falls below `release`·threshold (or is NaN), and no new one opens within `refractory` of the last close or
within `spacing` of the last onset."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from contact.presets import Preset, Settings


@dataclass(frozen=True)
class ContactEvent:
    """One detected contact: onset and end [s], peak output (detector unit), the impulse estimate [N·s] where the
    detector has one (the DIM: m‖Δv‖ at the peak) and the direction at the peak where it has one."""

    detector: str
    onset: float
    end: float
    peak: float
    impulse: float | None
    direction: tuple[float, float, float] | None


class EventLogic:
    """Hysteresis and refractory time over one detector's outputs; `update` returns an event when it closes.
    While an event is open, `active` is True and `onset` its start (for a node that reacts at once)."""

    def __init__(self, detector: str, threshold: float, release: float = 0.5, refractory: float = 0.2,
                 impulse_duration: float | None = None, spacing: float = 0.0):
        if not 0.0 < release <= 1.0:
            raise ValueError(f"EventLogic({detector!r}): release = {release} must be in (0, 1]")
        self.detector = detector
        self.threshold = threshold
        self.release_level = release * threshold
        self.refractory = refractory
        self.spacing = spacing          # least time from one onset to the next (a tap's ringing is not a tap)
        self.impulse_duration = impulse_duration
        self.active = False
        self.onset = 0.0
        self._peak = 0.0
        self._direction: tuple[float, float, float] | None = None
        self._last_end: float | None = None
        self._last_onset: float | None = None

    @classmethod
    def for_detector(cls, detector, preset: Preset) -> EventLogic:
        """Event logic for a contact.detectors Detector, with the preset's release and refractory settings."""
        settings = preset.settings
        return cls(detector.id, detector.threshold, settings.event_release, settings.event_refractory,
                   detector.impulse_duration, settings.event_spacing)

    def update(self, t: float, value: float, direction: tuple[float, float, float] | None = None
               ) -> ContactEvent | None:
        """One sample's output at time t [s]; returns the event that this sample closes, if any."""
        if self.active:
            if value >= self.release_level:           # False for NaN: a dropout ends the event
                if value > self._peak:
                    self._peak, self._direction = value, direction
                return None
            return self._close(t)
        if value > self.threshold and (self._last_end is None or t - self._last_end >= self.refractory) \
                and (self._last_onset is None or t - self._last_onset >= self.spacing):
            self._last_onset = t
            self.active = True
            self.onset, self._peak, self._direction = t, value, direction
        return None

    def finish(self, t: float) -> ContactEvent | None:
        """Close an open event at the end of a run."""
        return self._close(t) if self.active else None

    def _close(self, t: float) -> ContactEvent:
        self.active = False
        self._last_end = t
        impulse = None if self.impulse_duration is None else self._peak * self.impulse_duration
        return ContactEvent(self.detector, self.onset, t, self._peak, impulse, self._direction)


def event_onsets(times: Sequence[float], values: Sequence[float], threshold: float, settings: Settings,
                 detector: str = "", guarded: Sequence[bool] | None = None) -> list[float]:
    """Onset times [s] of the events the node's event logic makes of one detector's outputs at `threshold`, with the
    preset's release, refractory and spacing: a threshold sweep over offline outputs without a rerun.

    Without `guarded` every event counts, even one still open at the end (the detector's view). With it (per
    sample, e.g. contact.recorded's), only the events the node reports: one that closes on a guarded sample is
    withheld, and one still open when the run ends is never sent."""
    logic = EventLogic(detector, threshold, settings.event_release, settings.event_refractory, None,
                       settings.event_spacing)
    onsets = []
    for k, (t, value) in enumerate(zip(times, values)):
        was_active = logic.active
        event = logic.update(float(t), float(value))
        if guarded is None:
            if logic.active and not was_active:
                onsets.append(logic.onset)
        elif event is not None and not guarded[k]:
            onsets.append(event.onset)
    return onsets
