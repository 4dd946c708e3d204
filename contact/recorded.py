"""What the DUT received, read back from a recorded CAN log (BLF, ASC or candump, through python-can): one sample
per SYNC with that step's E2E-checked tendon lengths and tensions, and which samples the node's guard withheld
from events — the input contact.offline and contact.events.event_onsets need for threshold sweeps and ROC curves
without a rerun."""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from buscontract.codec import codecs_for
from buscontract.e2e import E2EChecker, FrameStatus
from buscontract.sync import SyncConvention, unix_to_ns
from contact.continuum import GUARD_SAMPLES

SAMPLE_MESSAGES = ("TendonLengths", "TendonTensions")      # a sample needs both, as in the node
CHECKED_MESSAGES = (*SAMPLE_MESSAGES, "MotorPositions")     # every frame the node checks can raise its guard
DEFAULT_PHASE = 0.0005                                      # s into each step the DUT steps (a plan's dut_phase)
_UNREADABLE = (OSError, ValueError, NotImplementedError, struct.error, EOFError)


@dataclass(frozen=True)
class RecordedSamples:
    """Per SYNC step: times [s] (the SYNC's virtual time, as the node stamps its samples), length changes dL (N, 3)
    [m] and tensions (N, 3) [N] — both rows NaN unless both frames of the step passed their checks, since the node
    then skips the sample — and `guarded`, the steps whose events the node withholds (its guard of GUARD_SAMPLES
    samples after any frame that was not ok, and every skipped sample)."""

    times: np.ndarray
    lengths: np.ndarray
    tensions: np.ndarray
    guarded: np.ndarray
    rejected: dict[str, int]          # message -> frames that failed their check (corrupted, frozen, wrong length)


class LogReadError(ValueError):
    """The log cannot be read as this robot's main bus."""


@dataclass
class _Step:
    time_ns: int
    values: dict
    flagged: bool = False             # a checked frame of this step was not ok: the node's guard restarts


def read_can_log(path: str | Path, robot: str = "tendril", phase: float = DEFAULT_PHASE) -> RecordedSamples:
    """The samples a DUT that steps `phase` seconds after each SYNC saw on this bus: a frame belongs to the first
    step it arrived in time for (by its log timestamp; frames before the first SYNC to the first step), frames
    after the last step are never seen; CAN FD frames (the `diag` channel) are skipped. A lost SYNC leaves no row
    (the node's sample for that step is invalid; either way the estimator bridges a one-sample gap)."""
    path = Path(path)
    codecs = codecs_for(robot)
    sync = SyncConvention.for_robot(robot)
    checkers = {codecs[name].frame_id: (name, E2EChecker(codecs[name])) for name in CHECKED_MESSAGES}
    phase_ns = round(phase * 1e9)
    rejected = {name: 0 for name in CHECKED_MESSAGES}
    steps: list[_Step] = []
    pending: list[tuple[int, int, bytes]] = []              # (arrival ns, id, payload) not yet given to a step
    try:
        with can.LogReader(str(path)) as reader:
            for message in reader:
                if message.is_error_frame or message.is_fd:
                    continue
                frame_id = message.arbitration_id
                if frame_id == sync.sync.frame_id:
                    if steps:
                        pending = _deliver(steps[-1], pending, steps[-1].time_ns + phase_ns, checkers, rejected)
                    steps.append(_Step(sync.decode_sync(bytes(message.data)).time_ns, {}))
                elif frame_id in checkers:
                    pending.append((unix_to_ns(message.timestamp), frame_id, bytes(message.data)))
    except _UNREADABLE as error:
        raise LogReadError(f"{path}: cannot read as a CAN log ({type(error).__name__}: {error})") from None
    if not steps:
        raise LogReadError(f"{path}: no {robot} SYNC frame in the log")
    _deliver(steps[-1], pending, steps[-1].time_ns + phase_ns, checkers, rejected)
    return _samples(steps, rejected)


def _deliver(step: _Step, pending: list, until_ns: int, checkers: dict, rejected: dict) -> list:
    """Check, in arrival order, the pending frames that arrived by `until_ns` into `step`; return the rest."""
    for index, (arrival_ns, frame_id, data) in enumerate(pending):
        if arrival_ns > until_ns:
            return pending[index:]
        name, checker = checkers[frame_id]
        check = checker.check(data)
        if check.status is not FrameStatus.OK:
            step.flagged = True
        if check.usable:
            step.values[name] = checker.codec.decode(data)[:3]     # the last usable frame of a step wins
        else:
            rejected[name] += 1
    return []


def _samples(steps: list[_Step], rejected: dict[str, int]) -> RecordedSamples:
    nan3 = (np.nan, np.nan, np.nan)
    lengths, tensions, guarded = [], [], []
    guard = GUARD_SAMPLES                                   # the node starts guarded (its filters settle)
    for step in steps:
        present = all(name in step.values for name in SAMPLE_MESSAGES)
        lengths.append(step.values["TendonLengths"] if present else nan3)
        tensions.append(step.values["TendonTensions"] if present else nan3)
        if step.flagged:
            guard = GUARD_SAMPLES
        if present:
            guarded.append(guard > 0)
            guard = max(0, guard - 1)
        else:                                               # a skipped sample: guard restarts, its events are lost
            guarded.append(True)
            guard = GUARD_SAMPLES
    times = np.array([step.time_ns for step in steps], dtype=np.int64) * 1e-9
    return RecordedSamples(times, np.array(lengths, dtype=float), np.array(tensions, dtype=float),
                           np.array(guarded, dtype=bool), rejected)
