"""What the DUT received, read back from a recorded CAN log (BLF, ASC or candump, through python-can): one sample
per SYNC with that step's E2E-checked tendon lengths and tensions, the input contact.offline needs for threshold
sweeps and ROC curves without a rerun. The DUT's rules apply: a frame that fails its check leaves NaN."""
from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from buscontract.codec import codecs_for
from buscontract.e2e import E2EChecker
from buscontract.sync import SyncConvention

SENSOR_MESSAGES = ("TendonLengths", "TendonTensions")


@dataclass(frozen=True)
class RecordedSamples:
    """Per SYNC step: times [s] (the SYNC's virtual time, as the node stamps its samples), length changes dL (N, 3)
    [m] and tensions (N, 3) [N], NaN where the step's frame was missing or failed its check."""

    times: np.ndarray
    lengths: np.ndarray
    tensions: np.ndarray
    rejected: dict[str, int]          # message -> frames that failed their check (corrupted, frozen, wrong length)


_UNREADABLE = (OSError, ValueError, NotImplementedError, struct.error, EOFError)


class LogReadError(ValueError):
    """The log cannot be read as this robot's main bus."""


def read_can_log(path: str | Path, robot: str = "tendril") -> RecordedSamples:
    """The samples a DUT on this bus saw. Frames between one SYNC and the next belong to the first one's step (the
    rig's plant answers each SYNC with its sensor frames); CAN FD frames (the `diag` channel) are skipped."""
    path = Path(path)
    codecs = codecs_for(robot)
    sync = SyncConvention.for_robot(robot)
    readers = {codecs[name].frame_id: (name, E2EChecker(codecs[name])) for name in SENSOR_MESSAGES}
    steps: list[int] = []
    values: dict[str, list] = {name: [] for name in SENSOR_MESSAGES}
    rejected = {name: 0 for name in SENSOR_MESSAGES}
    try:
        with can.LogReader(str(path)) as reader:
            for message in reader:
                if message.is_error_frame or message.is_fd:
                    continue
                frame_id, data = message.arbitration_id, bytes(message.data)
                if frame_id == sync.sync.frame_id:
                    steps.append(sync.decode_sync(data).time_ns)
                    for column in values.values():
                        column.append(None)
                elif frame_id in readers and steps:
                    name, checker = readers[frame_id]
                    if checker.check(data).usable:
                        values[name][-1] = checker.codec.decode(data)[:3]
                    else:
                        rejected[name] += 1
    except _UNREADABLE as error:
        raise LogReadError(f"{path}: cannot read as a CAN log ({type(error).__name__}: {error})") from None
    if not steps:
        raise LogReadError(f"{path}: no {robot} SYNC frame in the log")
    times = np.array(steps, dtype=np.int64) * 1e-9
    return RecordedSamples(times, _column(values["TendonLengths"]), _column(values["TendonTensions"]), rejected)


def _column(rows: list) -> np.ndarray:
    nan3 = (np.nan, np.nan, np.nan)
    return np.array([nan3 if row is None else row for row in rows], dtype=float)
