"""Recording every frame with its virtual timestamp (BLF by default; ASC and candump `.log` on request) and replaying
a log onto a bus at its original timing. A signal never cuts a write: each is held whole (harness.interrupts).
BLF is written by the compiled harness._blf (the bytes python-can's BLFWriter writes, ~3x faster; no fallback:
an install without it is an ImportError); ASC and candump by python-can."""
from __future__ import annotations

from pathlib import Path
from typing import Iterator

import can

from buscontract import frames
from harness import _blf
from harness.bus.vtime import virtual_ns_of
from harness.interrupts import INTERRUPTS

FORMATS = {".blf": "BLF", ".asc": "ASC", ".log": "candump"}
#: zlib level of can.blf: level 1 deflates these logs about 2x faster than the default 6 for some 16 % more bytes
BLF_COMPRESSION_LEVEL = 1
# a step that fills a BLF container deflates it at once: measured here 1.1 ms for python-can's 128 KiB container
# of a run's frames, a late step in real time; 0.16 ms for 16 KiB, whose log is 2 % larger
REALTIME_BLF_CONTAINER = 16 * 1024


class RecordingError(ValueError):
    """A log path the recorder cannot write or read (unknown suffix, missing file)."""


class Recorder(can.Listener):
    """A listener writing every frame it is given to one log file; `close()` flushes it readably. Callable (the
    lockstep network's listeners) and a python-can Listener (the hub's)."""

    def __init__(self, path: str | Path, blf_container: int | None = None):
        """`blf_container`: a BLF log's container size [bytes] (default python-can's, 128 KiB)."""
        self.path = Path(path)
        if self.path.suffix not in FORMATS:
            raise RecordingError(f"{self.path}: log format must be one of {', '.join(FORMATS)} "
                                 f"(BLF, ASC, candump), not {self.path.suffix or 'no suffix'}")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._written = 0               # frames logged through this recorder (a BLF log counts its own objects)
        INTERRUPTS.hold += 1            # the file header: a signal meanwhile waits for the first frame's write
        try:
            if self.path.suffix == ".blf":
                # python-can's listener methods, in C; deflated fast (docs/decisions/compiled-kernel.md, D-kernel-13)
                sized = {} if blf_container is None else {"max_container_size": blf_container}
                self._writer = _blf.BlfWriter(str(self.path), compression_level=BLF_COMPRESSION_LEVEL, **sized)
            else:
                self._writer = can.Logger(str(self.path))
        finally:
            INTERRUPTS.hold -= 1

    def __call__(self, message: can.Message) -> None:
        # held inline rather than by a context manager: this runs for every frame
        interrupts = INTERRUPTS
        interrupts.hold += 1
        try:
            self._writer.on_message_received(message)
        finally:
            interrupts.hold -= 1
        self._written += 1
        if interrupts.pending:
            interrupts.deliver()

    on_message_received = __call__

    @property
    def frames(self) -> int:
        """Frames in the log so far, those the compiled bus writes into a BLF log itself included."""
        writer = self._writer
        return writer.object_count if isinstance(writer, _blf.BlfWriter) else self._written

    def record_frame(self, timestamp: float, arbitration_id: int, flags: int, data: bytes, channel) -> None:
        """A received frame given as its fields (buscontract.frames flags): what `__call__` writes for the
        can.Message of it, with no message made for a BLF log."""
        if not isinstance(self._writer, _blf.BlfWriter):
            message = frames.frame_message(arbitration_id, data, flags)
            message.timestamp, message.channel = timestamp, channel
            self(message)
            return
        interrupts = INTERRUPTS
        interrupts.hold += 1
        try:
            self._writer.write(timestamp, arbitration_id, _blf_flags(flags), len(data), data, channel)
        finally:
            interrupts.hold -= 1
        if interrupts.pending:
            interrupts.deliver()

    def stop(self) -> None:
        self.close()

    def close(self) -> None:
        if self._writer is not None:
            with INTERRUPTS.held():
                self._written = self.frames
                self._writer.stop()
                self._writer = None

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_BLF_FLAG_OF = ((frames.EXTENDED, _blf.EXTENDED), (frames.REMOTE, _blf.REMOTE), (frames.FD, _blf.FD),
                (frames.BRS, _blf.BRS), (frames.ESI, _blf.ESI), (frames.ERROR, _blf.ERROR))


def _blf_flags(flags: int) -> int:
    """buscontract.frames flags as harness._blf's (a received frame: no TX)."""
    return sum(blf for frame, blf in _BLF_FLAG_OF if flags & frame)


def read_log(path: str | Path) -> Iterator[can.Message]:
    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"{path}: no such log file")
    yield from can.LogReader(str(path))


class ReplayNode:
    """Sends a recorded log's frames onto a bus when virtual time reaches each frame's original time (shifted so
    the log starts at `start_ns`); error frames are skipped (they are the wire's, not a node's)."""

    def __init__(self, path: str | Path, bus: can.BusABC, start_ns: int = 0):
        self.bus = bus
        frames = [m for m in read_log(path) if not m.is_error_frame]
        first = virtual_ns_of(frames[0].timestamp) if frames else 0
        self._schedule = [(virtual_ns_of(m.timestamp) - first + start_ns, m) for m in frames]
        self._next = 0
        self.sent = 0

    @property
    def done(self) -> bool:
        return self._next >= len(self._schedule)

    def step(self, now_ns: int) -> None:
        while self._next < len(self._schedule) and self._schedule[self._next][0] <= now_ns:
            self.bus.send(self._schedule[self._next][1])
            self._next += 1
            self.sent += 1
