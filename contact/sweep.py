"""Threshold sweeps over a recorded run: every detector's output per sample, computed once from the run's CAN log,
and the events the node would have reported at any threshold. The presets name `recorded_events` as their offline
path; the rig loads it by that name (`harness sweep`), so nothing here knows the rig."""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from contact.continuum import DEFAULT_PRESET
from contact.events import event_onsets
from contact.offline import OFFLINE, run_offline
from contact.presets import Preset
from contact.recorded import DEFAULT_PHASE, RecordedSamples, read_can_log
from contact.robots import find_continuum_robot
from contact.sensing import DetectorBank


class RecordedOutputs:
    """One run's detector outputs as the node computed them from what it received (`values`, per SYNC step, NaN
    where a detector had no output) and the operating point (`thresholds`): `onsets(detector, threshold)` are the
    onsets of the events the node would have reported at that threshold."""

    def __init__(self, preset: Preset, samples: RecordedSamples, values: Mapping[str, np.ndarray]):
        self.preset, self.samples, self.values = preset, samples, dict(values)
        self.thresholds: dict[str, float] = dict(preset.thresholds)
        self.duration = float(samples.times[-1] - samples.times[0]) if len(samples.times) else 0.0

    def onsets(self, detector: str, threshold: float) -> list[float]:
        if detector not in self.values:
            raise ValueError(f"the preset {self.preset.name!r} runs no detector {detector!r} "
                             f"(it runs {', '.join(self.values)})")
        if not (math.isfinite(threshold) and threshold > 0.0):
            raise ValueError(f"threshold {threshold!r} for {detector!r}: must be a positive number")
        return event_onsets(self.samples.times, self.values[detector], threshold, self.preset.settings, detector,
                            self.samples.guarded)


def recorded_events(log_path: str, robot: str, preset: str | None = None, config: Mapping[str, Any] | None = None,
                    phase: float = DEFAULT_PHASE) -> RecordedOutputs:
    """The outputs of the detectors the node of this preset and config ran, from the run's CAN log. The Tendril's
    detectors have vectorised twins (contact.offline); any other continuum robot's estimator and detectors run
    sample by sample, told the commands the node sent as the node told them. Open loop: what the node did on a
    detection (backing off a tap) is in the log as it happened at the run's thresholds."""
    config = dict(config or {})
    robot = config.get("robot", robot)
    find_continuum_robot(robot)                 # a clear error for a robot with no continuum node
    bank = DetectorBank.from_preset(robot, preset or DEFAULT_PRESET, config.get("thresholds"))
    samples = read_can_log(log_path, robot, phase)
    if robot == "tendril" and all(detector in OFFLINE for detector in bank.detectors):
        values = run_offline(bank.preset, samples.times, samples.lengths, samples.efforts).values
    else:
        values = _replayed(bank, samples)
    return RecordedOutputs(bank.preset, samples, values)


def _replayed(bank: DetectorBank, samples: RecordedSamples) -> dict[str, np.ndarray]:
    """The online estimator and detectors over the recorded samples, as the node steps them."""
    size = len(samples.times)
    values = {name: np.full(size, np.nan) for name in bank.detectors}
    estimator = bank.estimator
    for k in range(size):
        command = samples.commands[k]
        if command is not None:
            estimator.commanded(list(command))
        state = estimator.update(float(samples.times[k]), *_sample(samples, k))
        for name, detector in bank.detectors.items():
            values[name][k] = detector.update(state)
    return values


def _sample(samples: RecordedSamples, k: int) -> tuple[Sequence[float] | None, Sequence[float] | None]:
    lengths, efforts = samples.lengths[k], samples.efforts[k]
    if np.isnan(lengths[0]):
        return None, None
    return tuple(float(v) for v in lengths), tuple(float(v) for v in efforts)
