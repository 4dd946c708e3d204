"""One client of the hub, protocol aside: its bounded send buffer, the drop policy for a client that stops reading,
an optional hold on outgoing frames, and its statistics."""
from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field
from typing import Hashable

import can

log = logging.getLogger("harness.hub")

#: Default bound on the bytes waiting for one client in the hub (≈ 90 000 socketcand frames); beyond it, frames for
#: that client are dropped, counted and logged.
DEFAULT_MAX_BUFFER = 4 << 20
DROP_LOG_INTERVAL = 1.0      # seconds between two drop warnings for one client


@dataclass
class EndpointStats:
    """What one client did; `received` counts frames it put on the bus, `forwarded` the frames queued to it."""

    name: str
    kind: str
    peer: str
    bus: str | None = None          # the channel (broadcast domain) it is on: the name a socketcand client opened
    fd: bool = False                # whether it receives CAN FD frames (a socketcand client that sent < rawmode fd >)
    connected: bool = True
    received: int = 0               # frames from this client into the domain (before the frame filter)
    forwarded: int = 0              # frames queued to this client
    dropped: int = 0                # frames for this client dropped because its buffer was full
    unsupported: int = 0            # frames its protocol cannot carry (RTR on socketcand, error frames on SLCAN, FD)
    rejected: int = 0               # malformed or refused commands and frames from this client
    since: float = field(default_factory=time.time)
    reason: str | None = None       # why it left


class Endpoint:
    """Base of the protocol endpoints. Subclasses implement `fileno`, `read`, `encode`, `_write` and `close`.

    Bytes for the client go into one buffer; `flush` writes what the OS takes without blocking. Frames (not
    replies) may be held back (`hold`) until the client is ready for them; held frames count against the bound.
    """

    kind = "endpoint"

    def __init__(self, name: str, peer: str, max_buffer: int) -> None:
        self.name = name
        self.stats = EndpointStats(name=name, kind=self.kind, peer=peer)
        self.max_buffer = max_buffer
        self.receiving = False          # whether broadcast frames are delivered to it now
        self.domain: str | None = None  # the channel whose frames it sends and receives (None: not joined yet)
        self.want_write = False         # registered for write readiness (owned by the hub)
        self.hold_until = 0.0           # time.monotonic() at which held frames are released
        self._out = bytearray()
        self._off = 0                   # bytes of _out already written
        self._held: bytearray | None = None
        self._next_drop_log = 0.0

    # --- protocol side (subclasses) -------------------------------------------------------------------------------
    def fileno(self) -> int:
        raise NotImplementedError

    def read(self, now: float) -> list[can.Message] | None:
        """Read what the client sent; return the frames it put on the bus (stamped `now`), or None if it left."""
        raise NotImplementedError

    @property
    def codec_key(self) -> Hashable:
        """Endpoints with equal keys encode a frame to the same bytes (the hub encodes once per key)."""
        return self.kind

    def encode(self, msg: can.Message) -> bytes | None:
        """The bytes carrying `msg` to this client, or None if its protocol cannot carry it."""
        raise NotImplementedError

    def _write(self, data: memoryview) -> int:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    # --- buffering --------------------------------------------------------------------------------------------------
    @property
    def pending(self) -> int:
        """Bytes waiting in the hub for this client (held frames included)."""
        return len(self._out) - self._off + (len(self._held) if self._held is not None else 0)

    @property
    def holding(self) -> bool:
        return self._held is not None

    def queue_reply(self, data: bytes) -> None:
        """Queue a protocol reply (never held; dropped only if the buffer is full, which a live client never sees)."""
        if self.pending + len(data) > self.max_buffer:
            self._warn_full()
            return
        self._out += data

    def queue_frame(self, data: bytes) -> bool:
        """Queue an encoded frame; False (counted, logged at most once a second) if the buffer is full."""
        if self.pending + len(data) > self.max_buffer:
            self._count_drop()
            return False
        if self._held is not None:
            self._held += data
        else:
            self._out += data
        self.stats.forwarded += 1
        return True

    def hold(self, until: float) -> None:
        """Hold frames (not replies) back until `release` (the hub calls it at `until`, time.monotonic())."""
        if self._held is None:
            self._held = bytearray()
        self.hold_until = until

    def release(self) -> None:
        if self._held is not None:
            self._out += self._held
            self._held = None

    def discard_pending(self) -> int:
        """Forget every byte waiting for this client; returns how many."""
        n = self.pending
        self._out.clear()
        self._off = 0
        if self._held is not None:
            self._held.clear()
        return n

    def drop_buffers(self) -> int:
        """Let go of every buffer (a client that left); returns the bytes they had allocated."""
        size = sys.getsizeof(self._out) + (sys.getsizeof(self._held) if self._held is not None else 0)
        self._out = bytearray()
        self._off = 0
        self._held = None
        return size

    def flush(self) -> int:
        """Write what the OS accepts without blocking; returns the bytes still waiting to be written (held excluded).

        Raises OSError if the client is gone.
        """
        out = self._out
        while self._off < len(out):
            with memoryview(out) as view, view[self._off:] as rest:
                try:
                    n = self._write(rest)
                except (BlockingIOError, InterruptedError):
                    n = 0
            if n <= 0:
                break
            self._off += n
        if self._off >= len(out):
            out.clear()
            self._off = 0
        elif self._off > (1 << 16) and self._off * 2 > len(out):
            del out[:self._off]
            self._off = 0
        return len(out) - self._off

    def _count_drop(self) -> None:
        self.stats.dropped += 1
        self._warn_full()

    def _warn_full(self) -> None:
        now = time.monotonic()
        if now >= self._next_drop_log:
            self._next_drop_log = now + DROP_LOG_INTERVAL
            log.warning("hub: %s is not reading fast enough: its %d-byte buffer is full, %d frame(s) dropped so far",
                        self.name, self.max_buffer, self.stats.dropped)
