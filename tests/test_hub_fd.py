"""CAN FD across processes: the hub's raw-mode FD extension (``< rawmode fd >``, ``< fdframe … >``,
``< sendfd … >``), the `righub` python-can plugin (buscontract.hubclient) between two processes, stock socketcand
clients unharmed (classic frames flow, FD frames counted as unsupported), one broadcast domain per channel, frames
split across TCP reads, and the plugin's bounded waits."""
from __future__ import annotations

import json
import logging
import queue
import re
import socket
import subprocess
import sys
import threading
import time

import can
import pytest

from buscontract.hubclient import HubBus
from harness.hub import Hub

logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)

TIMEOUT = 30.0
PAYLOAD64 = bytes((7 * k + 3) & 0xFF for k in range(64))


def wait_for(condition, timeout: float = TIMEOUT, what: str = "the condition") -> None:
    """Poll `condition` until it holds; AssertionError after `timeout`."""
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.002)


def recv_n(bus: can.BusABC, n: int, timeout: float = 10.0) -> list[can.Message]:
    out: list[can.Message] = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        msg = bus.recv(0.2)
        if msg is not None:
            out.append(msg)
    return out


def fd(can_id: int, data: bytes, brs: bool = True, esi: bool = False, extended: bool | None = None) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_fd=True, bitrate_switch=brs, error_state_indicator=esi,
                       is_extended_id=can_id > 0x7FF if extended is None else extended)


def classic(can_id: int, data: bytes) -> can.Message:
    return can.Message(arbitration_id=can_id, data=data, is_extended_id=can_id > 0x7FF)


def key(m: can.Message) -> tuple:
    return m.arbitration_id, m.is_extended_id, m.is_fd, m.bitrate_switch, m.error_state_indicator, bytes(m.data)


def righub(port: int, channel: str = "diag", fd_: bool = True, **kwargs) -> can.BusABC:
    return can.Bus(interface="righub", channel=channel, host="127.0.0.1", port=port, fd=fd_, **kwargs)


def stock(port: int, channel: str = "can0") -> can.BusABC:
    return can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel=channel)


@pytest.fixture
def hub():
    with Hub() as h:
        yield h


@pytest.fixture
def buses():
    opened: list[can.BusABC] = []
    yield opened
    for bus in opened:
        bus.shutdown()


# --- two processes ----------------------------------------------------------------------------------------------
# The peer joins channel `diag` with FD through the plugin (no import: python-can finds it by its entry point),
# prints "ready", receives N frames, answers each (id + 1, payload reversed, same flags), prints what it got.
PEER = r"""
import json, sys, time
import can
port, n = int(sys.argv[1]), int(sys.argv[2])
bus = can.Bus(interface="righub", channel="diag", host="127.0.0.1", port=port, fd=True)
print("ready", flush=True)
got, deadline = [], time.monotonic() + 30
while len(got) < n and time.monotonic() < deadline:
    m = bus.recv(0.5)
    if m is not None:
        got.append(m)
for m in got:
    bus.send(can.Message(arbitration_id=m.arbitration_id + 1, is_extended_id=m.is_extended_id, is_fd=m.is_fd,
                         bitrate_switch=m.bitrate_switch, error_state_indicator=m.error_state_indicator,
                         data=bytes(reversed(m.data))))
print(json.dumps([[m.arbitration_id, m.is_extended_id, m.is_fd, m.bitrate_switch, m.error_state_indicator,
                   m.data.hex()] for m in got]), flush=True)
bus.shutdown()
"""


def test_an_fd_frame_crosses_the_hub_between_two_processes(hub, buses):
    proc = subprocess.Popen([sys.executable, "-c", PEER, str(hub.port), "4"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    lines: queue.Queue = queue.Queue()
    pump = threading.Thread(target=lambda: [lines.put(line) for line in proc.stdout], daemon=True)
    pump.start()
    try:
        assert lines.get(timeout=TIMEOUT).strip() == "ready"        # the peer is on the channel
        bus = righub(hub.port)
        buses.append(bus)
        sent = [fd(0x123, PAYLOAD64), fd(0x1ABCDE00, PAYLOAD64[:48], brs=False, esi=True), fd(0x7F0, b""),
                classic(0x456, b"\x01\x02\x03")]
        for message in sent:
            bus.send(message)
        answers = recv_n(bus, len(sent), timeout=TIMEOUT)
        got = json.loads(lines.get(timeout=TIMEOUT))
        assert proc.wait(timeout=TIMEOUT) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        pump.join(5)
    assert [tuple(g[:5]) + (bytes.fromhex(g[5]),) for g in got] == [key(m) for m in sent]
    assert [key(m) for m in answers] == [(m.arbitration_id + 1,) + key(m)[1:5] + (bytes(reversed(m.data)),)
                                         for m in sent]
    assert answers[0].is_fd and answers[0].bitrate_switch and len(answers[0].data) == 64
    assert all(m.channel == "diag" and m.is_rx for m in answers)
    stats = hub.stats()
    assert stats["channels"] == {"diag": 8} and stats["dropped"] == 0
    assert all(c["fd"] and c["unsupported"] == 0 for c in stats["clients"].values())


def test_the_plugin_sets_tcp_nodelay_and_says_what_it_is(hub, buses):
    bus = righub(hub.port, "diag")
    buses.append(bus)
    assert bus._sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)
    assert isinstance(bus, HubBus) and bus.protocol == can.CanProtocol.CAN_FD
    assert str(bus) == f"righub diag (FD) at 127.0.0.1:{hub.port}"
    classic_bus = righub(hub.port, "can0", fd_=False)
    buses.append(classic_bus)
    assert classic_bus.protocol == can.CanProtocol.CAN_20


# --- stock clients ----------------------------------------------------------------------------------------------
def test_stock_clients_keep_classic_frames_and_never_see_fd_frames(hub, buses):
    plugin, old = righub(hub.port, "can0"), stock(hub.port, "can0")
    buses += [plugin, old]
    plugin.send(classic(0x100, b"\xaa"))
    plugin.send(fd(0x101, PAYLOAD64))                       # not for the stock client: it cannot parse it
    plugin.send(fd(0x102, b"\x01\x02", brs=False))
    plugin.send(classic(0x18FF0001, bytes(range(8))))
    got = recv_n(old, 2)
    assert [(m.arbitration_id, bytes(m.data), m.is_fd) for m in got] == \
           [(0x100, b"\xaa", False), (0x18FF0001, bytes(range(8)), False)]
    assert old.recv(0) is None                              # nothing else came before the last classic frame
    old.send(classic(0x200, b"\x01\x02"))
    old.send(classic(0x1F, b""))
    assert [key(m) for m in recv_n(plugin, 2)] == [key(classic(0x200, b"\x01\x02")), key(classic(0x1F, b""))]
    clients = hub.stats()["clients"]
    assert (clients["sc2"]["fd"], clients["sc2"]["forwarded"], clients["sc2"]["unsupported"]) == (False, 2, 2)
    assert (clients["sc1"]["fd"], clients["sc1"]["unsupported"]) == (True, 0)


def test_a_classic_plugin_client_is_like_a_stock_one(hub, buses):
    fd_bus, classic_bus = righub(hub.port, "can0"), righub(hub.port, "can0", fd_=False)
    buses += [fd_bus, classic_bus]
    fd_bus.send(fd(0x101, PAYLOAD64))
    fd_bus.send(classic(0x102, b"\x02"))
    assert [key(m) for m in recv_n(classic_bus, 1)] == [key(classic(0x102, b"\x02"))]
    with pytest.raises(can.CanOperationError, match="fd=True"):
        classic_bus.send(fd(0x103, b""))
    assert hub.stats()["clients"]["sc2"]["unsupported"] == 1


# --- channels ---------------------------------------------------------------------------------------------------
def test_channels_are_separate_domains_and_slcan_is_on_the_default_one():
    with Hub(slcan=True) as hub:
        main_a, main_b = righub(hub.port, "can0"), stock(hub.port, "can0")
        diag_a, diag_b = righub(hub.port, "diag"), righub(hub.port, "diag")
        adapter = can.Bus(interface="slcan", channel=hub.slcan_path, sleep_after_open=0, bitrate=1000000)
        try:
            # python-can's slcan client does not wait for the adapter's answer to "O": probe until it is open
            probes = 0
            while not any(bytes(m.data) == b"probe" for m in recv_n(adapter, 1, timeout=0.2)):
                assert probes < 100, "the SLCAN adapter never opened"
                main_a.send(classic(0x7FE, b"probe"))
                probes += 1
            main_a.send(classic(0x100, b"main"))                  # the same id on both channels
            diag_a.send(fd(0x100, PAYLOAD64))
            diag_a.send(classic(0x100, b"diag"))
            main_b.send(classic(0x101, b"stock"))
            wait_for(lambda: hub.stats()["broadcast"] == probes + 4, what="every frame broadcast")
            main_a.send(classic(0x7FF, b"end"))                   # markers: queued after anything that could leak
            diag_a.send(classic(0x7FF, b"end"))

            def data(bus, n):
                """The next n payloads that are not probes."""
                out = []
                while len(out) < n:
                    (m,) = recv_n(bus, 1) or [None]
                    assert m is not None, f"got {out} of {n}"
                    if m.arbitration_id != 0x7FE:
                        out.append(bytes(m.data))
                return out

            assert data(main_b, 2) == [b"main", b"end"]
            assert data(diag_b, 3) == [PAYLOAD64, b"diag", b"end"]
            assert data(main_a, 1) == [b"stock"]
            assert data(adapter, 3) == [b"main", b"stock", b"end"]
            assert hub.stats()["channels"] == {"can0": probes + 3, "diag": 3}
            assert hub.channel_of("sc4") == "diag" and hub.channel_of("slcan1") == "can0"
        finally:                                                # the adapter before the hub closes its pty
            for bus in (main_a, main_b, diag_a, diag_b, adapter):
                bus.shutdown()


def test_the_frame_filter_can_be_limited_to_channels(buses):
    seen: list[str] = []

    def drop_all(msg: can.Message) -> list[can.Message]:
        seen.append(str(msg.channel))
        return []

    with Hub(frame_filter=drop_all, filter_channels=["can0"]) as hub:
        main_a, main_b = righub(hub.port, "can0"), righub(hub.port, "can0")
        diag_a, diag_b = righub(hub.port, "diag"), righub(hub.port, "diag")
        buses += [main_a, main_b, diag_a, diag_b]
        main_a.send(classic(0x100, b"x"))
        diag_a.send(fd(0x100, PAYLOAD64))
        assert [bytes(m.data) for m in recv_n(diag_b, 1)] == [PAYLOAD64]
        assert seen == ["sc1"] and main_b.recv(0) is None


# --- the wire ---------------------------------------------------------------------------------------------------
class Raw:
    """A socketcand client on a bare socket."""

    def __init__(self, port: int, channel: str = "can0", mode: bytes = b"< rawmode fd >") -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=TIMEOUT)
        self.buf = b""
        assert self.element() == b"< hi >"
        self.sock.sendall(b"< open %s >" % channel.encode())
        assert self.element() == b"< ok >"
        self.sock.sendall(mode)
        assert self.element() == b"< ok >"
        self.sock.sendall(b"< echo >")                       # ends the hub's hold
        assert self.element() == b"< echo >"

    def element(self) -> bytes:
        while b">" not in self.buf:
            chunk = self.sock.recv(65536)
            assert chunk, "the hub closed the connection"
            self.buf += chunk
        head, _, self.buf = self.buf.partition(b">")
        return head[head.index(b"<"):] + b">"

    def close(self) -> None:
        self.sock.close()


FDFRAME = re.compile(rb"< fdframe ([0-9A-F]+) (\d+\.\d{6}) ([0-9A-F]{2}) ([0-9A-F]*) >")


def parsed(element: bytes) -> tuple[str, str, str]:
    match = FDFRAME.fullmatch(element)
    assert match, element
    return match[1].decode(), match[3].decode(), match[4].decode()


def test_fd_wire_format(hub):
    a, b, old = Raw(hub.port), Raw(hub.port), Raw(hub.port, mode=b"< rawmode >")
    hex64 = PAYLOAD64.hex()
    a.sock.sendall(b"".join([
        b"< sendfd 123 64 01 %s >" % hex64.encode(),                          # FLAGS, contiguous data
        b"< sendfd 1ABCDE00 2 3 a 0B >",                                     # FLAGS, one token per byte
        b"< sendfd 7F0 0 00 >",                                              # empty, no BRS
        b"< sendfd 456 3 1 2 3 >",                                           # the branch's form: no FLAGS
        b"< sendfd 457 12 05 %s >" % bytes(12).hex().encode(),               # FDF (04) accepted and implied
        b"< send 124 2 1 f1 >",                                              # classic, as before
    ]))
    frames = [b.element() for _ in range(5)]
    assert [parsed(f) for f in frames] == [("123", "01", hex64.upper()), ("1ABCDE00", "03", "0A0B"),
                                           ("7F0", "00", ""), ("456", "00", "010203"), ("457", "01", "00" * 12)]
    assert frames[2].endswith(b"00  >")                                    # empty data: two spaces, as in frame
    assert re.fullmatch(rb"< frame 124 \d+\.\d{6} 01F1 >", b.element())
    assert re.fullmatch(rb"< frame 124 \d+\.\d{6} 01F1 >", old.element())  # the classic client: classic only
    a.sock.sendall(b"".join([
        b"< sendfd 123 10 01 %s >" % bytes(10).hex().encode(),               # 10 is no FD length
        b"< sendfd 123 2 10 0102 >",                                         # unknown flag
        b"< sendfd 123 3 01 01 >",                                           # bytes missing
        b"< sendfd 800 0 00 >",                                              # 11-bit id out of range
        b"< sendfd 123 x 00 >",
        b"< echo >",
    ]))
    assert a.element() == b"< echo >"
    clients = hub.stats()["clients"]
    assert clients["sc1"]["rejected"] == 5 and clients["sc1"]["received"] == 6
    assert clients["sc3"]["unsupported"] == 5 and clients["sc3"]["forwarded"] == 1
    for client in (a, b, old):
        client.close()


# --- split reads and bounded waits ------------------------------------------------------------------------------
class FakeHub:
    """A one-client socketcand server run by a script of steps: ("send", bytes) or ("expect", bytes)."""

    def __init__(self, steps: list) -> None:
        self.server = socket.socket()
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a server that stops reading fills fast
        self.server.bind(("127.0.0.1", 0))
        self.server.listen()
        self.port = self.server.getsockname()[1]
        self.steps: queue.Queue = queue.Queue()
        for step in steps:
            self.steps.put(step)
        self.error: BaseException | None = None
        self.drained = b""
        self.conn: socket.socket | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.conn, _ = self.server.accept()
            self.conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.conn.settimeout(TIMEOUT)
            pending = b""
            while True:
                step = self.steps.get(timeout=TIMEOUT)
                if step is None:
                    return
                kind, data = step
                if kind == "send":
                    self.conn.sendall(data)
                elif kind == "expect":
                    while len(pending) < len(data):
                        chunk = self.conn.recv(4096)
                        assert chunk, "client closed"
                        pending += chunk
                    assert pending[:len(data)] == data, (pending, data)
                    pending = pending[len(data):]
                elif kind == "hold":                         # stop reading, keep the connection
                    data.wait(TIMEOUT)
                elif kind == "drain":                        # read until the client closes
                    while chunk := self.conn.recv(1 << 16):
                        pending += chunk
                    self.drained = pending
        except BaseException as error:      # reported by close()
            self.error = error

    def then(self, *steps) -> None:
        for step in steps:
            self.steps.put(step)

    def close(self) -> None:
        self.steps.put(None)
        self.thread.join(TIMEOUT)
        for s in (self.conn, self.server):
            if s is not None:
                s.close()
        if self.error is not None:
            raise self.error


def test_frames_split_across_tcp_reads_are_reassembled_without_warnings(caplog):
    head = b"< fdframe 123 1.500000 01 " + PAYLOAD64.hex().upper().encode()
    fake = FakeHub([("send", b"< h"), ("send", b"i >"), ("expect", b"< open diag >"), ("send", b"< ok >"),
                    ("expect", b"< rawmode fd >"),
                    ("send", b"< ok >" + head[:40]),           # the reply, then half a frame in the same write
                    ("expect", b"< echo >"),                   # the client read the half before it spoke
                    ("send", head[40:] + b" >< echo >< frame 7FF 2.000000 0")])
    caplog.set_level(logging.DEBUG, logger="buscontract.hubclient")
    bus = HubBus(channel="diag", port=fake.port, fd=True, connect_timeout=TIMEOUT)
    try:
        first = bus.recv(TIMEOUT)
        assert key(first) == key(fd(0x123, PAYLOAD64)) and first.timestamp == 1.5
        wait_for(lambda: bus.recv(0) is None and bus._in == b"< frame 7FF 2.000000 0",
                 what="half a classic frame buffered")
        fake.then(("send", b"1"), ("send", b"AB"), ("send", b" >< error 0"), ("send", b"04 3.000000 >"))
        second, error = bus.recv(TIMEOUT), bus.recv(TIMEOUT)
        assert key(second) == key(classic(0x7FF, b"\x01\xab")) and second.timestamp == 2.0
        assert error.is_error_frame and error.arbitration_id == 0x004
    finally:
        bus.shutdown()
        fake.close()
    assert bus.malformed == 0
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]


def test_malformed_elements_are_counted_and_logged_once(caplog):
    fake = FakeHub([("send", b"< hi >"), ("expect", b"< open can0 >"), ("send", b"< ok >"),
                    ("expect", b"< rawmode >"), ("send", b"< ok >"), ("expect", b"< echo >"), ("send", b"< echo >"),
                    ("send", b"< frame 12G 1.0 00 >< fdframe 123 1.0 01 AABBCCDDEEFF001122 >< what >" * 20
                     + b"< frame 123 1.0 0102 >")])
    bus = HubBus(port=fake.port, connect_timeout=TIMEOUT)
    try:
        with caplog.at_level(logging.WARNING, logger="buscontract.hubclient"):
            assert key(bus.recv(TIMEOUT)) == key(classic(0x123, b"\x01\x02"))
    finally:
        bus.shutdown()
        fake.close()
    assert bus.malformed == 60
    assert len([r for r in caplog.records if r.name == "buscontract.hubclient"]) == 1


def test_waits_are_bounded():
    # nothing listens
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
    with pytest.raises(can.CanInitializationError, match="cannot connect"):
        HubBus(port=port)
    # a server that never greets
    fake = FakeHub([("expect", b"never")])
    t0 = time.monotonic()
    with pytest.raises(can.CanInitializationError, match="sent no '< hi >'"):
        HubBus(port=fake.port, connect_timeout=0.3)
    assert time.monotonic() - t0 < 10
    fake.steps.put(None)        # the fake's expect fails (the client left): its error is of no interest here
    fake.thread.join(TIMEOUT)
    fake.server.close()
    # a server that answers the FD request with an error (as a classic socketcand would)
    fake = FakeHub([("send", b"< hi >"), ("expect", b"< open can0 >"), ("send", b"< ok >"),
                    ("expect", b"< rawmode fd >"), ("send", b"< error unknown command >")])
    with pytest.raises(can.CanInitializationError, match="does not speak the hub's CAN FD extension"):
        HubBus(port=fake.port, fd=True, connect_timeout=TIMEOUT)
    fake.close()


def test_send_gives_up_when_the_hub_stops_reading():
    """A send that got nothing out in time raises (the frame was not sent); one that got part out leaves the rest
    to go with the next write, so the stream stays whole: the server reads exactly the frames that did not raise."""
    release = threading.Event()
    fake = FakeHub([("send", b"< hi >"), ("expect", b"< open diag >"), ("send", b"< ok >"),
                    ("expect", b"< rawmode fd >"), ("send", b"< ok >"), ("expect", b"< echo >"),
                    ("send", b"< echo >"), ("hold", release), ("drain", None)])
    bus = HubBus(channel="diag", port=fake.port, fd=True, connect_timeout=TIMEOUT, send_timeout=0.2)
    bus._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    sent = failed = 0
    try:
        t0 = time.monotonic()
        for seq in range(1_000_000):
            try:
                bus.send(fd(0x123, seq.to_bytes(4, "big") + PAYLOAD64[4:]), timeout=0.05 if failed else None)
                sent += 1
            except can.CanOperationError as error:
                assert "send timed out" in str(error)
                failed += 1
                if failed == 5:
                    break
        assert failed == 5 and time.monotonic() - t0 < TIMEOUT
    finally:
        release.set()
        bus.shutdown()                  # finishes a frame half written, then closes
        fake.close()
    elements = fake.drained.split(b">")
    assert elements.pop() == b""
    payloads = [bytes.fromhex(e.split()[-1].decode()) for e in elements]
    assert all(e.startswith(b"< sendfd 123 64 01 ") for e in elements)
    assert [int.from_bytes(p[:4], "big") for p in payloads] == sorted(int.from_bytes(p[:4], "big") for p in payloads)
    assert len(payloads) == sent


def test_recv_raises_when_the_hub_goes_away_and_shutdown_is_idempotent():
    hub = Hub().start()
    bus = righub(hub.port)
    try:
        hub.stop()
        with pytest.raises(can.CanOperationError, match="closed the connection"):
            bus.recv(TIMEOUT)
        with pytest.raises(can.CanOperationError):
            bus.recv(0)
    finally:
        bus.shutdown()
        bus.shutdown()
    with pytest.raises(can.CanOperationError, match="shut down"):
        bus.send(classic(0x1, b""))


def test_send_checks_what_the_protocol_can_carry(hub, buses):
    bus = righub(hub.port, receive_own_messages=True)
    buses.append(bus)
    with pytest.raises(ValueError, match="FD payload"):
        bus.send(fd(0x123, bytes(10)))
    with pytest.raises(can.CanOperationError, match="remote"):
        bus.send(can.Message(arbitration_id=0x1, is_remote_frame=True, is_extended_id=False))
    with pytest.raises(can.CanOperationError, match="error"):
        bus.send(can.Message(arbitration_id=0x1, is_error_frame=True))
    with pytest.raises(ValueError, match="11 bits"):
        bus.send(can.Message(arbitration_id=0x800, is_extended_id=False, check=False))
    bus.send(fd(0x123, PAYLOAD64))
    own = bus.recv(TIMEOUT)
    assert key(own) == key(fd(0x123, PAYLOAD64)) and not own.is_rx
