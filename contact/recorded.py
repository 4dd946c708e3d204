"""What the DUT received, read back from a recorded CAN log (BLF, ASC or candump, through python-can): one sample
per SYNC with that step's E2E-checked length changes and efforts (the Tendril's tensions, the OctArm's pressures),
and which samples the node's guard withheld from events — the input contact.offline, contact.sweep and
contact.events.event_onsets need for threshold sweeps and ROC curves without a rerun."""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from buscontract.codec import codecs_for
from buscontract.e2e import E2EChecker, FrameStatus
from buscontract.sync import SyncConvention, unix_to_ns
from contact.continuum import GUARD_SAMPLES, e2e_signal_indices
from contact.robots import find_continuum_robot

DEFAULT_PHASE = 0.0005                                      # s into each step the DUT steps (a plan's dut_phase)
_UNREADABLE = (OSError, ValueError, NotImplementedError, struct.error, EOFError)


@dataclass(frozen=True)
class RecordedSamples:
    """Per SYNC step: times [s] (the SYNC's virtual time, as the node stamps its samples), length changes dL
    (N, lengths) [m] and efforts (N, efforts) [N or Pa] — both rows NaN unless both frames of the step passed their
    checks, since the node then skips the sample — and `guarded`, the steps whose events the node withholds (its
    guard of GUARD_SAMPLES samples after any frame that was not ok, and every skipped sample)."""

    times: np.ndarray
    lengths: np.ndarray
    efforts: np.ndarray
    guarded: np.ndarray
    rejected: dict[str, int]          # message -> frames that failed their check (corrupted, frozen, wrong length)
    commands: list[tuple[float, ...] | None]   # the DUT's last command that arrived in each step (it sent it after
                                               # the step before's sample), or None: what its estimator was told

    @property
    def tensions(self) -> np.ndarray:
        """The Tendril's name for its efforts."""
        return self.efforts


class LogReadError(ValueError):
    """The log cannot be read as this robot's main bus."""


@dataclass
class _Step:
    time_ns: int
    values: dict
    flagged: bool = False             # a checked frame of this step was not ok: the node's guard restarts
    command: tuple[float, ...] | None = None


def read_can_log(path: str | Path, robot: str = "tendril", phase: float = DEFAULT_PHASE) -> RecordedSamples:
    """The samples a DUT that steps `phase` seconds after each SYNC saw on this bus: a frame belongs to the first
    step it arrived in time for (by its log timestamp; frames before the first SYNC to the first step), frames
    after the last step are never seen; frames on any other channel than the first SYNC's (the `diag` channel) are
    skipped. A lost SYNC leaves no row (the node's sample for that step is invalid; either way the estimator
    bridges a one-sample gap)."""
    path = Path(path)
    continuum = find_continuum_robot(robot)
    codecs = codecs_for(robot)
    sync = SyncConvention.for_robot(robot)
    checked = continuum.sensor_messages         # every frame the node checks can raise its guard
    checkers = {codecs[name].frame_id: (name, E2EChecker(codecs[name])) for name in checked}
    for name in continuum.commands.values():                 # the DUT's own frames: decoded, not judged
        checkers.setdefault(codecs[name].frame_id, (name, E2EChecker(codecs[name])))
    widths = {name: len(checker.codec.signal_names) - len(e2e_signal_indices(checker))
              for name, checker in checkers.values()}
    commands = {codecs[name].frame_id for name in continuum.commands.values()}
    phase_ns = round(phase * 1e9)
    rejected = {name: 0 for name in checked}
    steps: list[_Step] = []
    pending: list[tuple[int, int, bytes]] = []              # (arrival ns, id, payload) not yet given to a step
    main_channel = None
    try:
        with can.LogReader(str(path)) as reader:
            for message in reader:
                if message.is_error_frame or (main_channel is not None and message.channel != main_channel):
                    continue
                frame_id = message.arbitration_id
                if frame_id == sync.sync.frame_id:
                    main_channel = message.channel
                    if steps:
                        pending = _deliver(steps[-1], pending, steps[-1].time_ns + phase_ns, checkers, widths,
                                           commands, rejected)
                    steps.append(_Step(sync.decode_sync(bytes(message.data)).time_ns, {}))
                elif frame_id in checkers:
                    pending.append((unix_to_ns(message.timestamp), frame_id, bytes(message.data)))
    except _UNREADABLE as error:
        raise LogReadError(f"{path}: cannot read as a CAN log ({type(error).__name__}: {error})") from None
    if not steps:
        raise LogReadError(f"{path}: no {robot} SYNC frame in the log")
    _deliver(steps[-1], pending, steps[-1].time_ns + phase_ns, checkers, widths, commands, rejected)
    messages = (continuum.length_message, continuum.effort_message)
    return _samples(steps, rejected, messages, (widths[messages[0]], widths[messages[1]]))


def _deliver(step: _Step, pending: list, until_ns: int, checkers: dict, widths: dict, commands: set,
             rejected: dict) -> list:
    """Check, in arrival order, the pending frames that arrived by `until_ns` into `step`; return the rest."""
    for index, (arrival_ns, frame_id, data) in enumerate(pending):
        if arrival_ns > until_ns:
            return pending[index:]
        name, checker = checkers[frame_id]
        if frame_id in commands:       # a corrupted one is not what the node commanded: the last good one stays
            if checker.check(data).usable:
                step.command = tuple(checker.codec.decode(data)[:widths[name]])
            continue
        check = checker.check(data)
        if check.status is not FrameStatus.OK:
            step.flagged = True
        if check.usable:
            step.values[name] = checker.codec.decode(data)[:widths[name]]   # the last usable frame of a step wins
        else:
            rejected[name] += 1
    return []


def _samples(steps: list[_Step], rejected: dict[str, int], messages: tuple[str, str],
             widths: tuple[int, int]) -> RecordedSamples:
    """The rows of (length message, effort message); a sample needs both, as in the node."""
    missing = tuple((np.nan,) * width for width in widths)
    lengths, efforts, guarded = [], [], []
    guard = GUARD_SAMPLES                                   # the node starts guarded (its filters settle)
    for step in steps:
        present = all(name in step.values for name in messages)
        lengths.append(step.values[messages[0]] if present else missing[0])
        efforts.append(step.values[messages[1]] if present else missing[1])
        if step.flagged:
            guard = GUARD_SAMPLES
        if present:
            guarded.append(guard > 0)
            guard = max(0, guard - 1)
        else:                                               # a skipped sample: guard restarts, its events are lost
            guarded.append(True)
            guard = GUARD_SAMPLES
    times = np.array([step.time_ns for step in steps], dtype=np.int64) * 1e-9
    return RecordedSamples(times, np.array(lengths, dtype=float), np.array(efforts, dtype=float),
                           np.array(guarded, dtype=bool), rejected, [step.command for step in steps])
