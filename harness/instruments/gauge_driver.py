"""A pyserial driver for a force gauge speaking the rig's ASCII gauge protocol (docs/force-gauge.md), and that
protocol's units of force; it works the same against a real gauge, a pseudo-terminal or any pyserial URL."""
from __future__ import annotations

import re
import time
from dataclasses import dataclass

import serial

LBF = 4.4482216152605                                   # N, exact by definition (0.45359237 kg × 9.80665 m/s²)
UNITS: dict[str, float] = {                             # reply spelling -> newtons per unit
    "N": 1.0,
    "kgf": 9.80665,
    "gf": 9.80665e-3,
    "lbf": LBF,
    "ozf": LBF / 16.0,
}
MAX_STREAM_RATE = 1000.0                                # Hz
MAX_LINE = 1024                                         # bytes without a terminator before the input is garbage
_BY_UPPER = {unit.upper(): unit for unit in UNITS}
_READING = re.compile(r"([+-]?\d+(?:\.\d*)?)\s*([A-Za-z]+)")
_ERROR = re.compile(r"E(\s|$)", re.IGNORECASE)


class GaugeError(Exception):
    """The gauge answered with an error, an unparseable line or not at all; the message names port and command."""


@dataclass(frozen=True)
class GaugeReading:
    """One reading as the gauge reported it (`value` in `unit`) and in newtons."""

    value: float
    unit: str
    newtons: float


def unit_named(unit: str) -> str:
    """The protocol's spelling of a unit named in any case (``KGF`` -> ``kgf``); ValueError if it is not one."""
    try:
        return _BY_UPPER[unit.strip().upper()]
    except (KeyError, AttributeError):
        raise ValueError(f"unit {unit!r} is not one of {', '.join(UNITS)}") from None


def parse_reading(line: str) -> GaugeReading | None:
    """A reading line (``-0.326 N``) as a GaugeReading, or None if the line is not one."""
    match = _READING.fullmatch(line.strip())
    if match is None or match[2].upper() not in _BY_UPPER:
        return None
    unit = _BY_UPPER[match[2].upper()]
    value = float(match[1])
    return GaugeReading(value, unit, value * UNITS[unit])


class ForceGauge:
    """A force gauge on a serial port (``/dev/ttyUSB0``, a pty path, ``loop://``, ``socket://host:port``…).

    Queries are refused while the gauge streams (a reply would look like a stream line); commands answered ``OK``
    are allowed then, and the stream lines read while waiting for their ``OK`` are kept for `stream_readings`.
    """

    def __init__(self, port: str, baudrate: int = 115200, timeout: float = 1.0) -> None:
        if not timeout > 0.0:
            raise ValueError(f"timeout = {timeout!r} must be positive (s)")
        self.port = port
        self.timeout = float(timeout)
        try:
            self._serial = serial.serial_for_url(port, baudrate=baudrate, timeout=self.timeout)
        except (serial.SerialException, ValueError) as error:
            raise GaugeError(f"force gauge on {port}: cannot open: {error}") from None
        self._pending = bytearray()                     # bytes read but not yet a complete line
        self._backlog: list[GaugeReading] = []          # stream lines read while waiting for a reply
        self.streaming = False
        self._discard_input()                           # what a previous client left unread

    # --- the gauge's commands -------------------------------------------------------------------------------------
    def read(self) -> GaugeReading:
        """The current reading."""
        return self._reading("?")

    def peak(self) -> GaugeReading:
        """The peak (largest magnitude, signed) since the last peak reset or zero."""
        return self._reading("?P")

    def reset_peak(self) -> None:
        """Restart the peak from the current reading."""
        self._acknowledged("RP")

    def zero(self) -> None:
        """Tare: the current force becomes zero (the peak restarts too)."""
        self._acknowledged("Z")

    def set_unit(self, unit: str) -> None:
        """Report readings in `unit` (one of UNITS, any case)."""
        self._acknowledged(unit_named(unit).upper())

    def unit(self) -> str:
        """The unit the gauge reports in."""
        reply = self.query("U?")
        try:
            return unit_named(reply)
        except ValueError:
            raise self._error("U?", f"unparseable reply {reply!r}") from None

    def identify(self) -> str:
        """The gauge's identification line (model, serial, firmware)."""
        return self.query("ID?")

    def start_stream(self, rate: float) -> None:
        """Have the gauge send a reading `rate` times a second (0 < rate <= 1000 Hz)."""
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0.0 < rate <= MAX_STREAM_RATE:
            raise ValueError(f"stream rate = {rate!r} must lie in (0, {MAX_STREAM_RATE:g}] Hz")
        self._acknowledged(f"STREAM {rate:.12g}")
        self.streaming = True

    def stop_stream(self) -> None:
        """Stop streaming (also when another client left the gauge streaming); stream lines that arrive before the
        acknowledgement stay available to `stream_readings`, anything after it is discarded."""
        self.streaming = True                           # so the wait for OK keeps stream lines, not fails on them
        try:
            self._acknowledged("STOP")
        finally:
            self.streaming = False
        self._discard_input()

    def stream_readings(self) -> list[GaugeReading]:
        """Every complete stream line available now, oldest first, without waiting."""
        self._fill(block=False)
        readings, self._backlog = self._backlog, []
        while (line := self._take_line()) is not None:
            reading = parse_reading(line)
            if reading is None:
                raise self._error("STREAM", f"unparseable stream line {line!r}")
            readings.append(reading)
        self._check_garbage("STREAM")
        return readings

    def query(self, command: str) -> str:
        """Send any command and return its one-line reply; GaugeError on an ``E …`` reply or none in time."""
        if self.streaming:
            raise self._error(command, "the gauge is streaming; call stop_stream() first")
        self._send(command)
        return self._reply(command)

    # --- plumbing -------------------------------------------------------------------------------------------------
    def _reading(self, command: str) -> GaugeReading:
        reply = self.query(command)
        reading = parse_reading(reply)
        if reading is None:
            raise self._error(command, f"unparseable reply {reply!r}")
        return reading

    def _acknowledged(self, command: str) -> None:
        self._send(command)
        while True:
            line = self._reply(command)
            if line.upper() == "OK":
                return
            reading = parse_reading(line) if self.streaming else None
            if reading is None:
                raise self._error(command, f"unexpected reply {line!r}")
            self._backlog.append(reading)

    def _send(self, command: str) -> None:
        if not self.streaming:
            self._discard_input()                       # a stray line must not pass for this command's reply
        try:
            self._serial.write(command.encode("ascii") + b"\r\n")
            self._serial.flush()
        except (serial.SerialException, OSError) as error:
            raise self._error(command, f"write failed: {error}") from None

    def _reply(self, command: str) -> str:
        deadline = time.monotonic() + self.timeout
        while (line := self._take_line()) is None:
            self._check_garbage(command)
            if time.monotonic() >= deadline:
                raise self._error(command, f"no reply within {self.timeout:g} s")
            self._fill(block=True)
        if _ERROR.match(line):
            raise self._error(command, f"gauge error: {line}")
        return line

    def _take_line(self) -> str | None:
        # CR, LF and CRLF all end a line; the empty line between a CR and its LF is skipped.
        while True:
            ends = [i for i in (self._pending.find(b"\r"), self._pending.find(b"\n")) if i >= 0]
            if not ends:
                return None
            end = min(ends)
            line = bytes(self._pending[:end])
            del self._pending[:end + 1]
            if line.strip():
                return line.decode("ascii", errors="replace").strip()

    def _check_garbage(self, command: str) -> None:
        # A wrong baud rate or another device on the port sends bytes without line ends: do not hoard them.
        if len(self._pending) > MAX_LINE:
            self._pending.clear()
            raise self._error(command, f"more than {MAX_LINE} bytes without a line end (wrong baud rate?)")

    def _fill(self, block: bool) -> None:
        try:
            waiting = self._serial.in_waiting
            if waiting or block:                        # a blocking read returns at the first byte or the timeout
                self._pending += self._serial.read(max(1, waiting))
        except (serial.SerialException, OSError) as error:
            raise GaugeError(f"force gauge on {self.port}: read failed: {error}") from None

    def _discard_input(self) -> None:
        self._pending.clear()
        try:
            self._serial.reset_input_buffer()
        except (serial.SerialException, OSError):
            pass                                        # some URL handlers cannot; nothing stale to lose then

    def _error(self, command: str, reason: str) -> GaugeError:
        shown = command if len(command) <= 40 else command[:40] + "..."
        return GaugeError(f"force gauge on {self.port}: {shown!r}: {reason}")

    def close(self) -> None:
        self._serial.close()

    def __enter__(self) -> "ForceGauge":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
