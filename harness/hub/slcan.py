"""An SLCAN (LAWICEL) adapter emulated on a pseudo-terminal: the commands python-can's `slcan` interface sends,
the LAWICEL acknowledgements, and the frame lines in both directions.

Host → adapter, one command per line ending in CR: ``O`` open, ``L`` open listen-only, ``C`` close, ``S0``–``S8``
bit rate (10 k … 1 M), ``sxxyy`` BTR registers, ``Z0``/``Z1`` timestamps off/on, ``Mxxxxxxxx``/``mxxxxxxxx``
acceptance code/mask (accepted, not applied), ``V`` version, ``N`` serial number, ``F`` status flags, an empty
line (python-can sends one for "no data bit rate"), and frames ``tiiiLdd…``, ``TiiiiiiiiLdd…``, ``riiiL``,
``RiiiiiiiiL``. Replies: CR for OK, BEL for an error; ``z``+CR / ``Z``+CR after a transmitted 11-/29-bit frame
(LAWICEL with auto-poll, the default). As on a LAWICEL adapter, ``S``/``s``/``Z``/``M``/``m`` work only while the
channel is closed, and frames and ``F`` only while it is open. Unlike a strict LAWICEL adapter, ``C`` on a closed
channel and ``O``/``L`` on a channel already open in that mode are no-ops answered CR (python-can sends ``C``
before its first ``O`` and ``O`` twice); ``O`` on a listen-only channel (or ``L`` on an open one) answers BEL.
CAN FD lines (``d``/``D``/``b``/``B``, ``Y``) answer BEL: the adapter carries classic frames only (FD frames on its
channel are counted as unsupported). The adapter is on the hub's default channel.
Adapter → host, while open: ``tiiiLdd…``/``TiiiiiiiiLdd…``/``riiiL``/``RiiiiiiiiL`` (+ 4 hex digits of
milliseconds mod 60 000 with ``Z1``) and CR. Error frames have no SLCAN form and are not sent.
"""
from __future__ import annotations

import binascii
import logging
import os
import re
import sys
import termios
import time
import tty

import can

from harness.hub.endpoint import Endpoint

log = logging.getLogger("harness.hub")

CR = b"\r"
BELL = b"\a"
MAX_LINE = 64
VERSION_REPLY = b"V1010\r"
SERIAL_REPLY = b"NHUB0\r"
BITRATES = {b"0": 10_000, b"1": 20_000, b"2": 50_000, b"3": 100_000, b"4": 125_000, b"5": 250_000,
            b"6": 500_000, b"7": 750_000, b"8": 1_000_000}

_FRAME = {
    ord("t"): (re.compile(rb"t([0-9A-Fa-f]{3})([0-8])([0-9A-Fa-f]*)"), False, False, b"z\r"),
    ord("T"): (re.compile(rb"T([0-9A-Fa-f]{8})([0-8])([0-9A-Fa-f]*)"), True, False, b"Z\r"),
    ord("r"): (re.compile(rb"r([0-9A-Fa-f]{3})([0-8])()"), False, True, b"z\r"),
    ord("R"): (re.compile(rb"R([0-9A-Fa-f]{8})([0-8])()"), True, True, b"Z\r"),
}
_HEX8 = re.compile(rb"[0-9A-Fa-f]{8}")
_HEX4 = re.compile(rb"[0-9A-Fa-f]{4}")


def encode_frame(msg: can.Message, timestamps: bool = False) -> bytes | None:
    """A frame as an SLCAN adapter sends it, or None if SLCAN cannot carry it here (error frame, FD, > 8 bytes)."""
    if msg.is_error_frame or msg.is_fd:
        return None
    ext = msg.is_extended_id
    can_id = msg.arbitration_id & (0x1FFFFFFF if ext else 0x7FF)
    if msg.is_remote_frame:
        dlc = msg.dlc
        if not 0 <= dlc <= 8:
            return None
        line = (b"R%08X%d" if ext else b"r%03X%d") % (can_id, dlc)
    else:
        data = msg.data
        if len(data) > 8:
            return None
        line = (b"T%08X%d" if ext else b"t%03X%d") % (can_id, len(data)) + binascii.b2a_hex(data).upper()
    if timestamps:
        line += b"%04X" % (int(msg.timestamp * 1000) % 60000)
    return line + CR


class SlcanEndpoint(Endpoint):
    """The hub's SLCAN adapter on a pseudo-terminal; a client opens `path` as its serial port.

    The hub keeps the slave side open, so a client may come and go (no hang-up); ``C`` discards whatever is still
    queued for the terminal when it closes an open channel, so a new client (python-can sends ``C`` first) does not
    read frames a vanished one left behind.
    """

    kind = "slcan"

    def __init__(self, name: str, max_buffer: int) -> None:
        super().__init__(name, peer="pty", max_buffer=max_buffer)
        self._master, self._slave = os.openpty()
        try:
            tty.setraw(self._slave)
            os.set_blocking(self._master, False)
            self.path = os.ttyname(self._slave)
        except BaseException:
            self.close()
            raise
        self.stats.peer = self.path
        self.is_open = False
        self.listen_only = False
        self.bitrate = 1_000_000
        self.timestamps = False
        self._in = bytearray()
        self._next_reject_log = 0.0
        self._commands = {
            ord("O"): self._open, ord("L"): self._open, ord("C"): self._close, ord("S"): self._bitrate,
            ord("s"): self._btr, ord("Z"): self._timestamps, ord("M"): self._acceptance, ord("m"): self._acceptance,
            ord("V"): self._version, ord("N"): self._serial, ord("F"): self._flags,
        }

    def fileno(self) -> int:
        return self._master

    @property
    def codec_key(self):
        return (self.kind, self.timestamps)

    def encode(self, msg: can.Message) -> bytes | None:
        return encode_frame(msg, self.timestamps)

    def _write(self, data: memoryview) -> int:
        return os.write(self._master, data)

    def drop_buffers(self) -> int:
        size = super().drop_buffers() + sys.getsizeof(self._in)
        self._in = bytearray()
        return size

    def close(self) -> None:
        for fd in (getattr(self, "_master", -1), getattr(self, "_slave", -1)):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = -1

    def read(self, now: float) -> list[can.Message] | None:
        try:
            data = os.read(self._master, 1 << 16)
        except (BlockingIOError, InterruptedError):
            return []
        except OSError as exc:
            if exc.errno == 5:       # EIO: no slave side (cannot happen while the hub holds it open)
                return []
            raise
        buf = self._in
        buf += data
        frames: list[can.Message] = []
        pos = 0
        while True:
            end = buf.find(CR, pos)
            if end < 0:
                break
            self._line(bytes(buf[pos:end]).strip(b"\n"), frames, now)
            pos = end + 1
        if pos:
            del buf[:pos]
        if len(buf) > MAX_LINE:
            buf.clear()
            self._error(f"a line longer than {MAX_LINE} bytes")
        return frames

    # --- commands ---------------------------------------------------------------------------------------------------
    def _line(self, line: bytes, frames: list[can.Message], now: float) -> None:
        if not line:
            self.queue_reply(CR)
            return
        first = line[0]
        frame = _FRAME.get(first)
        if frame is not None:
            self._frame(line, frame, frames, now)
            return
        command = self._commands.get(first)
        if command is None:
            what = "a CAN FD command (the adapter carries classic CAN only)" if line[:1] in b"dDbBY" else "a command"
            self._error(f"{what} {line!r}")
        else:
            command(line)

    def _frame(self, line: bytes, spec, frames: list[can.Message], now: float) -> None:
        pattern, extended, remote, ack = spec
        match = pattern.fullmatch(line)
        if match is None or not self.is_open or self.listen_only:
            self._error(f"frame {line!r}" + ("" if match else " (malformed)") +
                        (" on a closed channel" if not self.is_open else "") +
                        (" in listen-only mode" if self.listen_only else ""))
            return
        ident, dlc_digit, hex_data = match.groups()
        can_id = int(ident, 16)
        dlc = dlc_digit[0] - 48
        if can_id > (0x1FFFFFFF if extended else 0x7FF) or (not remote and len(hex_data) != 2 * dlc):
            self._error(f"frame {line!r} (id out of range or data length not 2 × DLC)")
            return
        frames.append(can.Message(timestamp=now, arbitration_id=can_id, is_extended_id=extended,
                                  is_remote_frame=remote, dlc=dlc,
                                  data=None if remote else bytes.fromhex(hex_data.decode("ascii")),
                                  channel=self.name, is_rx=True))
        self.queue_reply(ack)

    def _open(self, line: bytes) -> None:
        listen_only = line == b"L"
        if len(line) != 1 or (self.is_open and self.listen_only != listen_only):
            self._error(f"{line!r} (channel open in the other mode)" if len(line) == 1 else repr(line))
            return
        self.is_open = self.receiving = True
        self.listen_only = listen_only
        self.queue_reply(CR)

    def _close(self, line: bytes) -> None:
        if len(line) != 1:
            self._error(repr(line))
            return
        if self.is_open:
            # Frames still queued for the terminal may belong to a client that vanished without closing.
            self.discard_pending()
            try:
                termios.tcflush(self._slave, termios.TCIFLUSH)   # what the terminal holds but no one read
            except termios.error:
                pass
        self.is_open = self.listen_only = self.receiving = False
        self.queue_reply(CR)

    def _bitrate(self, line: bytes) -> None:
        rate = BITRATES.get(line[1:])
        if rate is None or self.is_open:
            self._error(f"{line!r}" + (" (channel open)" if self.is_open else " (unknown bit rate)"))
            return
        self.bitrate = rate           # the hub has no bit timing; kept for the statistics only
        self.queue_reply(CR)

    def _btr(self, line: bytes) -> None:
        if self.is_open or not _HEX4.fullmatch(line[1:]):
            self._error(repr(line))
            return
        self.queue_reply(CR)

    def _timestamps(self, line: bytes) -> None:
        if self.is_open or line[1:] not in (b"0", b"1"):
            self._error(repr(line))
            return
        self.timestamps = line[1:] == b"1"
        self.queue_reply(CR)

    def _acceptance(self, line: bytes) -> None:
        if self.is_open or not _HEX8.fullmatch(line[1:]):
            self._error(repr(line))
            return
        self.queue_reply(CR)         # accepted; the hub delivers every frame (filter in the client instead)

    def _version(self, line: bytes) -> None:
        self.queue_reply(VERSION_REPLY) if len(line) == 1 else self._error(repr(line))

    def _serial(self, line: bytes) -> None:
        self.queue_reply(SERIAL_REPLY) if len(line) == 1 else self._error(repr(line))

    def _flags(self, line: bytes) -> None:
        if len(line) != 1 or not self.is_open:
            self._error(repr(line))
            return
        self.queue_reply(b"F00\r")

    def _error(self, what: str) -> None:
        self.stats.rejected += 1
        self.queue_reply(BELL)
        now = time.monotonic()
        if now >= self._next_reject_log:
            self._next_reject_log = now + 1.0
            log.info("hub: %s answered BEL to %s (%d so far)", self.name, what, self.stats.rejected)
