"""`righub`: the python-can interface of the rig's hub — socketcand raw mode plus the hub's CAN FD extension
(``< rawmode fd >``, ``< fdframe … >``, ``< sendfd … >``; docs/hub.md), TCP_NODELAY, every wait bounded.

Registered in python-can's ``can.interface`` entry-point group, so
``can.Bus(interface="righub", channel="can0", host="127.0.0.1", port=29536, fd=True)`` works with no import.
"""
from __future__ import annotations

import binascii
import logging
import select
import socket
import threading
import time
from collections import deque

import can
from can import CanProtocol

from buscontract.busspec import DEFAULT_HUB_HOST, DEFAULT_HUB_PORT, HUB_CHANNEL
from buscontract.socketcand_wire import take_elements

log = logging.getLogger(__name__)

FD_LENGTHS = frozenset((0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64))
CANFD_BRS, CANFD_ESI = 0x01, 0x02   # Linux's canfd_frame.flags, as the extension's FLAGS field carries them
RECV_SIZE = 1 << 16
MAX_ELEMENT = 1024                  # bytes of an unterminated element before it is thrown away (an fdframe: < 200)
LOG_INTERVAL = 1.0                  # seconds between two warnings of one kind


class HubConnectError(can.CanInitializationError):
    """Nothing listens at the hub's address (or it refused the connection)."""


class HubBus(can.BusABC):
    """One client of the hub on one channel (its broadcast domain): classic frames, and FD frames with `fd=True`.

    ``HubBus(channel="can0", host="127.0.0.1", port=29536, fd=False, *, connect_timeout=5.0, send_timeout=5.0,
    receive_own_messages=False, can_filters=None)``; `bitrate` and `data_bitrate` are accepted and ignored (the
    hub is not a wire). The constructor returns once the hub has the client on its channel (it answered the
    ``< echo >`` that ends the handshake), so a frame sent by anyone after that reaches it. Connecting and the
    handshake give up after `connect_timeout` (CanInitializationError); `send` after its `timeout` or, if None,
    `send_timeout` (CanOperationError: the hub is not reading); `recv(timeout)` waits as python-can says (None:
    until a frame or the hub closes the connection, which raises CanOperationError). Frames split across TCP reads
    are reassembled silently. Safe to send from one thread while another receives.
    """

    def __init__(self, channel: str | None = HUB_CHANNEL, host: str = DEFAULT_HUB_HOST, port: int = DEFAULT_HUB_PORT,
                 fd: bool = False, bitrate: int | None = None, data_bitrate: int | None = None, *,
                 receive_own_messages: bool = False, can_filters=None, connect_timeout: float = 5.0,
                 send_timeout: float = 5.0, **kwargs) -> None:
        channel = HUB_CHANNEL if channel in (None, "") else str(channel)
        if any(c.isspace() or c in "<>" for c in channel):
            raise ValueError(f"righub: channel {channel!r} may not contain spaces, '<' or '>'")
        self.channel = channel
        self.fd = bool(fd)
        self.host, self.port = str(host), int(port)
        self.bitrate, self.data_bitrate = bitrate, data_bitrate
        self.send_timeout = float(send_timeout)
        self.malformed = 0                      # elements from the hub that could not be read (logged, counted)
        self._own = bool(receive_own_messages)
        self._can_protocol = CanProtocol.CAN_FD if self.fd else CanProtocol.CAN_20
        self.channel_info = f"righub {channel}{' (FD)' if self.fd else ''} at {self.host}:{self.port}"
        self._rx: deque[can.Message] = deque()
        self._replies: deque[list[bytes]] = deque()
        self._in = bytearray()
        self._out = bytearray()                 # the rest of an element a timed-out send had begun
        self._send_lock = threading.Lock()
        self._recv_lock = threading.Lock()
        self._eof = False
        self._joined = False                    # the handshake is over
        self._closed = False
        self._next_log = {}
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=connect_timeout)
        except OSError as error:
            raise HubConnectError(f"righub: cannot connect to the hub at {self.host}:{self.port}: "
                                  f"{error.strerror or error}") from None
        try:
            self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._sock.setblocking(False)
            self._handshake(time.monotonic() + connect_timeout)
            self._joined = True
        except BaseException:
            self._sock.close()
            raise
        super().__init__(channel=channel, can_filters=can_filters, **kwargs)

    # --- handshake ----------------------------------------------------------------------------------------------
    def _handshake(self, deadline: float) -> None:
        self._expect(b"hi", None, deadline)
        for request, reply in ((b"< open %s >" % self.channel.encode("ascii", "replace"), b"ok"),
                               (b"< rawmode fd >" if self.fd else b"< rawmode >", b"ok"),
                               (b"< echo >", b"echo")):      # the echo ends the hub's hold: we are on the channel
            self._write(request, deadline, initializing=True)
            self._expect(reply, request, deadline)

    def _expect(self, word: bytes, request: bytes | None, deadline: float) -> None:
        what = f"to {request.decode()}" if request else "as greeting"
        while not self._replies:
            left = deadline - time.monotonic()
            if left <= 0:
                raise can.CanInitializationError(f"righub: the hub at {self.host}:{self.port} sent no "
                                                 f"'< {word.decode()} >' {what} in time")
            ready, _, _ = select.select([self._sock], [], [], left)
            if ready and not self._read():
                raise can.CanInitializationError(f"righub: the hub at {self.host}:{self.port} closed the "
                                                 f"connection while we waited for '< {word.decode()} >' {what}")
        tokens = self._replies.popleft()
        if tokens != [word]:
            hint = " (it does not speak the hub's CAN FD extension)" if self.fd and request == b"< rawmode fd >" else ""
            raise can.CanInitializationError(f"righub: the hub at {self.host}:{self.port} answered "
                                             f"'< {b' '.join(tokens).decode(errors='replace')} >' {what}{hint}")

    # --- receiving ----------------------------------------------------------------------------------------------
    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        rx = self._rx
        if rx:
            return rx.popleft(), False
        with self._recv_lock:
            if rx:
                return rx.popleft(), False
            if self._eof or self._closed:
                raise can.CanOperationError(f"{self.channel_info}: the connection is closed")
            try:
                ready, _, _ = select.select([self._sock], [], [], timeout)
            except (OSError, ValueError) as error:
                raise can.CanOperationError(f"{self.channel_info}: waiting for frames failed: {error}") from None
            if ready and not self._read():
                raise can.CanOperationError(f"{self.channel_info}: the hub closed the connection")
        return (rx.popleft() if rx else None), False

    def _read(self) -> bool:
        """Read what the socket holds and parse every complete element; False if the hub closed the connection."""
        try:
            data = self._sock.recv(RECV_SIZE)
        except (BlockingIOError, InterruptedError):
            return True
        except OSError as error:
            raise can.CanOperationError(f"{self.channel_info}: reading from the hub failed: {error}") from None
        if not data:
            self._eof = True
            return False
        self._in += data
        elements, overlong = take_elements(self._in, MAX_ELEMENT)   # a split element waits, quietly
        for tokens in elements:
            self._element(tokens)
        if overlong:
            self._malformed(f"an element longer than {MAX_ELEMENT} bytes")
        return True

    def _element(self, tokens: list[bytes]) -> None:
        kind = tokens[0] if tokens else b""
        try:
            if kind == b"frame" and len(tokens) in (3, 4):
                data = binascii.a2b_hex(tokens[3]) if len(tokens) == 4 else b""
                self._rx.append(self._message(tokens[1], tokens[2], data, False, 0))
                return
            if kind == b"fdframe" and len(tokens) in (4, 5):
                data = binascii.a2b_hex(tokens[4]) if len(tokens) == 5 else b""
                if len(data) in FD_LENGTHS:
                    self._rx.append(self._message(tokens[1], tokens[2], data, True, int(tokens[3], 16)))
                    return
            elif kind == b"error" and len(tokens) == 3 and b"." in tokens[2]:
                error_class = int(tokens[1], 16)
                self._rx.append(can.Message(timestamp=float(tokens[2]), arbitration_id=error_class,
                                            is_extended_id=error_class > 0x7FF, is_error_frame=True, dlc=0,
                                            channel=self.channel, is_rx=True))
                return
            elif kind in (b"hi", b"ok", b"echo", b"error"):
                if not self._joined:
                    self._replies.append(tokens)
                elif kind == b"error":          # a reply after the handshake: something we sent was refused
                    self._warn("reply", "%s: the hub answered '< %s >'", self.channel_info,
                               b" ".join(tokens).decode(errors="replace"))
                return
        except ValueError:
            pass
        self._malformed(f"'< {b' '.join(tokens).decode(errors='replace')} >'")

    def _message(self, ident: bytes, stamp: bytes, data: bytes, fd: bool, flags: int) -> can.Message:
        return can.Message(timestamp=float(stamp), arbitration_id=int(ident, 16), is_extended_id=len(ident) == 8,
                           is_fd=fd, bitrate_switch=bool(flags & CANFD_BRS),
                           error_state_indicator=bool(flags & CANFD_ESI), dlc=len(data), data=data,
                           channel=self.channel, is_rx=True)

    def _malformed(self, what: str) -> None:
        self.malformed += 1
        self._warn("malformed", "%s: ignored %s (%d so far)", self.channel_info, what, self.malformed)

    def _warn(self, key: str, *args) -> None:
        now = time.monotonic()
        if now >= self._next_log.get(key, 0.0):
            self._next_log[key] = now + LOG_INTERVAL
            log.warning(*args)

    # --- sending ------------------------------------------------------------------------------------------------
    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        element = self._encode(msg)
        if self._closed:
            raise can.CanOperationError(f"{self.channel_info}: the bus is shut down")
        with self._send_lock:
            if not self._out:               # the usual case: the kernel takes it at once
                try:
                    n = self._sock.send(element)
                except (BlockingIOError, InterruptedError):
                    n = 0
                except OSError as error:
                    raise can.CanOperationError(f"{self.channel_info}: writing to the hub failed: {error}") from None
                if n:                       # all or part of it is on its way: the rest is committed
                    self._out += element[n:]
                    element = b""
            deadline = time.monotonic() + (self.send_timeout if timeout is None else timeout)
            if element:
                self._write(element, deadline)
            elif self._out:
                self._finish(deadline)
        if self._own:
            self._rx.append(can.Message(timestamp=time.time(), arbitration_id=msg.arbitration_id,
                                        is_extended_id=msg.is_extended_id, is_fd=msg.is_fd,
                                        bitrate_switch=msg.bitrate_switch,
                                        error_state_indicator=msg.error_state_indicator, dlc=msg.dlc,
                                        data=msg.data, channel=self.channel, is_rx=False))

    def _encode(self, msg: can.Message) -> bytes:
        if msg.is_error_frame or msg.is_remote_frame:
            raise can.CanOperationError(f"{self.channel_info}: the socketcand protocol cannot send "
                                        f"{'error' if msg.is_error_frame else 'remote'} frames")
        can_id, data = msg.arbitration_id, bytes(msg.data)
        if msg.is_extended_id:
            if not 0 <= can_id <= 0x1FFFFFFF:
                raise ValueError(f"{self.channel_info}: id 0x{can_id:X} does not fit 29 bits")
            ident = b"%08X" % can_id
        else:
            if not 0 <= can_id <= 0x7FF:
                raise ValueError(f"{self.channel_info}: id 0x{can_id:X} does not fit 11 bits")
            ident = b"%03X" % can_id
        if msg.is_fd:
            if not self.fd:
                raise can.CanOperationError(f"{self.channel_info}: an FD frame needs a bus opened with fd=True")
            if len(data) not in FD_LENGTHS:
                raise ValueError(f"{self.channel_info}: an FD payload is one of {sorted(FD_LENGTHS)} bytes, "
                                 f"got {len(data)}")
            flags = (CANFD_BRS if msg.bitrate_switch else 0) | (CANFD_ESI if msg.error_state_indicator else 0)
            return b"< sendfd %s %d %02X %s >" % (ident, len(data), flags, binascii.b2a_hex(data))
        if len(data) > 8:
            raise ValueError(f"{self.channel_info}: a classic frame carries at most 8 bytes, got {len(data)}")
        # one token per byte, as linux-can's daemon reads it (so the client also works against a real socketcand)
        return b"< send %s %d %s >" % (ident, len(data), binascii.b2a_hex(data, b" ")) if data else \
            b"< send %s 0 >" % ident

    def _write(self, element: bytes, deadline: float, initializing: bool = False) -> None:
        """Write `element` (after any rest an earlier send left) by `deadline`. If none of it went out in time it
        is taken back and CanOperationError (CanInitializationError in the handshake) raised; if part went out,
        the rest follows with the next send."""
        out = self._out
        out += element
        if not self._finish(deadline, initializing) and len(out) >= len(element):
            del out[len(out) - len(element):]
            error_type = can.CanInitializationError if initializing else can.CanOperationError
            raise error_type(f"{self.channel_info}: send timed out (the hub is not reading)")

    def _finish(self, deadline: float, initializing: bool = False) -> bool:
        """Write what `_out` holds until it is empty (True) or `deadline` passes (False)."""
        out, sock = self._out, self._sock
        while out:
            try:
                n = sock.send(out)
            except (BlockingIOError, InterruptedError):
                n = 0
            except OSError as error:
                error_type = can.CanInitializationError if initializing else can.CanOperationError
                raise error_type(f"{self.channel_info}: writing to the hub failed: {error}") from None
            if n:
                del out[:n]
                continue
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            select.select([], [sock], [], left)
        return True

    # --- the end ------------------------------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Close the connection (idempotent); a frame half written by a timed-out send gets 0.2 s to finish."""
        if self._closed:
            return
        self._closed = True
        super().shutdown()
        sock = getattr(self, "_sock", None)
        if sock is None:
            return
        try:
            if self._out and self._send_lock.acquire(timeout=0.2):
                try:
                    self._finish(time.monotonic() + 0.2)
                finally:
                    self._send_lock.release()
        except can.CanError:
            pass
        finally:
            sock.close()
