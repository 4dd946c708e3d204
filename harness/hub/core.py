"""The hub: one broadcast domain per channel name, served by one selector loop in one thread.

A frame from one client goes, after the optional frame filter, to every other client on the same channel able to
receive it (never back to its sender) and to the recording listeners. Frames keep their order per sender. Each
client has its own bounded send buffer, so a slow client only loses its own frames (counted, logged), never delays
the others. The SLCAN adapter is on the default channel (`DEFAULT_CHANNEL`, the contract's `can0`).
"""
from __future__ import annotations

import ctypes
import errno
import functools
import logging
import os
import selectors
import socket
import threading
import time
from dataclasses import asdict
from typing import Callable, Iterable, Sequence

import can

from buscontract.busspec import DEFAULT_HUB_PORT as DEFAULT_PORT  # socketcand's own default, the contract's
from buscontract.busspec import HUB_CHANNEL as DEFAULT_CHANNEL     # the main bus's channel name (SLCAN is on it)

from harness.hub.address import display, resolve_loopback
from harness.hub.endpoint import DEFAULT_MAX_BUFFER, Endpoint, EndpointStats
from harness.hub.slcan import SlcanEndpoint
from harness.hub.socketcand import SocketcandEndpoint

log = logging.getLogger("harness.hub")

#: Called with every frame a client sent (``channel`` = that client's name, ``timestamp`` = time.time() at
#: arrival); returns the frames to broadcast instead: ``[]`` drops it, ``[msg, msg]`` duplicates it, a new message
#: modifies it. Runs in the hub's thread; must not block. Never mutate a message the hub gave you after returning it.
FrameFilter = Callable[[can.Message], Sequence[can.Message]]

HANDSHAKE_GRACE = 0.05          # s: frames are held this long after the "< ok >" that ends a socketcand handshake
HISTORY = 1000                  # statistics kept of clients that left
CHANNELS_KEPT = 1000            # per-channel broadcast counts kept (channels no client is on are forgotten first)
SOCKET_SNDBUF = 256 << 10       # kernel send buffer per client (fixed, so what one client can hold stays bounded)
LISTEN_BACKLOG = 512            # connections the kernel completes for the hub before it accepts them
ACCEPT_BATCH = 64               # clients accepted per readiness of the listener (the others wait one loop round)
REFUSE_BATCH = 256              # clients refused per round at the descriptor limit (the backlog drains quickly)
ACCEPT_PAUSE = (0.1, 1.0)       # s: the listener rests this long at the descriptor limit, doubling while it lasts
REFUSAL_LOG_INTERVAL = 1.0      # s: at most one "out of descriptors" warning this often
#: What a client the hub cannot serve (no descriptor left for it) reads instead of "< hi >", before the close. Four
#: tokens, so no client takes it for an error frame ("< error CLASS SECONDS.MICROS >").
REFUSAL = b"< error hub out of file descriptors >"
TRIM_AFTER = 16 << 20           # bytes of client buffers freed before the hub hands free heap back to the OS
TRIM_DELAY = 0.1                # s: ... that long after (a wave of clients leaving is one trim)
TRIM_INTERVAL = 1.0             # s: and at most once this often

# accept() errors that concern one connection only (it was reset or refused before the hub took it): try the next
_ONE_CONNECTION = frozenset(getattr(errno, name) for name in ("ECONNABORTED", "EPROTO", "EPERM", "ECONNRESET")
                            if hasattr(errno, name))
# accept() errors a descriptor freed for it (the reserve) cures
_NO_DESCRIPTOR = frozenset((errno.EMFILE, errno.ENFILE))


def _find_malloc_trim():
    """glibc's malloc_trim (returns freed heap pages to the OS), or None elsewhere (musl, macOS)."""
    try:
        trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    return trim


_malloc_trim = _find_malloc_trim()


def _refuse(sock: socket.socket) -> None:
    """Tell a client the hub cannot serve it, then close (what it sent is read first, so the close is no reset)."""
    try:
        sock.setblocking(False)
        try:
            sock.recv(4096)
        except (BlockingIOError, InterruptedError):
            pass
        sock.send(REFUSAL)
        sock.shutdown(socket.SHUT_WR)
    except OSError:
        pass
    finally:
        sock.close()


class Hub:
    """The cross-process CAN hub (socketcand on TCP, optionally SLCAN on a pseudo-terminal).

    ``Hub(host, port, slcan, frame_filter, listeners)``: `host` must be a loopback address (ValueError otherwise,
    at construction); `port` 0 picks a free one (read `.port` after `start`). `listeners` are python-can
    `Listener`s (e.g. `can.BLFWriter`) that see every broadcast frame of every channel in the hub's thread; their
    owner stops them after `stop()`. `filter_channels` limits the frame filter to frames on those channels (None:
    all). `start()` runs the loop in a background thread, `run()` in the caller's; `stop()` closes every socket and
    the pty and joins the thread. Statistics: `stats()`.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, slcan: bool = False,
                 frame_filter: FrameFilter | None = None, listeners: Iterable[can.Listener] = (), *,
                 max_buffer: int = DEFAULT_MAX_BUFFER, handshake_grace: float = HANDSHAKE_GRACE,
                 filter_channels: Iterable[str] | None = None) -> None:
        self._family, self._address = resolve_loopback(host)
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port {port!r} is not an integer in 0..65535")
        if max_buffer < 256:
            raise ValueError(f"max_buffer {max_buffer} is too small (at least 256 bytes)")
        self.host = self._address
        self._requested_port = port
        self._want_slcan = slcan
        self._filter = frame_filter
        self._filter_channels = None if filter_channels is None else frozenset(filter_channels)
        self._listeners = tuple(listeners)
        self.max_buffer = max_buffer
        self.handshake_grace = handshake_grace

        self.port: int | None = None
        self.slcan_path: str | None = None
        self.error: BaseException | None = None     # what ended the loop, if not stop()
        self._server: socket.socket | None = None
        self._selector: selectors.BaseSelector | None = None
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._slcan: SlcanEndpoint | None = None
        self._endpoints: list[Endpoint] = []
        self._by_name: dict[str, Endpoint] = {}
        self._channel_broadcast: dict[str | None, int] = {}
        self._history: list[EndpointStats] = []
        self._dirty: set[Endpoint] = set()
        self._holding: set[Endpoint] = set()
        self._next_id = 1
        self._lock = threading.Lock()
        self._stopping = False
        self._thread: threading.Thread | None = None
        self._opened = False
        self._running = False
        self._closed = False
        self._listener_failed: set[int] = set()
        self._reserve: int | None = None        # a descriptor kept spare, so a client can be refused at the limit
        self._accepting = False                 # the listener is registered with the selector
        self._accept_resume: float | None = None    # time.monotonic() at which a paused listener is polled again
        self._accept_pause = ACCEPT_PAUSE[0]
        self._refused_unlogged = 0              # refusals since the last warning
        self._next_refusal_log = 0.0
        self._freed = 0                         # bytes of client buffers released since the last trim
        self._trim_at: float | None = None      # time.monotonic() of the next trim, once _freed reached TRIM_AFTER
        self._last_trim = float("-inf")
        self.refused = 0            # clients turned away with REFUSAL (out of descriptors)
        self.trims = 0              # times freed heap was handed back to the OS
        self.received = 0           # frames from clients
        self.broadcast = 0          # frames broadcast (after the filter)
        self.filter_errors = 0
        self.listener_errors = 0

    # --- lifecycle --------------------------------------------------------------------------------------------------
    @property
    def address(self) -> str:
        """``host:port`` of the socketcand listener (after `open`)."""
        return display(self._family, self._address, self.port if self.port is not None else self._requested_port)

    def open(self) -> "Hub":
        """Bind the listener (OSError if the port is taken) and create the pty; does not serve yet."""
        if self._opened:
            return self
        if self._closed:
            raise RuntimeError("hub: a stopped hub cannot be restarted; make a new Hub")
        server = socket.socket(self._family, socket.SOCK_STREAM)
        try:
            server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            server.bind((self._address, self._requested_port))
            server.listen(LISTEN_BACKLOG)
            server.setblocking(False)
            self._selector = selectors.DefaultSelector()
            self._wake_r, self._wake_w = socket.socketpair()
            self._wake_r.setblocking(False)
            self._wake_w.setblocking(False)
            self._selector.register(server, selectors.EVENT_READ, self._on_accept)
            self._accepting = True
            self._selector.register(self._wake_r, selectors.EVENT_READ, self._on_wake)
            if self._want_slcan:
                self._slcan = SlcanEndpoint(self._new_name("slcan"), self.max_buffer)
                self._slcan.domain = self._slcan.stats.bus = DEFAULT_CHANNEL
                self.slcan_path = self._slcan.path
                self._add(self._slcan)
        except BaseException:
            server.close()
            self._release_resources()
            raise
        self._server = server
        self.port = server.getsockname()[1]
        self._take_reserve()
        self._opened = True
        log.info("hub: socketcand on %s%s", self.address, f", slcan on {self.slcan_path}" if self.slcan_path else "")
        return self

    def start(self) -> "Hub":
        """Open and serve in a background thread."""
        if self._thread is not None:
            return self
        self.open()
        self._thread = threading.Thread(target=self.run, name=f"harness-hub-{self.port}", daemon=True)
        self._thread.start()
        return self

    def run(self) -> None:
        """Serve in the calling thread until `request_stop` (or `stop`) — `main_hub`'s foreground mode."""
        self.open()
        self._running = True
        try:
            self._loop()
        except BaseException as exc:        # a bug in the hub itself: report it, close everything
            self.error = exc
            log.exception("hub: event loop failed")
            raise
        finally:
            self._close_all()
            self._running = False

    def request_stop(self) -> None:
        """Ask the loop to end; safe from any thread and from signal handlers."""
        self._stopping = True
        wake = self._wake_w
        if wake is not None:
            try:
                wake.send(b"x")
            except OSError:
                pass

    def stop(self, timeout: float = 5.0) -> None:
        """Stop serving, close every client, the listener and the pty, and join the thread."""
        self.request_stop()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)
            if thread.is_alive():
                log.error("hub: the event loop did not stop within %.1f s", timeout)
                return
        elif not self._running and self._opened:
            self._close_all()       # opened but never served

    def __enter__(self) -> "Hub":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- statistics -------------------------------------------------------------------------------------------------
    def stats(self) -> dict:
        """A snapshot: totals, frames broadcast per channel and, per client name, its channel (`bus`), `fd`, and
        received/forwarded/dropped/unsupported/rejected frames."""
        with self._lock:
            clients = {s.name: asdict(s) for s in self._history}
            for ep in self._endpoints:
                clients[ep.name] = dict(asdict(ep.stats), buffered=ep.pending)
            channels = dict(self._channel_broadcast)
        return {
            "received": self.received,
            "broadcast": self.broadcast,
            "dropped": sum(c["dropped"] for c in clients.values()),
            "filter_errors": self.filter_errors,
            "listener_errors": self.listener_errors,
            "refused": self.refused,
            "channels": channels,
            "clients": clients,
        }

    def channel_of(self, client: str) -> str | None:
        """The channel a connected client (by its name, a frame's `channel` in the hooks) is on; None if unknown."""
        ep = self._by_name.get(client)
        return ep.domain if ep is not None else None

    # --- the loop ---------------------------------------------------------------------------------------------------
    def _loop(self) -> None:
        select = self._selector.select
        while not self._stopping:
            timeout = None
            if self._holding or self._accept_resume is not None or self._trim_at is not None:
                timeout = self._timeout()
            for key, mask in select(timeout):
                key.data(key, mask)
            key = None                  # the last key refers to its endpoint, which may just have left
            if self._holding:
                self._release_holds()
            if self._dirty:
                self._flush_dirty()
            if self._accept_resume is not None and time.monotonic() >= self._accept_resume:
                self._resume_accept()
            if self._trim_at is not None and time.monotonic() >= self._trim_at:
                self._trim()

    def _timeout(self) -> float:
        """Seconds until the next timed duty: a hold ending, the paused listener resuming, a due heap trim."""
        due = []
        if self._holding:
            due.append(min(ep.hold_until for ep in self._holding))
        if self._accept_resume is not None:
            due.append(self._accept_resume)
        if self._trim_at is not None:
            due.append(self._trim_at)
        return max(0.0, min(due) - time.monotonic())

    def _on_wake(self, key, mask) -> None:
        try:
            while self._wake_r.recv(4096):
                pass
        except (BlockingIOError, InterruptedError):
            pass

    def _on_accept(self, key, mask) -> None:
        for _ in range(ACCEPT_BATCH):
            try:
                sock, peer = self._server.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                if exc.errno in _ONE_CONNECTION:
                    continue            # that client is gone already
                self._exhausted(exc)    # out of descriptors (or memory): refuse, rest, keep serving the others
                return
            self._accept_pause = ACCEPT_PAUSE[0]
            self._serve(sock, peer)

    def _serve(self, sock: socket.socket, peer) -> None:
        sock.setblocking(False)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SOCKET_SNDBUF)
        except OSError:
            pass
        ep = SocketcandEndpoint(sock, self._new_name("sc"), display(sock.family, peer[0], peer[1]),
                                self.max_buffer, self.handshake_grace)
        self._add(ep)
        ep.greet()
        self._dirty.add(ep)
        log.info("hub: %s connected from %s", ep.name, ep.stats.peer)

    # --- out of descriptors -----------------------------------------------------------------------------------------
    # accept() fails while the clients wait in the backlog, and the listener stays readable: polling it again at
    # once would spin. Instead the hub refuses what waits (the spare descriptor makes room for one client at a
    # time: close it, accept, send REFUSAL, close, take it again), then stops polling the listener for a pause
    # (0.1 s doubling to 1 s while the limit lasts, ended early when a client leaves), and warns at most once a
    # second with the count.
    def _exhausted(self, exc: OSError) -> None:
        refused = self._refuse_backlog() if exc.errno in _NO_DESCRIPTOR else 0
        self._refused_unlogged += refused
        self._pause_accept()
        now = time.monotonic()
        if now >= self._next_refusal_log:
            self._next_refusal_log = now + REFUSAL_LOG_INTERVAL
            if self._refused_unlogged:
                what = f"{self._refused_unlogged} new client(s) refused since the last warning ({self.refused} in all)"
            elif exc.errno in _NO_DESCRIPTOR:
                what = "no spare descriptor to refuse new clients with: they wait"
            else:
                what = "new clients wait"
            log.warning("hub: cannot accept clients (%s): %s; %d connected; not accepting for %.1f s",
                        exc.strerror or exc, what, len(self._endpoints), self._accept_pause)
            self._refused_unlogged = 0
        self._accept_pause = min(self._accept_pause * 2, ACCEPT_PAUSE[1])

    def _refuse_backlog(self) -> int:
        """Refuse the clients waiting in the backlog, one at a time in the room the spare descriptor makes."""
        refused = 0
        for _ in range(REFUSE_BATCH):
            if self._reserve is None and not self._take_reserve():
                break                   # no room at all: they wait for the listener's next round
            os.close(self._reserve)
            self._reserve = None
            try:
                try:
                    sock, _peer = self._server.accept()
                except (BlockingIOError, InterruptedError):
                    break               # the backlog is empty
                except OSError as exc:
                    if exc.errno in _ONE_CONNECTION:
                        continue
                    break               # the freed descriptor went elsewhere (another thread): try next round
                _refuse(sock)
                refused += 1
                self.refused += 1
            finally:
                self._take_reserve()
        return refused

    def _take_reserve(self) -> bool:
        if self._reserve is None:
            try:
                self._reserve = os.open(os.devnull, os.O_RDONLY | os.O_CLOEXEC)
            except OSError:
                return False
        return True

    def _pause_accept(self) -> None:
        if self._accepting:
            try:
                self._selector.unregister(self._server)
            except (KeyError, ValueError, OSError):
                pass
            self._accepting = False
        self._accept_resume = time.monotonic() + self._accept_pause

    def _resume_accept(self) -> None:
        self._accept_resume = None
        if not self._accepting and self._server is not None:
            self._selector.register(self._server, selectors.EVENT_READ, self._on_accept)
            self._accepting = True

    def _trim(self) -> None:
        """Hand the heap freed by departed clients back to the OS (glibc keeps it otherwise, and the buffers of
        the next clients then land elsewhere in it: RSS would ratchet up with each wave of slow clients)."""
        self._freed = 0
        self._trim_at = None
        self._last_trim = time.monotonic()
        if _malloc_trim is not None:
            _malloc_trim(0)
            self.trims += 1

    def _on_endpoint(self, ep: Endpoint, key, mask) -> None:
        if mask & selectors.EVENT_READ:
            try:
                frames = ep.read(time.time())
            except OSError as exc:
                self._remove(ep, f"read failed: {exc}")
                return
            except Exception as exc:    # a protocol bug must cost one client, not the hub
                log.exception("hub: %s: unexpected error reading", ep.name)
                self._remove(ep, f"internal error: {exc!r}")
                return
            if frames is None:
                self._remove(ep, "disconnected")
                return
            if frames:
                self._ingress(ep, frames)
            if ep.holding:
                self._holding.add(ep)
            if ep.pending:
                self._dirty.add(ep)
        if mask & selectors.EVENT_WRITE:
            self._dirty.add(ep)

    def _ingress(self, src: Endpoint, frames: list[can.Message]) -> None:
        src.stats.received += len(frames)
        self.received += len(frames)
        flt = self._filter
        if flt is not None and self._filter_channels is not None and src.domain not in self._filter_channels:
            flt = None
        for msg in frames:
            if flt is None:
                self._broadcast(src, msg)
                continue
            try:
                out = flt(msg)
            except Exception:
                self.filter_errors += 1
                if self.filter_errors == 1 or self.filter_errors % 1000 == 0:
                    log.exception("hub: frame filter failed (%d time(s)); the frame is dropped", self.filter_errors)
                continue
            for m in out or ():
                if isinstance(m, can.Message):
                    self._broadcast(src, m)
                else:
                    self.filter_errors += 1
                    log.error("hub: frame filter returned %r, not a can.Message; ignored", m)

    def _broadcast(self, src: Endpoint, msg: can.Message) -> None:
        self.broadcast += 1
        domain = src.domain
        counts = self._channel_broadcast
        try:
            counts[domain] += 1
        except KeyError:
            self._new_channel(domain)
        for listener in self._listeners:
            try:
                listener.on_message_received(msg)
            except Exception:
                self.listener_errors += 1
                if id(listener) not in self._listener_failed:
                    self._listener_failed.add(id(listener))
                    log.exception("hub: listener %r failed (further failures only counted)", listener)
        encoded: dict = {}
        dirty = self._dirty
        for ep in self._endpoints:
            if ep is src or not ep.receiving or ep.domain != domain:
                continue
            key = ep.codec_key
            try:
                data = encoded[key]
            except KeyError:
                data = encoded[key] = ep.encode(msg)
            if data is None:
                ep.stats.unsupported += 1
            elif ep.queue_frame(data):
                dirty.add(ep)

    def _new_channel(self, domain: str | None) -> None:
        """Start counting a channel's broadcasts; beyond CHANNELS_KEPT, forget the oldest channels no one is on."""
        counts = self._channel_broadcast
        if len(counts) >= CHANNELS_KEPT:
            live = {ep.domain for ep in self._endpoints}
            with self._lock:
                for name in [name for name in counts if name not in live][:len(counts) - CHANNELS_KEPT + 1]:
                    del counts[name]
        with self._lock:
            counts[domain] = 1

    def _release_holds(self) -> None:
        now = time.monotonic()
        for ep in list(self._holding):
            if not ep.holding:
                self._holding.discard(ep)
            elif now >= ep.hold_until:
                ep.release()
                self._holding.discard(ep)
                self._dirty.add(ep)

    def _flush_dirty(self) -> None:
        dirty, self._dirty = self._dirty, set()
        for ep in dirty:
            if ep not in self._endpoints:
                continue
            try:
                left = ep.flush()
            except OSError as exc:
                self._remove(ep, f"write failed: {exc}")
                continue
            want = left > 0
            if want != ep.want_write:
                ep.want_write = want
                events = selectors.EVENT_READ | (selectors.EVENT_WRITE if want else 0)
                self._selector.modify(ep.fileno(), events, ep.on_event)

    # --- clients ----------------------------------------------------------------------------------------------------
    def _new_name(self, prefix: str) -> str:
        name = f"{prefix}{self._next_id}"
        self._next_id += 1
        return name

    def _add(self, ep: Endpoint) -> None:
        ep.on_event = functools.partial(self._on_endpoint, ep)
        self._selector.register(ep.fileno(), selectors.EVENT_READ, ep.on_event)
        with self._lock:
            self._endpoints.append(ep)
            self._by_name[ep.name] = ep

    def _remove(self, ep: Endpoint, reason: str) -> None:
        if ep not in self._endpoints:
            return
        try:
            self._selector.unregister(ep.fileno())
        except (KeyError, ValueError, OSError):
            pass
        ep.close()
        ep.stats.connected = False
        ep.stats.reason = reason
        self._dirty.discard(ep)
        self._holding.discard(ep)
        with self._lock:
            self._endpoints.remove(ep)
            self._by_name.pop(ep.name, None)
            self._history.append(ep.stats)
            del self._history[:-HISTORY]
        self._freed += ep.drop_buffers()   # at once: its buffers do not wait for the cyclic garbage collector
        ep.on_event = None                  # (the partial referred back to the endpoint: a cycle)
        if self._freed >= TRIM_AFTER and self._trim_at is None:
            self._trim_at = max(time.monotonic() + TRIM_DELAY, self._last_trim + TRIM_INTERVAL)
        if self._accept_resume is not None:
            self._accept_resume = time.monotonic()      # a descriptor is free: the paused listener may accept
        s = ep.stats
        log.info("hub: %s left (%s): received %d, forwarded %d, dropped %d frames", ep.name, reason, s.received,
                 s.forwarded, s.dropped)

    def _close_all(self) -> None:
        if self._closed:
            return
        for ep in list(self._endpoints):
            try:
                ep.release()
                ep.flush()              # best effort, never blocks
            except OSError:
                pass
            self._remove(ep, "hub stopped")
        self._release_resources()
        self._closed = True
        self._opened = False
        log.info("hub: stopped after %d frames received, %d broadcast", self.received, self.broadcast)
        if self._refused_unlogged:
            log.warning("hub: %d client(s) refused (out of descriptors) since the last warning, %d in all",
                        self._refused_unlogged, self.refused)

    def _release_resources(self) -> None:
        for closable in (self._server, self._wake_r, self._wake_w, self._selector):
            if closable is not None:
                try:
                    closable.close()
                except OSError:
                    pass
        if self._slcan is not None and self._slcan not in self._endpoints:
            self._slcan.close()
        self._server = self._wake_r = self._wake_w = self._selector = None
        if self._reserve is not None:
            os.close(self._reserve)
            self._reserve = None
