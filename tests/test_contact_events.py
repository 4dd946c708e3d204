"""contact.events: one contact, one event — threshold onset, hysteresis release, refractory time, peak, impulse."""
from __future__ import annotations

import math

import pytest

from contact.detectors import DETECTORS
from contact.events import EventLogic
from contact.presets import load_preset

TS = 1e-3


def feed(logic, values, directions=None, start=0.0):
    events = []
    for k, value in enumerate(values):
        direction = None if directions is None else directions[k]
        event = logic.update(start + k * TS, value, direction)
        if event:
            events.append(event)
    return events


def test_one_tap_with_ringing_is_one_event():
    logic = EventLogic("dim", threshold=0.3, release=0.5, refractory=0.2, impulse_duration=0.01)
    tap = [0.0, 0.2, 0.35, 0.6, 0.25, 0.4, 0.31, 0.16, 0.1, 0.0]     # dips to 0.25 stay above the 0.15 release
    ringing = [0.0] * 20 + [0.32, 0.1] * 5 + [0.0] * 100               # re-crossings within the refractory time
    events = feed(logic, tap + ringing, [(0.0, 1.0, 0.0)] * 3 + [(1.0, 0.0, 0.0)] + [(0.0, 0.0, 1.0)] * 136)
    assert len(events) == 1
    event = events[0]
    assert event.onset == pytest.approx(2 * TS) and event.end == pytest.approx(8 * TS)
    assert event.peak == 0.6 and event.direction == (1.0, 0.0, 0.0)
    assert event.impulse == pytest.approx(0.6 * 0.01)


def test_a_second_tap_after_the_refractory_time_is_a_second_event():
    logic = EventLogic("lw", threshold=0.1, release=0.5, refractory=0.2)
    pulse = [0.0, 0.2, 0.0]
    events = feed(logic, pulse + [0.0] * 100 + pulse + [0.0] * 200 + pulse + [0.0])
    assert [round(e.onset, 6) for e in events] == [0.001, 0.307]
    assert all(e.impulse is None and e.direction is None for e in events)


def test_nan_and_threshold_equality_never_open_an_event_and_nan_closes_one():
    logic = EventLogic("mo", threshold=0.1)
    assert feed(logic, [math.nan, 0.1, math.nan, 0.1]) == [] and not logic.active
    events = feed(logic, [0.2, 0.3, math.nan, 0.3], start=1.0)
    assert len(events) == 1 and events[0].end == pytest.approx(1.002) and not logic.active


def test_finish_closes_an_open_event_and_for_detector_uses_the_preset():
    preset = load_preset("tendril", "tuned-moving")
    dim = DETECTORS["tendril"]["dim"](preset)
    logic = EventLogic.for_detector(dim, preset)
    assert (logic.threshold, logic.refractory, logic.impulse_duration) == (
        preset.threshold("dim"), preset.settings.event_refractory, preset.settings.dim_window * 1e-3)
    assert logic.release_level == pytest.approx(preset.settings.event_release * preset.threshold("dim"))
    feed(logic, [0.5, 0.5])
    event = logic.finish(0.5)
    assert event.onset == 0.0 and event.end == 0.5 and event.peak == 0.5 and logic.finish(0.6) is None
    with pytest.raises(ValueError, match="release"):
        EventLogic("dim", 0.3, release=1.5)


def test_spacing_keeps_ringing_after_an_onset_from_making_new_events():
    """With `spacing`, a second onset within that time of the first is no event, however the output rings."""
    from contact.events import EventLogic

    logic = EventLogic("dim", 1.0, release=0.5, refractory=0.0, spacing=2.0)
    events = []
    for k in range(4000):                       # 1 ms samples: a tap at 0 s ringing down, another tap at 2.5 s
        t = k * 1e-3
        ringing = 1.5 * abs(math.sin(2 * math.pi * 3.7 * t)) * math.exp(-t / 2.0) if t < 2.5 else \
            1.5 * abs(math.sin(2 * math.pi * 3.7 * (t - 2.5)))
        event = logic.update(t, ringing)
        if event is not None:
            events.append(event.onset)
    assert events[0] == 0.001 or events[0] < 0.1
    assert all(onset < 0.1 or onset >= 2.0 for onset in events)
    assert any(abs(onset - 2.5) < 0.1 for onset in events)
    no_spacing = EventLogic("dim", 1.0, release=0.5, refractory=0.0)
    onsets = [t for t in (k * 1e-3 for k in range(2400))
              if no_spacing.update(t, 1.5 * abs(math.sin(2 * math.pi * 3.7 * t)) * math.exp(-t / 2.0))]
    assert len(onsets) > 3                      # without it, every ringing half-period is an event
