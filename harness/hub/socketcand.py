"""The socketcand protocol (rawmode) spoken to one TCP client, as linux-can/socketcand's daemon speaks it, plus the
daemon's proposed raw-mode CAN FD extension (the `rawmode-canfd` branch, socketcand issue 12) for clients that ask.

Session: the server greets ``< hi >``; the client sends ``< open NAME >`` (→ ``< ok >``, BCM mode; NAME is the
channel, one broadcast domain per name) and ``< rawmode >`` (→ ``< ok >``, raw mode) or ``< rawmode fd >`` (raw mode
with CAN FD frames). Every reply is sent only after its request arrived, so each lands in its own TCP read
(python-can's stock client compares whole reads). In raw mode the server sends every frame of the channel as
``< frame ID SECONDS.MICROS DATA >`` (ID 3 hex digits for 11-bit, 8 for 29-bit; DATA contiguous uppercase hex), FD
frames as ``< fdframe ID SECONDS.MICROS FLAGS DATA >`` (only to a client in ``rawmode fd``; FLAGS two hex digits of
Linux's canfd_frame flags, 01 = BRS, 02 = ESI) and error frames as ``< error CLASS SECONDS.MICROS >``; RTR frames are
not sent (the daemon has no form for them). In BCM and raw mode the client sends ``< send ID DLC B0 B1 … >`` (bytes
unpadded hex separated by spaces; an 8-digit ID means 29-bit), ``< sendfd ID LEN FLAGS B0 B1 … >`` (LEN decimal, one
of the FD lengths; the bytes may also be one contiguous hex token; the branch's form without FLAGS means flags 00)
and ``< echo >``.
"""
from __future__ import annotations

import binascii
import logging
import socket
import sys
import time

import can

from buscontract.socketcand_wire import take_elements
from harness.hub.endpoint import Endpoint

log = logging.getLogger("harness.hub")

RECV_SIZE = 1 << 16
MAX_ELEMENT = 512           # bytes of an unterminated element before it is discarded

FD_LENGTHS = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
CANFD_BRS, CANFD_ESI, CANFD_FDF = 0x01, 0x02, 0x04      # Linux's canfd_frame.flags

HI = b"< hi >"
OK = b"< ok >"
ECHO = b"< echo >"
UNKNOWN = b"< error unknown command >"

NO_BUS, BCM, RAW = "no_bus", "bcm", "raw"


def encode_frame(msg: can.Message, fd: bool = False) -> bytes | None:
    """A frame as the daemon sends it in raw mode, or None if this client cannot receive it (RTR; FD unless `fd`;
    more than 8 bytes in a classic frame; an FD payload of no FD length)."""
    if msg.is_error_frame:
        return b"< error %03X %.6f >" % (msg.arbitration_id & 0x1FFFFFFF, msg.timestamp)
    if msg.is_remote_frame:
        return None
    data = msg.data
    if msg.is_fd:
        if not fd or len(data) not in FD_LENGTHS:
            return None
        flags = (CANFD_BRS if msg.bitrate_switch else 0) | (CANFD_ESI if msg.error_state_indicator else 0)
        if msg.is_extended_id:
            head = b"< fdframe %08X %.6f %02X " % (msg.arbitration_id & 0x1FFFFFFF, msg.timestamp, flags)
        else:
            head = b"< fdframe %03X %.6f %02X " % (msg.arbitration_id & 0x7FF, msg.timestamp, flags)
        return head + binascii.b2a_hex(data).upper() + b" >"
    if len(data) > 8:
        return None
    if msg.is_extended_id:
        head = b"< frame %08X %.6f " % (msg.arbitration_id & 0x1FFFFFFF, msg.timestamp)
    else:
        head = b"< frame %03X %.6f " % (msg.arbitration_id & 0x7FF, msg.timestamp)
    return head + binascii.b2a_hex(data).upper() + b" >"


def parse_send(tokens: list[bytes], now: float, channel: str) -> can.Message | None:
    """The frame of a ``send`` element split into tokens (``[b"send", id, dlc, byte…]``), or None if malformed.

    As the daemon: the DLC is decimal, an 8-digit id is a 29-bit id, bytes are 1–2 hex digits each. Also accepted:
    the data as one contiguous hex token. Ids out of range (> 0x7FF for 11-bit) are refused.
    """
    if len(tokens) < 3:
        return None
    ident, dlc_token, data_tokens = tokens[1], tokens[2], tokens[3:]
    try:
        can_id = int(ident, 16)
        dlc = int(dlc_token)
    except ValueError:
        return None
    extended = len(ident) == 8
    if can_id < 0 or can_id > (0x1FFFFFFF if extended else 0x7FF) or not 0 <= dlc <= 8 or not ident.isalnum():
        return None
    if len(data_tokens) == dlc:
        hex_digits = b"".join(t.rjust(2, b"0") for t in data_tokens)
    elif len(data_tokens) == 1:
        hex_digits = data_tokens[0]
    else:
        return None
    if len(hex_digits) != 2 * dlc:
        return None
    try:
        data = bytes.fromhex(hex_digits.decode("ascii"))
    except ValueError:
        return None
    return can.Message(timestamp=now, arbitration_id=can_id, is_extended_id=extended, dlc=dlc, data=data,
                       channel=channel, is_rx=True)


def _byte_tokens(tokens: list[bytes]) -> bool:
    return all(0 < len(t) <= 2 for t in tokens)


def parse_sendfd(tokens: list[bytes], now: float, channel: str) -> can.Message | None:
    """The FD frame of a ``sendfd`` element split into tokens (``[b"sendfd", id, len, flags, byte…]``), or None.

    LEN is decimal and one of the FD lengths; FLAGS is 1–2 hex digits (01 BRS, 02 ESI, 04 FDF accepted and implied);
    the data is LEN tokens of 1–2 hex digits or one contiguous token of 2·LEN digits. The rawmode-canfd branch's own
    form, ``sendfd ID LEN B0 …`` without FLAGS, is read as flags 00 (no bit-rate switch).
    """
    if len(tokens) < 3:
        return None
    ident, len_token, rest = tokens[1], tokens[2], tokens[3:]
    try:
        can_id = int(ident, 16)
        length = int(len_token)
    except ValueError:
        return None
    extended = len(ident) == 8
    if can_id < 0 or can_id > (0x1FFFFFFF if extended else 0x7FF) or length not in FD_LENGTHS \
            or not ident.isalnum() or not len_token.isdigit():
        return None
    if len(rest) == length + 1 and _byte_tokens(rest):          # FLAGS + one token per byte
        flag_token, hex_digits = rest[0], b"".join(t.rjust(2, b"0") for t in rest[1:])
    elif len(rest) == 2 and len(rest[1]) == 2 * length and 0 < len(rest[0]) <= 2:     # FLAGS + contiguous
        flag_token, hex_digits = rest
    elif len(rest) == length and _byte_tokens(rest):            # the branch's form: no FLAGS
        flag_token, hex_digits = b"0", b"".join(t.rjust(2, b"0") for t in rest)
    else:
        return None
    try:
        flags = int(flag_token, 16)
        data = bytes.fromhex(hex_digits.decode("ascii"))
    except ValueError:
        return None
    if flags & ~(CANFD_BRS | CANFD_ESI | CANFD_FDF) or len(data) != length or not flag_token.isalnum():
        return None
    return can.Message(timestamp=now, arbitration_id=can_id, is_extended_id=extended, is_fd=True,
                       bitrate_switch=bool(flags & CANFD_BRS), error_state_indicator=bool(flags & CANFD_ESI),
                       dlc=length, data=data, channel=channel, is_rx=True)


class SocketcandEndpoint(Endpoint):
    """One TCP client. The channel name it opens is its broadcast domain; ``< rawmode fd >`` lets FD frames through.

    After ``< ok >`` to ``< rawmode >`` the client is still inside its handshake read; frames for it are held back
    for `grace` seconds (or until it sends anything, which proves its handshake is over) so that they never share a
    TCP read with that ``< ok >``.
    """

    kind = "socketcand"

    def __init__(self, sock: socket.socket, name: str, peer: str, max_buffer: int, grace: float) -> None:
        super().__init__(name, peer, max_buffer)
        self.sock = sock
        self.state = NO_BUS
        self.grace = grace
        self.fd = False
        self._in = bytearray()
        self._next_reject_log = 0.0

    def fileno(self) -> int:
        return self.sock.fileno()

    def greet(self) -> None:
        self.queue_reply(HI)

    def _write(self, data: memoryview) -> int:
        return self.sock.send(data)

    @property
    def codec_key(self):
        return (self.kind, self.fd)

    def encode(self, msg: can.Message) -> bytes | None:
        return encode_frame(msg, self.fd)

    def drop_buffers(self) -> int:
        size = super().drop_buffers() + sys.getsizeof(self._in)
        self._in = bytearray()
        return size

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass

    def read(self, now: float) -> list[can.Message] | None:
        try:
            data = self.sock.recv(RECV_SIZE)
        except (BlockingIOError, InterruptedError):
            return []
        if not data:
            return None
        self._in += data
        frames: list[can.Message] = []
        elements, overlong = take_elements(self._in, MAX_ELEMENT)
        for tokens in elements:
            self._element(tokens, frames, now)
        if overlong:
            self._reject("an element longer than %d bytes" % MAX_ELEMENT)
        return frames

    def _element(self, tokens: list[bytes], frames: list[can.Message], now: float) -> None:
        if self._held is not None and tokens[:1] != [b"rawmode"]:
            self.release()           # the client speaks again: its handshake read is over
        command = tokens[0] if tokens else b""
        if self.state == NO_BUS:
            if command == b"open" and len(tokens) == 2:
                self.domain = self.stats.bus = tokens[1].decode("ascii", "replace")
                self.state = BCM
                self.queue_reply(OK)
            elif len(tokens) >= 2 and tokens[1] in (b"B", b"C"):
                self.queue_reply(OK)     # bit timing / control mode of a bus: nothing to set on the hub
            else:
                self._reject(f"unknown command {b' '.join(tokens)!r} before open")
                self.queue_reply(UNKNOWN)
            return
        if command == b"send" or command == b"sendfd":
            msg = (parse_send if command == b"send" else parse_sendfd)(tokens, now, self.name)
            if msg is None:
                self._reject(f"malformed {command.decode()} {b' '.join(tokens)!r}")   # the daemon does not answer
            else:
                frames.append(msg)
        elif command == b"rawmode" and (len(tokens) == 1 or tokens[1:] == [b"fd"]):
            self.state = RAW
            self.fd = self.stats.fd = len(tokens) == 2
            self.queue_reply(OK)
            if not self.receiving:
                self.receiving = True
                self.hold(time.monotonic() + self.grace)
        elif command == b"bcmmode" and len(tokens) == 1:
            self.state = BCM
            self.receiving = self.fd = self.stats.fd = False
            self.release()
            self.queue_reply(OK)
        elif command == b"echo" and len(tokens) == 1:
            self.queue_reply(ECHO)
        else:
            self._reject(f"unsupported command {b' '.join(tokens)!r} in {self.state} mode")
            self.queue_reply(UNKNOWN)

    def _reject(self, what: str) -> None:
        self.stats.rejected += 1
        now = time.monotonic()
        if now >= self._next_reject_log:
            self._next_reject_log = now + 1.0
            log.warning("hub: %s sent %s (%d rejected so far)", self.name, what, self.stats.rejected)
