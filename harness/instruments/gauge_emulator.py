"""A force gauge emulated on a pseudo-terminal: a GaugeModel behind the rig's ASCII gauge protocol
(docs/force-gauge.md), advanced and streamed only in virtual time by `update()`, its commands answered by a thread."""
from __future__ import annotations

import math
import os
import re
import select
import termios
import threading
import tty
import zlib
from typing import Callable

from harness.bus.vtime import NS_PER_S
from harness.instruments.gauge_driver import MAX_STREAM_RATE, UNITS
from harness.instruments.gauge_model import GaugeModel

MAX_LINE = 64                  # characters; a longer command is refused and discarded up to its terminator
MAX_OUTPUT = 1 << 16           # bytes queued for a client that does not read, beyond which stream lines are dropped
FIRMWARE = "1.0"
_POLL_S = 0.25                 # the server thread's select timeout, a backstop: close() and a queue wake it
_TERMINATOR = re.compile(rb"[\r\n]")


def decimals(resolution: float, newtons_per_unit: float) -> int:
    """Digits after the point that show one `resolution` (N) in a unit: 0.001 N -> 3 in N, 4 in kgf, 1 in gf."""
    return max(0, math.ceil(-math.log10(resolution / newtons_per_unit) - 1e-9))


class GaugeEmulator:
    """The gauge on a pty: open `port` as a serial port. `update()` (the rig's thread) advances the model and
    writes stream lines; a server thread answers commands with the reading as of the last `update()`."""

    def __init__(self, model: GaugeModel, baudrate: int = 115200) -> None:
        speed = None if isinstance(baudrate, bool) or not isinstance(baudrate, int) else \
            getattr(termios, f"B{baudrate}", None)
        if speed is None:
            raise ValueError(f"GaugeEmulator: baudrate = {baudrate!r} is not a standard serial speed")
        self.model = model
        self.baudrate = baudrate
        self.unit = "N"
        self.dropped = 0                                # stream lines a non-reading client never got
        self._lock = threading.Lock()                   # the model, the stream schedule, the unit and the output
        self._stream_rate: float | None = None          # Hz, None when not streaming
        self._stream_index = 0                          # k of the next stream time, round(k × 1e9 / rate) ns
        self._input = bytearray()
        self._overlong = False                          # discarding the rest of a refused line
        self._output = bytearray()
        self._handlers = self._command_table()
        self._stop = threading.Event()
        self._master = self._slave = -1
        self._wake_read, self._wake_write = os.pipe()  # close() and a stalled queue wake the server thread
        try:
            os.set_blocking(self._wake_write, False)
            self._master, self._slave = os.openpty()
            for fd in (self._master, self._slave):
                _raw(fd, speed)
            os.set_blocking(self._master, False)
            self.port = os.ttyname(self._slave)         # the slave stays open here, so clients may come and go
        except BaseException:
            self._close_fds()
            raise
        self._thread = threading.Thread(target=self._serve, name=f"gauge emulator {self.port}", daemon=True)
        self._thread.start()

    # --- the rig's side -------------------------------------------------------------------------------------------
    def update(self, t_ns: int, true_force: float) -> None:
        """Advance the gauge to virtual time `t_ns` with `true_force` (N); write a stream line if one is due.
        After close() the model still advances but nothing is written."""
        with self._lock:
            self.model.update(t_ns, true_force)
            if self._stream_rate is not None and t_ns >= self._stream_time(self._stream_index):
                # At most one line an update: a step coarser than the stream period thins the stream, never bursts.
                self._stream_index = self._first_index_after(t_ns)
                self._queue(self._format(self.model.reading), droppable=True)

    def close(self) -> None:
        """Stop the server thread and close both ends of the pty (idempotent)."""
        self._stop.set()
        self._wake()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            self._close_fds()

    def __enter__(self) -> "GaugeEmulator":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- the protocol ---------------------------------------------------------------------------------------------
    def _command_table(self) -> dict[str, Callable[[], str]]:
        table: dict[str, Callable[[], str]] = {
            "?": lambda: self._format(self.model.reading),
            "?P": lambda: self._format(self.model.peak),
            "RP": self._reset_peak,
            "Z": self._tare,
            "U?": lambda: self.unit,
            "ID?": self._identity,
            "STOP": self._stop_stream,
        }
        for unit in UNITS:
            table[unit.upper()] = lambda unit=unit: self._set_unit(unit)
        return table

    def _reset_peak(self) -> str:
        self.model.reset_peak()
        return "OK"

    def _tare(self) -> str:
        self.model.tare()
        return "OK"

    def _set_unit(self, unit: str) -> str:
        self.unit = unit
        return "OK"

    def _answer(self, line: bytes | None) -> str | None:
        """The reply to one command line (None: an overlong one), or None for an empty line."""
        if line is None:
            return f"E line too long (more than {MAX_LINE} characters)"
        # Only printable ASCII goes back in an error reply: a line noise byte must not break the reply's encoding.
        command = "".join(c if " " <= c <= "~" else "?" for c in line.decode("latin-1")).strip()
        if not command:
            return None
        words = command.upper().split()
        if words[0] == "STREAM":
            return self._start_stream(words[1:])
        handler = self._handlers.get(command.upper())
        return f"E unknown command {command!r}" if handler is None else handler()

    def _start_stream(self, arguments: list[str]) -> str:
        try:
            rate = float(arguments[0]) if len(arguments) == 1 else math.nan
        except ValueError:
            rate = math.nan
        if not 0.0 < rate <= MAX_STREAM_RATE:       # NaN fails too
            return f"E STREAM needs one rate in (0, {MAX_STREAM_RATE:g}] Hz, got {' '.join(arguments)!r}"
        self._stream_rate = rate
        # Stream times are whole periods of virtual time (from t = 0): the first is the next after the last update.
        self._stream_index = self._first_index_after(self.model.t_ns)
        return "OK"

    def _stop_stream(self) -> str:
        self._stream_rate = None
        return "OK"

    def _stream_time(self, index: int) -> int:
        return round(index * NS_PER_S / self._stream_rate)

    def _first_index_after(self, t_ns: int) -> int:
        index = int(t_ns * self._stream_rate // NS_PER_S)
        while index > 0 and self._stream_time(index - 1) > t_ns:
            index -= 1
        while self._stream_time(index) <= t_ns:
            index += 1
        return index

    def _format(self, newtons: float) -> str:
        factor = UNITS[self.unit]
        text = f"{newtons / factor:.{decimals(self.model.resolution, factor)}f}"
        if float(text) == 0.0:
            text = text.lstrip("-")                 # no "-0.000"
        return f"{text} {self.unit}"

    def _identity(self) -> str:
        serial = zlib.crc32(self.model.name.encode()) % 100_000_000
        return f"HIL-RIG FG-{self.model.range:g}N SN {serial:08d} FW {FIRMWARE}"

    # --- the pty --------------------------------------------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                reading = [self._master] if len(self._output) <= MAX_OUTPUT else []   # back-pressure on a flood
                writing = [self._master] if self._output else []
            readable, writable, _ = select.select(reading + [self._wake_read], writing, [], _POLL_S)
            if self._wake_read in readable:
                os.read(self._wake_read, 4096)
                readable.remove(self._wake_read)
            if writable:
                with self._lock:
                    self._flush()
            if readable:
                self._receive()

    def _receive(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        for line in self._lines(data):
            with self._lock:
                reply = self._answer(line)
                if reply is not None:
                    self._queue(reply, droppable=False)

    def _lines(self, data: bytes) -> list[bytes | None]:
        """The command lines `data` completes (CR, LF or CRLF end one); None stands for a refused overlong one."""
        self._input += data
        lines: list[bytes | None] = []
        while (end := _TERMINATOR.search(self._input)) is not None:
            line = bytes(self._input[:end.start()])
            del self._input[:end.end()]
            if self._overlong:
                self._overlong = False              # the tail of a line already refused
            else:
                lines.append(line if len(line) <= MAX_LINE else None)
        if len(self._input) > MAX_LINE:
            self._input.clear()
            if not self._overlong:
                self._overlong = True
                lines.append(None)
        return lines

    def _queue(self, line: str, droppable: bool) -> None:
        if self._master < 0:
            return
        if droppable and len(self._output) > MAX_OUTPUT:
            self.dropped += 1
            return
        was_empty = not self._output
        self._output += line.encode("ascii") + b"\r\n"
        self._flush()
        if was_empty and self._output:
            self._wake()                            # the server thread then waits for the terminal to drain

    def _flush(self) -> None:
        # Whole lines go out in order; what the terminal cannot take now waits for the server thread.
        if self._master < 0 or not self._output:
            return
        try:
            written = os.write(self._master, self._output)
        except (BlockingIOError, InterruptedError):
            written = 0
        del self._output[:written]

    def _wake(self) -> None:
        try:
            os.write(self._wake_write, b"!")
        except (BlockingIOError, OSError):
            pass                                    # a full pipe wakes it already; a closed one has no reader

    def _close_fds(self) -> None:
        for fd in (self._master, self._slave, self._wake_read, self._wake_write):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = self._wake_read = self._wake_write = -1


def _raw(fd: int, speed: int) -> None:
    tty.setraw(fd)
    attributes = termios.tcgetattr(fd)
    attributes[4] = attributes[5] = speed           # recorded only: a pty moves bytes at memory speed
    termios.tcsetattr(fd, termios.TCSANOW, attributes)

