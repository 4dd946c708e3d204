"""The hub under exhaustion: a hub process out of file descriptors (`ulimit -n 64`, more clients than descriptors)
refuses new clients with an error reply, without spinning or flooding its log, while a connected pair keeps
exchanging frames; and the memory of clients that left (waves of never-reading, flooded clients) is given back."""
from __future__ import annotations

import gc
import logging
import os
import queue
import selectors
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import weakref
from pathlib import Path

import can
import pytest

from harness.hub import Hub
from harness.hub import core as hub_core

logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

PYTHON = sys.executable
ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 10.0
FD_LIMIT = 64
REFUSAL = hub_core.REFUSAL
ANSWER_WITHIN = 2.5             # s: a refused client's answer (the listener rests at most 1 s at the limit)
PAGE = os.sysconf("SC_PAGE_SIZE")
CLOCK_TICK = os.sysconf("SC_CLK_TCK")


class HubProcess:
    """`python -m harness.hub --port 0` in its own process (optionally under `ulimit -n LIMIT`); its warnings are
    kept with their arrival times."""

    def __init__(self, fd_limit: int | None = None) -> None:
        command = [PYTHON, "-m", "harness.hub", "--port", "0"]
        if fd_limit is not None:
            command = ["bash", "-c", f'ulimit -n {fd_limit} && exec "$@"', "bash", *command]
        self.proc = subprocess.Popen(command, cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.stdout: queue.Queue[str] = queue.Queue()
        self.log: list[tuple[float, str]] = []
        self._pumps = [threading.Thread(target=self._pump_out, daemon=True),
                       threading.Thread(target=self._pump_err, daemon=True)]
        for pump in self._pumps:
            pump.start()
        try:
            line = self.stdout.get(timeout=TIMEOUT)
        except queue.Empty:
            self.kill()
            raise AssertionError(f"the hub printed no address in {TIMEOUT} s: {self.log}") from None
        assert line.startswith("hub: socketcand on 127.0.0.1:"), line
        self.port = int(line.rsplit(":", 1)[1])

    def _pump_out(self) -> None:
        for line in self.proc.stdout:
            self.stdout.put(line)

    def _pump_err(self) -> None:
        for line in self.proc.stderr:
            self.log.append((time.monotonic(), line.rstrip("\n")))

    def cpu(self) -> float:
        """CPU seconds (user + system) the hub process has used so far."""
        with open(f"/proc/{self.proc.pid}/stat") as stat:
            fields = stat.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / CLOCK_TICK

    def rss_mib(self) -> float:
        with open(f"/proc/{self.proc.pid}/statm") as statm:
            return int(statm.read().split()[1]) * PAGE / 2 ** 20

    def open_descriptors(self) -> int:
        return len(os.listdir(f"/proc/{self.proc.pid}/fd"))

    def warnings(self, since: float = 0.0, until: float = float("inf")) -> list[str]:
        return [line for stamp, line in list(self.log) if since <= stamp <= until and "cannot accept" in line]

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(TIMEOUT)
        finally:
            self.kill()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(TIMEOUT)
        for pump in self._pumps:
            pump.join(5)
        for stream in (self.proc.stdout, self.proc.stderr):
            stream.close()


@pytest.fixture
def hub_process():
    made: list[HubProcess] = []

    def make(fd_limit: int | None = None) -> HubProcess:
        made.append(HubProcess(fd_limit))
        return made[-1]

    yield make
    for hub in made:
        hub.kill()


class Peer:
    """A socketcand client on a bare socket that completes the handshake (`< echo >` ends the hub's hold)."""

    def __init__(self, port: int, channel: str = "can0", rcvbuf: int | None = None, fd: bool = False) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(TIMEOUT)
        self.sock.connect(("127.0.0.1", port))
        self.buf = b""
        for request, reply in ((None, b"< hi >"), (f"< open {channel} >".encode(), b"< ok >"),
                               (b"< rawmode fd >" if fd else b"< rawmode >", b"< ok >"), (b"< echo >", b"< echo >")):
            if request:
                self.sock.sendall(request)
            assert self.elements(1) == [reply]

    def elements(self, n: int, timeout: float = TIMEOUT) -> list[bytes]:
        out: list[bytes] = []
        deadline = time.monotonic() + timeout
        while True:
            parts = self.buf.split(b">", n - len(out))
            self.buf = parts.pop()
            out.extend(p[p.index(b"<"):] + b">" for p in parts)
            if len(out) >= n:
                return out
            left = deadline - time.monotonic()
            assert left > 0, f"got {len(out)} of {n} elements"
            self.sock.settimeout(left)
            chunk = self.sock.recv(1 << 16)
            assert chunk, "the hub closed the connection"
            self.buf += chunk

    def send_frames(self, can_id: int, count: int, size: int = 4) -> None:
        """`count` frames `can_id`, the sequence number in the first 4 bytes (of `size`, 4 to 8)."""
        self.sock.sendall(b"".join(b"< send %03X %d %s >" % (can_id, size, struct.pack(">I", seq).ljust(size, b"\xA5")
                                                              .hex(" ").encode()) for seq in range(count)))

    def send_fd_frames(self, can_id: int, count: int) -> None:
        """`count` 64-byte CAN FD frames (≈ 160 bytes each on their way to an FD client)."""
        self.sock.sendall(b"< sendfd %03X 64 00 %s >" % (can_id, b"A5" * 64) * count)

    def expect_frames(self, can_id: int, count: int) -> None:
        """The next `count` elements are frames `can_id` with sequence numbers 0… in order: none lost."""
        for seq, element in enumerate(self.elements(count)):
            tokens = element[1:-1].split()
            assert tokens[:2] == [b"frame", b"%03X" % can_id] and tokens[3] == struct.pack(">I", seq).hex().upper() \
                .encode(), (seq, element)

    def close(self) -> None:
        self.sock.close()


class Arrivals:
    """What freshly connected sockets read first — "hi" (served) or "refused" (REFUSAL, then the close) — and how
    long after their connect; a socket still silent when the wait ends is "silent"."""

    def __init__(self) -> None:
        self.selector = selectors.DefaultSelector()
        self.connected: dict[socket.socket, float] = {}
        self.data: dict[socket.socket, bytes] = {}
        self.outcomes: dict[socket.socket, tuple[str, float]] = {}

    def connect(self, port: int) -> socket.socket:
        sock = connect(port)
        self.connected[sock] = time.monotonic()
        self.data[sock] = b""
        sock.setblocking(False)
        self.selector.register(sock, selectors.EVENT_READ)
        return sock

    def poll(self, timeout: float) -> None:
        for key, _ in self.selector.select(max(0.0, timeout)):
            sock = key.fileobj
            try:
                chunk = sock.recv(4096)
            except (BlockingIOError, InterruptedError):
                continue
            except OSError:
                chunk = b""
            self.data[sock] += chunk
            if self.data[sock] == b"< hi >":
                self._done(sock, "hi")
            elif not chunk:
                self._done(sock, "refused" if self.data[sock] == REFUSAL else f"closed after {self.data[sock]!r}")

    def _done(self, sock: socket.socket, outcome: str) -> None:
        self.outcomes[sock] = (outcome, time.monotonic() - self.connected[sock])
        self.selector.unregister(sock)

    def wait(self, until: float) -> dict[socket.socket, tuple[str, float]]:
        while len(self.outcomes) < len(self.connected) and time.monotonic() < until:
            self.poll(until - time.monotonic())
        for sock, since in self.connected.items():
            self.outcomes.setdefault(sock, ("silent", until - since))
        return self.outcomes

    def close(self, keep: set[socket.socket] = frozenset()) -> None:
        for sock in self.connected:
            if sock not in keep:
                sock.close()
        self.selector.close()


def connect(port: int) -> socket.socket:
    return socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT)


def test_out_of_descriptors_the_hub_refuses_without_spinning_and_keeps_serving(hub_process):
    hub = hub_process(FD_LIMIT)
    a, b = Peer(hub.port), Peer(hub.port)
    idle: list[socket.socket] = []
    try:
        # More clients than the hub has descriptors: the first ones are served, the rest refused, none left hanging.
        crowd = Arrivals()
        for _ in range(FD_LIMIT + 36):
            crowd.connect(hub.port)
        got = crowd.wait(time.monotonic() + ANSWER_WITHIN + 1.0)
        kinds = [kind for kind, _ in got.values()]
        assert set(kinds) == {"hi", "refused"}, kinds
        assert kinds.count("refused") >= 36, kinds.count("refused")
        assert max(delay for kind, delay in got.values() if kind == "refused") < ANSWER_WITHIN
        idle = [sock for sock, (kind, _) in got.items() if kind == "hi"]
        crowd.close(keep=set(idle))
        assert hub.open_descriptors() >= FD_LIMIT - 1      # the spare descriptor is taken again

        # Saturated for 2 s, a new client every 20 ms: each is refused in time, the hub barely uses the CPU, warns
        # at most once a second, and the pair exchanges frames both ways with none lost.
        window = 2.0
        knocks = Arrivals()
        start_cpu, start = hub.cpu(), time.monotonic()

        def knock() -> None:
            next_at = start
            while next_at < start + window:
                knocks.connect(hub.port)
                next_at += 0.02
                while time.monotonic() < next_at:           # pacing the load, reading the answers meanwhile
                    knocks.poll(next_at - time.monotonic())

        knocker = threading.Thread(target=knock, daemon=True)
        knocker.start()
        a.send_frames(0x123, 2000)
        b.expect_frames(0x123, 2000)
        b.send_frames(0x321, 2000)
        a.expect_frames(0x321, 2000)
        knocker.join(window + TIMEOUT)
        assert not knocker.is_alive()
        end = time.monotonic()
        used = hub.cpu() - start_cpu
        assert used < 0.5, f"the saturated hub used {used:.2f} s of CPU in {end - start:.2f} s"
        got = knocks.wait(end + ANSWER_WITHIN)
        knocks.close()
        late = {kind: round(delay, 2) for kind, delay in got.values() if kind != "refused" or delay >= ANSWER_WITHIN}
        assert not late and len(got) >= 50, late
        warnings = hub.warnings(start, end)
        assert 1 <= len(warnings) <= window + 1, warnings
        assert "refused" in warnings[-1] and "Too many open files" in warnings[-1], warnings[-1]

        # python-can's stock client and righub are told, not left hanging in their handshake.
        errors: list[BaseException] = []

        def join(interface: str, **kwargs) -> None:
            try:
                can.Bus(interface=interface, channel="can0", host="127.0.0.1", port=hub.port, **kwargs).shutdown()
            except can.CanError as error:
                errors.append(error)

        joiners = [threading.Thread(target=join, args=("socketcand",), daemon=True),
                   threading.Thread(target=join, args=("righub",), kwargs={"connect_timeout": TIMEOUT}, daemon=True)]
        for joiner in joiners:
            joiner.start()
        for joiner in joiners:
            joiner.join(ANSWER_WITHIN + 1.0)
        assert not any(joiner.is_alive() for joiner in joiners), "a client hangs in its handshake"
        assert len(errors) == 2 and all("out of file descriptors" in str(error) for error in errors), errors

        # Clients leave: the next one is served (the resting listener resumes when a descriptor is freed).
        for sock in idle[:5]:
            sock.close()
        deadline = time.monotonic() + TIMEOUT
        while True:
            newcomer = Arrivals()
            sock = newcomer.connect(hub.port)
            kind, _ = newcomer.wait(time.monotonic() + ANSWER_WITHIN)[sock]
            newcomer.close()
            if kind == "hi":
                break
            assert kind == "refused" and time.monotonic() < deadline, kind
        a.send_frames(0x124, 100)
        b.expect_frames(0x124, 100)
    finally:
        for peer in (a, b):
            peer.close()
        for sock in idle:
            sock.close()
    total = hub.warnings()
    assert hub.stop() == 0
    first, last = hub.log[0][0], hub.log[-1][0]
    assert len(total) <= (last - first) + 2, total


def test_memory_of_clients_that_left_is_given_back(hub_process):
    """Three waves of 200 never-reading clients, flooded and leaving: the hub's RSS returns to its idle level
    after each wave (read in /proc/PID/statm), and the waves do not ratchet it up."""
    hub = hub_process()
    sender = Peer(hub.port)
    baseline, descriptors = hub.rss_mib(), hub.open_descriptors()
    after = []
    try:
        for _ in range(3):
            sleepers = [Peer(hub.port, rcvbuf=4096, fd=True) for _ in range(200)]
            sender.send_fd_frames(0x200, 4000)      # ≈ 650 kB for each, the kernel holding less than half of it
            sender.sock.sendall(b"< echo >")        # answered once the hub has queued every frame sent before it
            assert sender.elements(1, timeout=60) == [b"< echo >"]
            flooded = hub.rss_mib()
            assert flooded > baseline + 40, (baseline, flooded)
            for sleeper in sleepers:
                sleeper.close()
            deadline = time.monotonic() + TIMEOUT
            while hub.open_descriptors() > descriptors or hub.rss_mib() > baseline + 16:    # all gone, heap trimmed
                assert time.monotonic() < deadline, f"RSS {hub.rss_mib():.1f} MiB, {hub.open_descriptors()} " \
                    f"descriptors after the clients left (idle {baseline:.1f}, {descriptors}; flooded {flooded:.1f})"
                time.sleep(0.02)
            after.append(hub.rss_mib())
    finally:
        sender.close()
    # Repeated waves do not ratchet it up: a wave that kept its clients' buffers would add >= 40 MiB (the flood
    # above); the slack is the idle check's 16 MiB, since where within it a trimmed heap lands varies from wave to
    # wave (a measured 44.7 then 59.1 MiB on a loaded host, both idle by the check above).
    assert after[-1] <= after[0] + 16, (baseline, after)
    assert hub.stop() == 0


def test_a_client_that_left_is_freed_without_the_garbage_collector():
    with Hub(port=0) as hub:
        sender = Peer(hub.port)                     # sc1
        sleeper = Peer(hub.port, rcvbuf=4096)       # sc2, never reads
        endpoint = weakref.ref(hub._by_name["sc2"])
        gc.disable()
        try:
            sender.send_frames(0x200, 20000)        # more than the kernel holds: the rest waits in the hub
            wait_until(lambda: endpoint() is not None and endpoint().pending > 0,
                       "frames queued in the hub for the sleeper")
            sleeper.close()
            wait_until(lambda: endpoint() is None, "the endpoint freed")
        finally:
            gc.enable()
            sender.close()


def test_channel_counts_are_bounded(monkeypatch):
    monkeypatch.setattr(hub_core, "CHANNELS_KEPT", 5)
    with Hub(port=0) as hub:
        keeper = Peer(hub.port, channel="kept")     # the oldest count, but a client is on it: never forgotten
        for n, peer in enumerate([keeper] + [None] * 12):
            peer = peer or Peer(hub.port, channel=f"ch{n}")
            peer.send_frames(0x100, 1)
            peer.sock.sendall(b"< echo >")
            assert peer.elements(1) == [b"< echo >"]
            if peer is not keeper:
                peer.close()
        channels = hub.stats()["channels"]
        assert len(channels) <= 5 and "kept" in channels and "ch12" in channels, channels
        keeper.close()


def wait_until(condition, what: str, timeout: float = TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.002)
