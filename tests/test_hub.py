"""The cross-process hub: stock python-can socketcand and slcan clients in other processes, the wire formats,
disconnects and slow readers, loopback-only binding, and the frame_filter / listeners hooks."""
from __future__ import annotations

import argparse
import fcntl
import json
import logging
import os
import queue
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import termios
import threading
import time
import tty

import can
import pytest

from harness.hub import Hub, main_hub

logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

PYTHON = sys.executable
TIMEOUT = 30.0

# A stock-socketcand peer in its own process: prints "ready" once connected, waits for a line on stdin, then sends
# COUNT frames with id TX (sequence number in the payload; with HALVES it prints "half" halfway and waits for another
# line) and prints "sent", while receiving frames until the test's end marker (id END, sent once the hub has
# broadcast everything else, so nothing is still in flight): EXPECT frames with id RX, the rest counted as "other".
END = 0x7FE
PEER = r"""
import json, logging, struct, sys, threading, time
import can
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
port, tx_id, rx_id, count, expect, halves = (int(sys.argv[1]), int(sys.argv[2], 16), int(sys.argv[3], 16),
                                             int(sys.argv[4]), int(sys.argv[5]), sys.argv[6] == "1")
END = 0x7FE

def payload(seq):
    return struct.pack(">I", seq) + bytes((seq * 7 + k) & 0xFF for k in range(seq % 5))

bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
result = {"received": 0, "bad": None, "other": 0, "end": False}

def receive():
    deadline = time.monotonic() + 60
    while not result["end"] and time.monotonic() < deadline:
        m = bus.recv(0.5)
        if m is None:
            continue
        if m.arbitration_id == END:
            result["end"] = True
        elif m.arbitration_id != rx_id:
            result["other"] += 1
        else:
            seq = result["received"]
            if seq >= expect or bytes(m.data) != payload(seq) or m.is_extended_id != (rx_id > 0x7FF):
                result["bad"] = result["bad"] or [seq, m.data.hex(), m.is_extended_id]
            result["received"] += 1

print("ready", flush=True)
sys.stdin.readline()
rx = threading.Thread(target=receive)
rx.start()
first = count // 2 if halves else count
for seq in range(count):
    if seq == first and halves:
        print("half", flush=True)
        sys.stdin.readline()
    bus.send(can.Message(arbitration_id=tx_id, is_extended_id=tx_id > 0x7FF, data=payload(seq)))
print("sent", flush=True)
rx.join(65)
print(json.dumps(result), flush=True)
bus.shutdown()
"""


def wait_for(condition, timeout: float = TIMEOUT, what: str = "the condition") -> None:
    """Poll `condition` until it holds; AssertionError after `timeout` (never waits forever)."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.002)


def payload(seq: int) -> bytes:
    return struct.pack(">I", seq) + bytes((seq * 7 + k) & 0xFF for k in range(seq % 5))


def readline(proc: subprocess.Popen, timeout: float = TIMEOUT) -> str:
    """The next line a child printed, or AssertionError after `timeout` (never blocks forever)."""
    try:
        return proc.lines.get(timeout=timeout)
    except queue.Empty:
        raise AssertionError(f"the child printed nothing in {timeout} s") from None


def _pump(stream, lines: queue.Queue) -> None:
    for line in stream:
        lines.put(line)


class Children:
    """Child processes of one test, killed at teardown whatever happened."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def spawn(self, *args: str) -> subprocess.Popen:
        proc = subprocess.Popen([PYTHON, *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        proc.lines = queue.Queue()
        proc.pump = threading.Thread(target=_pump, args=(proc.stdout, proc.lines), daemon=True)
        proc.pump.start()
        self.procs.append(proc)
        return proc

    def peer(self, port: int, tx: int, rx: int, count: int, expect: int, halves: bool = False) -> subprocess.Popen:
        return self.spawn("-c", PEER, str(port), f"{tx:X}", f"{rx:X}", str(count), str(expect), str(int(halves)))

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass
            proc.pump.join(5)
            for stream in (proc.stdin, proc.stdout, proc.stderr):
                try:
                    stream.close()
                except OSError:
                    pass


@pytest.fixture
def children():
    kids = Children()
    yield kids
    kids.close()


@pytest.fixture(autouse=True)
def no_leftover_threads():
    before = {t for t in threading.enumerate() if t.name.startswith("harness-hub")}
    yield
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        left = {t for t in threading.enumerate() if t.name.startswith("harness-hub")} - before
        if not left:
            return
        time.sleep(0.05)
    pytest.fail(f"hub threads left behind: {left}")


@pytest.fixture
def hub():
    with Hub() as h:
        yield h


class RawClient:
    """A socketcand client on a bare socket, to see exactly what the hub sends."""

    def __init__(self, port: int, channel: str = "can0", rcvbuf: int | None = None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(TIMEOUT)
        self.sock.connect(("127.0.0.1", port))
        self.buf = b""
        self.expect_read(b"< hi >")
        self.sock.sendall(f"< open {channel} >".encode())
        self.expect_read(b"< ok >")
        self.sock.sendall(b"< rawmode >")
        self.expect_read(b"< ok >")

    def expect_read(self, reply: bytes) -> None:
        """The next TCP read is exactly `reply` (as python-can's stock client demands)."""
        got = self.sock.recv(256)
        assert got == reply

    def elements(self, n: int, timeout: float = TIMEOUT) -> list[bytes]:
        out: list[bytes] = []
        deadline = time.monotonic() + timeout
        while True:
            parts = self.buf.split(b">", n - len(out))
            self.buf = parts.pop()
            out.extend(p[p.index(b"<"):] + b">" for p in parts)
            if len(out) >= n:
                break
            left = deadline - time.monotonic()
            assert left > 0, f"got {len(out)} of {n} elements"
            self.sock.settimeout(left)
            chunk = self.sock.recv(65536)
            assert chunk, "hub closed the connection"
            self.buf += chunk
        return out

    def quiet(self, wait: float = 0.2) -> bool:
        """Nothing more arrives within `wait`."""
        if self.buf:
            return False
        self.sock.settimeout(wait)
        try:
            chunk = self.sock.recv(65536)
        except socket.timeout:
            return True
        self.buf += chunk
        return False

    def close(self) -> None:
        self.sock.close()


ELEMENT = re.compile(rb"< (frame|error) ([0-9A-F]+) (\d+\.\d{6}) ?([0-9A-F]*) >")


def parsed(element: bytes) -> tuple[str, str, str]:
    """(kind, id, data) of a frame or error element as the hub sends them (data contiguous uppercase hex)."""
    match = ELEMENT.fullmatch(element)
    assert match, element
    return match[1].decode(), match[2].decode(), match[4].decode()


def stock_bus(port: int, channel: str = "can0") -> can.BusABC:
    return can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel=channel)


def recv_n(bus: can.BusABC, n: int, timeout: float = 10.0) -> list[can.Message]:
    out: list[can.Message] = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        msg = bus.recv(0.2)
        if msg is not None:
            out.append(msg)
    return out


def finish(proc: subprocess.Popen) -> dict:
    """The JSON result line of a peer (and its exit status 0)."""
    line = readline(proc, 60)
    assert proc.wait(timeout=10) == 0, proc.stderr.read()
    return json.loads(line)


def stop_hub_process(proc: subprocess.Popen, sig: int) -> str:
    """Signal a `python -m harness.hub` child; returns its stderr after checking it exited 0."""
    proc.send_signal(sig)
    assert proc.wait(timeout=10) == 0
    proc.pump.join(5)
    return proc.stderr.read()


def start_peers(children: Children, port: int, count: int, halves: bool = False):
    a = children.peer(port, tx=0x100, rx=0x18FF0001, count=count, expect=count, halves=halves)
    b = children.peer(port, tx=0x18FF0001, rx=0x100, count=count, expect=count, halves=halves)
    for proc in (a, b):
        assert readline(proc).strip() == "ready"
    return a, b


def go(*procs: subprocess.Popen, until: str = "sent") -> None:
    """Let the peers go on and wait until each printed `until`."""
    for proc in procs:
        proc.stdin.write("go\n")
        proc.stdin.flush()
    for proc in procs:
        assert readline(proc).strip() == until


def end_stream(hub: Hub, broadcast: int) -> None:
    """Once the hub has broadcast `broadcast` frames, send the peers' end marker after them."""
    wait_for(lambda: hub.stats()["broadcast"] >= broadcast, what=f"{broadcast} frames broadcast")
    marker = RawClient(hub.port)
    marker.sock.sendall(b"< send %03X 0 >" % END)
    wait_for(lambda: hub.stats()["broadcast"] >= broadcast + 1, what="the end marker")
    marker.close()


# --- two processes ----------------------------------------------------------------------------------------------
def test_two_processes_exchange_10000_frames_each_way_in_order(hub, children):
    count = 10_000
    a, b = start_peers(children, hub.port, count)
    go(a, b)
    end_stream(hub, 2 * count)
    ra, rb = finish(a), finish(b)
    assert ra == {"received": count, "bad": None, "other": 0, "end": True}
    assert rb == {"received": count, "bad": None, "other": 0, "end": True}
    stats = hub.stats()
    assert stats["received"] == stats["broadcast"] == 2 * count + 1
    assert stats["dropped"] == 0
    assert stats["clients"]["sc1"]["received"] == stats["clients"]["sc2"]["received"] == count


def test_a_client_leaving_mid_stream_does_not_disturb_the_others(hub, children):
    count = 10_000
    a, b = start_peers(children, hub.port, count, halves=True)
    c = RawClient(hub.port)
    go(a, b, until="half")                   # each peer sent half its frames and waits
    for i in range(100):
        c.sock.sendall(b"< send 300 2 %x 0 >" % i)
    c.elements(500)                          # it is in the middle of the stream
    wait_for(lambda: hub.stats()["clients"]["sc3"]["received"] == 100, what="the client's 100 frames")
    c.sock.sendall(b"< send 300 2 1 ")       # half a command, then a reset
    c.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    c.close()
    wait_for(lambda: not hub.stats()["clients"]["sc3"]["connected"], what="the hub to notice the reset")
    assert hub.stats()["received"] <= count + 100, "the second halves were sent before the client left"
    go(a, b)                                 # the second halves, after the client left
    end_stream(hub, 2 * count + 100)
    ra, rb = finish(a), finish(b)
    assert ra == {"received": count, "bad": None, "other": 100, "end": True}
    assert rb == {"received": count, "bad": None, "other": 100, "end": True}
    clients = hub.stats()["clients"]
    assert clients["sc3"]["received"] == 100 and clients["sc3"]["rejected"] == 0
    assert clients["sc1"]["dropped"] == clients["sc2"]["dropped"] == 0


def test_a_client_that_stops_reading_loses_only_its_own_frames():
    with Hub(max_buffer=1 << 18) as hub:
        sender, reader = RawClient(hub.port), RawClient(hub.port)
        stuck = RawClient(hub.port, rcvbuf=4096)             # never reads again
        count, window = 50_000, 1000
        seqs: list[int] = []
        for start in range(0, count, window):                # the reader keeps up; the stuck client cannot
            sender.sock.sendall(b"".join(b"< send 123 4 %x %x %x %x >" % tuple(struct.pack(">I", i))
                                         for i in range(start, start + window)))
            seqs += [int(parsed(e)[2], 16) for e in reader.elements(window)]
        assert seqs == list(range(count))
        s = hub.stats()["clients"]["sc3"]
        assert s["dropped"] > 0 and s["forwarded"] + s["dropped"] == count
        assert s["buffered"] <= 1 << 18
        assert hub.stats()["clients"]["sc2"]["dropped"] == 0
        for client in (sender, reader, stuck):
            client.close()


# --- the socketcand wire ----------------------------------------------------------------------------------------
def test_socketcand_wire_format(hub):
    a, b = RawClient(hub.port, "vcan0"), RawClient(hub.port, "vcan0")
    a.sock.sendall(b"< send 123 2 1 f1 >< send 1AAAAAAA 0 >< send 7FF 8 0 1 2 3 4 5 6 ff >< echo >")
    assert a.elements(1) == [b"< echo >"]
    frames = b.elements(3)
    assert [parsed(f) for f in frames] == [("frame", "123", "01F1"), ("frame", "1AAAAAAA", ""),
                                           ("frame", "7FF", "00010203040506FF")]
    assert frames[1].endswith(b"  >")                 # empty data: two spaces, as the daemon writes it
    assert abs(float(frames[0].split()[3]) - time.time()) < 5
    assert a.quiet(), "a frame was echoed to its sender"
    # malformed sends are ignored (as the daemon does), unknown commands answered with an error
    a.sock.sendall(b"< send 800 1 1 >< send 123 2 1 >< send 123 9 >< send zz 0 >< subscribe 0 0 123 >")
    assert a.elements(1) == [b"< error unknown command >"]
    assert b.quiet()
    assert hub.stats()["clients"]["sc1"]["rejected"] == 5


def test_stock_client_handshake_and_frames_in_process(hub):
    a, b = stock_bus(hub.port, "vcan7"), stock_bus(hub.port, "vcan7")
    try:
        sent = [can.Message(arbitration_id=0x1F, is_extended_id=False, data=b""),
                can.Message(arbitration_id=0x12345, is_extended_id=True, data=bytes(range(8)))]
        for msg in sent:
            a.send(msg)
        got = recv_n(b, 2)
        assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got] == \
               [(0x1F, False, b""), (0x12345, True, bytes(range(8)))]
    finally:
        a.shutdown()
        b.shutdown()


def test_frames_never_share_a_read_with_the_handshake_ok():
    with Hub(handshake_grace=3.0) as hub:
        sender = RawClient(hub.port)
        late = socket.create_connection(("127.0.0.1", hub.port), timeout=TIMEOUT)
        assert late.recv(256) == b"< hi >"
        late.sendall(b"< open can0 >")
        assert late.recv(256) == b"< ok >"
        late.sendall(b"< rawmode >")
        assert select.select([late], [], [], TIMEOUT)[0]    # the rawmode request has been answered
        sender.sock.sendall(b"< send 123 1 aa >")
        wait_for(lambda: (s := hub.stats()["clients"]["sc2"])["forwarded"] == 1 and s["buffered"] > 0,
                 what="the frame to be queued (and held) for the late client")
        assert late.recv(256) == b"< ok >"               # alone in its read, as the stock client demands
        t0 = time.monotonic()
        late.sendall(b"< echo >")                        # speaking again ends the hold at once
        got = b""
        while got.count(b">") < 2:
            got += late.recv(256)
        assert time.monotonic() - t0 < 2.0               # well before the 3 s grace
        frame, echo = (e[e.index(b"<"):] + b">" for e in got.split(b">")[:2])
        assert parsed(frame) == ("frame", "123", "AA") and echo == b"< echo >"
        late.close()
        sender.close()


# --- SLCAN ------------------------------------------------------------------------------------------------------
SLCAN_FRAMES = [(0x100 + n, False, bytes(range(n))) for n in range(9)] + \
               [(0x18FF0000 + n, True, bytes(255 - k for k in range(n))) for n in range(9)] + \
               [(0x7FF, False, b"\xde\xad"), (0x000, True, b"\x01"), (0x1FFFFFFF, True, b"\xff" * 8)]


def test_stock_slcan_client_on_the_printed_pty_exchanges_frames(children):
    proc = children.spawn("-m", "harness.hub", "--port", "0", "--slcan")
    first, second = readline(proc), readline(proc)
    port = int(re.fullmatch(r"hub: socketcand on 127\.0\.0\.1:(\d+)\n", first)[1])
    path = re.fullmatch(r"slcan: (/dev/pts/\d+)\n", second)[1]
    sl = can.Bus(interface="slcan", channel=path, sleep_after_open=0, bitrate=1000000)
    sc = stock_bus(port)
    try:
        for can_id, ext, data in SLCAN_FRAMES:
            sl.send(can.Message(arbitration_id=can_id, is_extended_id=ext, data=data))
        sl.send(can.Message(arbitration_id=0x42, is_extended_id=False, is_remote_frame=True, dlc=2))
        sl.send(can.Message(arbitration_id=0x43, is_extended_id=False, data=b"\x43"))
        got = recv_n(sc, len(SLCAN_FRAMES) + 1)
        assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got] == \
               SLCAN_FRAMES + [(0x43, False, b"\x43")]          # the RTR has no socketcand form
        for can_id, ext, data in SLCAN_FRAMES:
            sc.send(can.Message(arbitration_id=can_id, is_extended_id=ext, data=data))
        got = recv_n(sl, len(SLCAN_FRAMES))
        assert [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in got] == SLCAN_FRAMES
    finally:
        sl.shutdown()
        sc.shutdown()
    err = stop_hub_process(proc, signal.SIGTERM)
    assert "hub: stopped;" in err and "Traceback" not in err


class Pty:
    """A bare client of the hub's pty."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self.fd)

    def ask(self, command: bytes, replies: int = 1) -> bytes:
        os.write(self.fd, command)
        out = b""
        deadline = time.monotonic() + 5
        while out.count(b"\r") + out.count(b"\a") < replies:
            ready, _, _ = select.select([self.fd], [], [], max(0.0, deadline - time.monotonic()))
            assert ready, f"no reply to {command!r}; got {out!r}"
            out += os.read(self.fd, 4096)
        return out

    def waiting(self) -> int:
        """Bytes the terminal holds for us (FIONREAD)."""
        return struct.unpack("i", fcntl.ioctl(self.fd, termios.FIONREAD, b"\0\0\0\0"))[0]

    def close(self) -> None:
        os.close(self.fd)


def test_slcan_commands_and_acknowledgements():
    with Hub(slcan=True) as hub:
        pty = Pty(hub.slcan_path)
        sc = RawClient(hub.port)
        try:
            assert pty.ask(b"C\r") == b"\r"
            assert pty.ask(b"S8\r") == b"\r"
            assert pty.ask(b"S9\r") == b"\a"
            assert pty.ask(b"\r") == b"\r"
            assert pty.ask(b"V\r") == b"V1010\r"
            assert pty.ask(b"N\r") == b"NHUB0\r"
            assert pty.ask(b"t12321122\r") == b"\a"              # channel closed
            assert pty.ask(b"Z1\r") == b"\r"
            assert pty.ask(b"O\r") == b"\r"
            assert pty.ask(b"O\r") == b"\r"                      # python-can opens twice
            assert pty.ask(b"S4\r") == b"\a"                     # open: no bit rate change
            assert pty.ask(b"t12321122\r") == b"z\r"
            assert pty.ask(b"T1234567830A0B0C\r") == b"Z\r"
            assert pty.ask(b"r7FF3\r") == b"z\r"
            assert pty.ask(b"t8001AA\r") == b"\a"                # 11-bit id out of range
            assert pty.ask(b"t1232AA\r") == b"\a"                # 2 bytes announced, 1 given
            assert pty.ask(b"d1231AA\r") == b"\a"                # CAN FD: not carried
            assert pty.ask(b"F\r") == b"F00\r"
            assert [parsed(e) for e in sc.elements(2)] == [("frame", "123", "1122"), ("frame", "12345678", "0A0B0C")]
            assert sc.quiet()                                    # nor the RTR: socketcand has no form for it
            assert hub.stats()["clients"]["sc2"]["unsupported"] == 1
        finally:
            pty.close()
            sc.close()


def test_slcan_frames_to_the_pty_and_close_discards_stale_frames():
    with Hub(slcan=True) as hub:
        pty = Pty(hub.slcan_path)
        sc = RawClient(hub.port)
        try:
            assert pty.ask(b"O\r") == b"\r"
            sc.sock.sendall(b"< send 123 2 1 f1 >< send 1ABCDEF0 0 >")
            assert pty.ask(b"", replies=2) == b"t123201F1\rT1ABCDEF00\r"
            sc.sock.sendall(b"< send 7 1 ff >")                 # left unread by a client that "vanished"
            wait_for(lambda: (s := hub.stats()["clients"]["slcan1"])["forwarded"] == 3 and s["buffered"] == 0,
                     what="the stale frame to reach the terminal")
            os.write(pty.fd, b"C\r")
            wait_for(lambda: pty.waiting() == 1, what="the stale line to be flushed and C answered")
            assert pty.ask(b"") == b"\r"                          # the next client starts clean
            assert pty.ask(b"Z1\r") == b"\r"
            assert pty.ask(b"O\r") == b"\r"
            sc.sock.sendall(b"< send 7 1 ff >")
            line = pty.ask(b"")
            assert re.fullmatch(rb"t0071FF[0-9A-F]{4}\r", line), line
        finally:
            pty.close()
            sc.close()


# --- loopback only ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.1", "::", "10.0.0.1"])
def test_non_loopback_addresses_are_refused(host):
    with pytest.raises(ValueError, match=re.escape(repr(host))):
        Hub(host=host)


@pytest.mark.parametrize("host", ["127.0.0.1", "localhost", "::1"])
def test_loopback_addresses_are_accepted(host):
    with Hub(host=host) as hub:
        assert hub.port
        family = socket.AF_INET6 if ":" in hub.host else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as s:
            s.settimeout(5)
            s.connect((hub.host, hub.port))
            assert s.recv(256) == b"< hi >"


def test_main_hub_refuses_non_loopback_with_exit_2(capsys):
    code = main_hub(argparse.Namespace(host="0.0.0.0", port=0, slcan=False))
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "0.0.0.0" in err and "Traceback" not in err


def test_main_hub_port_in_use_is_exit_2(capsys):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        code = main_hub(argparse.Namespace(host="127.0.0.1", port=taken.getsockname()[1], slcan=False))
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "in use" in err


def test_main_hub_stops_cleanly_on_sigint(children):
    proc = children.spawn("-m", "harness.hub", "--port", "0")
    assert readline(proc).startswith("hub: socketcand on 127.0.0.1:")
    err = stop_hub_process(proc, signal.SIGINT)
    assert "Traceback" not in err


# --- hooks ------------------------------------------------------------------------------------------------------
class Collector(can.Listener):
    def __init__(self) -> None:
        self.messages: list[can.Message] = []

    def on_message_received(self, msg: can.Message) -> None:
        self.messages.append(msg)


def test_frame_filter_and_listener_hooks():
    seen = Collector()
    t0 = time.time()
    with Hub(frame_filter=lambda m: [] if m.arbitration_id % 2 else [m], listeners=[seen]) as hub:
        a, b = RawClient(hub.port), RawClient(hub.port)
        a.sock.sendall(b"".join(b"< send %03X 1 %x >" % (i, i) for i in range(40)))
        got = b.elements(20)
        assert [int(e.split()[2], 16) for e in got] == list(range(0, 40, 2))
        assert b.quiet()
        stats = hub.stats()
        assert stats["received"] == 40 and stats["broadcast"] == 20
        a.close()
        b.close()
    t1 = time.time()
    assert [m.arbitration_id for m in seen.messages] == list(range(0, 40, 2))
    assert {m.channel for m in seen.messages} == {"sc1"}
    assert all(t0 <= m.timestamp <= t1 for m in seen.messages)
    assert [bytes(m.data) for m in seen.messages] == [bytes([i]) for i in range(0, 40, 2)]


def test_filter_may_duplicate_modify_and_fail_without_stopping_the_hub():
    def fault(msg: can.Message) -> list[can.Message]:
        if msg.arbitration_id == 0x666:
            raise RuntimeError("a buggy fault")
        if msg.arbitration_id == 0x005:
            return [can.Message(arbitration_id=0x004, is_error_frame=True, timestamp=msg.timestamp)]
        corrupted = can.Message(arbitration_id=msg.arbitration_id, data=bytes([msg.data[0] ^ 0xFF]),
                                is_extended_id=False, timestamp=msg.timestamp, channel=msg.channel)
        return [msg, corrupted]

    with Hub(frame_filter=fault) as hub:
        a, b = RawClient(hub.port), RawClient(hub.port)
        a.sock.sendall(b"< send 010 1 f >< send 666 0 >< send 005 0 >< send 011 1 0 >")
        got = [parsed(e) for e in b.elements(5)]
        assert got == [("frame", "010", "0F"), ("frame", "010", "F0"), ("error", "004", ""),
                       ("frame", "011", "00"), ("frame", "011", "FF")]
        assert hub.stats()["filter_errors"] == 1
        a.close()
        b.close()


def test_blf_writer_records_every_broadcast_frame(tmp_path):
    path = tmp_path / "hub.blf"
    writer = can.BLFWriter(path)
    with Hub(listeners=[writer]) as hub:
        a = RawClient(hub.port)
        a.sock.sendall(b"".join(b"< send 1%02X 2 %x 0 >" % (i, i) for i in range(100)))
        wait_for(lambda: hub.stats()["broadcast"] == 100, what="100 frames broadcast")
        a.close()
    writer.stop()
    back = list(can.BLFReader(path))
    assert [(m.arbitration_id, bytes(m.data)) for m in back] == [(0x100 + i, bytes([i, 0])) for i in range(100)]
