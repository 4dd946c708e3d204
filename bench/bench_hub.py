"""Throughput of the cross-process hub (`python -m harness.hub` in its own process): stock python-can socketcand
clients in two other processes (one way and both ways), the rig's `righub` plugin with 64-byte CAN FD frames (BRS)
and with classic frames, the hub alone between two raw-socket clients that speak the protocol, the stock client's
own ceilings without a hub, and the SLCAN endpoint with python-can's `slcan` client. Prints frames/s, frames lost,
the hub's CPU time per frame and, for FD, the ratio to what a real bus carries; asserts nothing."""
from __future__ import annotations

import json
import os
import queue
import re
import subprocess
import sys
import threading
import time

PY = sys.executable
N_STOCK = 50_000
N_PLUGIN = 50_000
N_RAW = 300_000
N_SLCAN = 5_000
TICK = os.sysconf("SC_CLK_TCK")

PRELUDE = r"""
import json, logging, os, socket, struct, sys, time
import can
logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
def frame(seq, tx):
    data = struct.pack(">IHH", seq, 0xBEEF, seq & 0xFFFF)
    return can.Message(arbitration_id=tx, is_extended_id=tx > 0x7FF, data=data)
def say(**kw):
    print(json.dumps(kw), flush=True)
def receive(bus, rx, expect, got, check=lambda m: True):
    # count the frames with id rx, in sequence order; `check` judges each one (got["ok"])
    deadline = time.monotonic() + 120
    while got["n"] < expect and time.monotonic() < deadline:
        m = bus.recv(1.0)
        if m is None or m.arbitration_id != rx:
            continue
        if struct.unpack(">I", m.data[:4])[0] != got["n"]:
            got["order"] = False
        got["ok"] = got["ok"] and check(m)
        got["n"] += 1
        got["last"] = time.time()
"""

# Stock socketcand client: send N frames with id TX, receive EXPECT frames with id RX; report times.
STOCK_PEER = PRELUDE + r"""
import threading
port, tx, rx = int(sys.argv[1]), int(sys.argv[2], 16), int(sys.argv[3], 16)
n, expect = int(sys.argv[4]), int(sys.argv[5])
bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
got = {"n": 0, "last": None, "order": True, "ok": True}
say(ready=True)
sys.stdin.readline()
t = threading.Thread(target=receive, args=(bus, rx, expect, got))
t.start()
t0 = time.time()
for seq in range(n):
    bus.send(frame(seq, tx))
t1 = time.time()
t.join(130)
say(sent=n, send_start=t0, send_end=t1, received=got["n"], last=got["last"], order=got["order"])
bus.shutdown()
"""

# The righub plugin: like STOCK_PEER on channel diag with fd=True; KIND fd = 64-byte FD frames with BRS, else classic.
PLUGIN_PEER = PRELUDE + r"""
import threading
port, tx, rx = int(sys.argv[1]), int(sys.argv[2], 16), int(sys.argv[3], 16)
n, expect, kind = int(sys.argv[4]), int(sys.argv[5]), sys.argv[6]
bus = can.Bus(interface="righub", channel="diag", host="127.0.0.1", port=port, fd=True)
tail = bytes(range(60))
def fd_frame(seq):
    return can.Message(arbitration_id=tx, is_extended_id=False, is_fd=True, bitrate_switch=True,
                       data=struct.pack(">I", seq) + tail)
make = fd_frame if kind == "fd" else (lambda seq: frame(seq, tx))
got = {"n": 0, "last": None, "order": True, "ok": True}
def as_sent(m):
    return m.is_fd == (kind == "fd") and (kind != "fd" or (m.bitrate_switch and len(m.data) == 64))
say(ready=True)
sys.stdin.readline()
t = threading.Thread(target=receive, args=(bus, rx, expect, got, as_sent))
t.start()
frames = [make(seq) for seq in range(n)]
t0 = time.time()
for message in frames:
    bus.send(message)
t1 = time.time()
t.join(130)
say(sent=n, send_start=t0, send_end=t1, received=got["n"], last=got["last"], order=got["order"] and got["ok"])
bus.shutdown()
"""

# Raw protocol client: the hub alone. Sender writes pre-encoded "< send >" elements in big chunks; receiver counts.
RAW_PEER = r"""
import json, socket, sys, time
port, role, n = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
s = socket.create_connection(("127.0.0.1", port))
def expect(reply):
    assert s.recv(256) == reply
expect(b"< hi >"); s.sendall(b"< open can0 >"); expect(b"< ok >"); s.sendall(b"< rawmode >"); expect(b"< ok >")
print(json.dumps({"ready": True}), flush=True)
sys.stdin.readline()
if role == "tx":
    blob = b"".join(b"< send 123 8 %x %x %x %x be ef 0 0 >" % tuple(i.to_bytes(4, "big")) for i in range(n))
    t0 = time.time(); s.sendall(blob); t1 = time.time()
    time.sleep(0.5)
    print(json.dumps({"send_start": t0, "send_end": t1}), flush=True)
else:
    count, first, last = 0, None, None
    s.settimeout(10)
    try:
        while count < n:
            chunk = s.recv(1 << 20)
            if not chunk:
                break
            if first is None:
                first = time.time()
            count += chunk.count(b">")
            last = time.time()
    except socket.timeout:
        pass
    print(json.dumps({"received": count, "first": first, "last": last}), flush=True)
"""

# A fake socketcand server (no hub): blasts N frames at a stock client, or sinks what a stock client sends.
FAKE_SERVER = PRELUDE + r"""
mode, n = sys.argv[1], int(sys.argv[2])
srv = socket.socket(); srv.bind(("127.0.0.1", 0)); srv.listen()
say(port=srv.getsockname()[1])
c, _ = srv.accept()
c.sendall(b"< hi >"); c.recv(256); c.sendall(b"< ok >"); c.recv(256); c.sendall(b"< ok >")
time.sleep(0.2)
if mode == "blast":
    blob = b"".join(b"< frame 123 %.6f %08X BEEF%04X >" % (time.time(), i, i & 0xFFFF) for i in range(n))
    c.sendall(blob)
    time.sleep(60)
else:
    total = 0
    c.settimeout(5)
    try:
        while True:
            chunk = c.recv(1 << 20)
            if not chunk:
                break
            total += chunk.count(b">")
    except socket.timeout:
        pass
    say(received=total)
"""

STOCK_CLIENT = PRELUDE + r"""
port, mode, n = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
bus = can.Bus(interface="socketcand", host="127.0.0.1", port=port, channel="can0")
if mode == "recv":
    count, t0 = 0, None
    while count < n:
        m = bus.recv(5.0)
        if m is None:
            break
        if t0 is None:
            t0 = time.time()
        count += 1
    say(received=count, seconds=time.time() - t0)
else:
    t0 = time.time()
    for seq in range(n):
        bus.send(frame(seq, 0x123))
    say(sent=n, seconds=time.time() - t0)
bus.shutdown()
"""


class Child:
    def __init__(self, *args: str, stderr=None) -> None:
        self.proc = subprocess.Popen([PY, *args], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=stderr,
                                     text=True)
        self.lines: queue.Queue = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)

    def line(self, timeout: float = 180.0) -> str:
        return self.lines.get(timeout=timeout)

    def json(self, timeout: float = 180.0) -> dict:
        return json.loads(self.line(timeout))

    def go(self) -> None:
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(10)


class HubProcess(Child):
    def __init__(self) -> None:
        super().__init__("-m", "harness.hub", "--port", "0", "--slcan", stderr=subprocess.PIPE)
        self.port = int(re.search(r":(\d+)$", self.line(30).strip())[1])
        self.slcan = self.line(30).split(": ", 1)[1].strip()

    def cpu(self) -> float:
        with open(f"/proc/{self.proc.pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / TICK


def report(name: str, frames: int, seconds: float, lost: int, hub_cpu: float | None = None, note: str = "") -> None:
    cpu = f", hub CPU {hub_cpu / max(frames, 1) * 1e6:5.1f} µs/frame" if hub_cpu is not None else ""
    print(f"  {name:<64} {frames / seconds:>9,.0f} frames/s  ({frames} frames, {lost} lost{cpu}){note}")


def stock_pair(hub: HubProcess, both: bool) -> None:
    n = N_STOCK
    a = Child("-c", STOCK_PEER, str(hub.port), "100", "18FF0001", str(n), str(n if both else 0))
    b = Child("-c", STOCK_PEER, str(hub.port), "18FF0001", "100", str(n if both else 0), str(n))
    try:
        a.json(), b.json()
        cpu0 = hub.cpu()
        b.go()
        a.go()
        ra, rb = a.json(), b.json()
        cpu = hub.cpu() - cpu0
        if both:
            start = min(ra["send_start"], rb["send_start"])
            end = max(ra["last"] or start, rb["last"] or start)
            got = ra["received"] + rb["received"]
            report("stock socketcand <-> stock socketcand, both ways at once", got, end - start, 2 * n - got, cpu,
                   "" if ra["order"] and rb["order"] else "  ORDER BROKEN")
        else:
            report("stock socketcand -> stock socketcand (end to end)", rb["received"],
                   (rb["last"] or ra["send_end"]) - ra["send_start"], n - rb["received"], cpu,
                   "" if rb["order"] else "  ORDER BROKEN")
            report("  of which the stock sender alone", n, ra["send_end"] - ra["send_start"], 0)
    finally:
        a.close()
        b.close()


def bus_limit(bitrate: int, data_bitrate: int) -> float:
    """Frames/s a real bus carries back to back: the bench's 64-byte FD frame (BRS), exact stuffing, + intermission."""
    import can

    from harness.bus.timing import FrameTiming

    timing = FrameTiming(bitrate, data_bitrate)
    message = can.Message(arbitration_id=0x100, is_extended_id=False, is_fd=True, bitrate_switch=True,
                          data=bytes(4) + bytes(range(60)))
    return 1e9 / (timing.duration_ns(message) + 3 * 1e9 / bitrate)


def plugin_pair(hub: HubProcess, kind: str) -> None:
    n = N_PLUGIN
    a = Child("-c", PLUGIN_PEER, str(hub.port), "100", "101", str(n), "0", kind)
    b = Child("-c", PLUGIN_PEER, str(hub.port), "101", "100", "0", str(n), kind)
    try:
        a.json(), b.json()
        cpu0 = hub.cpu()
        b.go()
        a.go()
        ra, rb = a.json(), b.json()
        cpu = hub.cpu() - cpu0
        seconds = (rb["last"] or ra["send_end"]) - ra["send_start"]
        rate = rb["received"] / seconds
        if kind == "fd":
            limits = ", ".join(f"{rate / bus_limit(nominal, data):.1f}x a {nominal // 10**6} M/{data // 10**6} M bus"
                               for nominal, data in ((1_000_000, 2_000_000), (1_000_000, 5_000_000)))
            name = "righub -> righub, 64-byte FD frames with BRS (end to end)"
        else:
            limits, name = "", "righub -> righub, 8-byte classic frames (end to end)"
        report(name, rb["received"], seconds, n - rb["received"], cpu,
               ("" if rb["order"] else "  ORDER OR FLAGS BROKEN") + (f"  [{limits}]" if limits else ""))
        report("  of which the righub sender alone", n, ra["send_end"] - ra["send_start"], 0)
    finally:
        a.close()
        b.close()


def raw_pair(hub: HubProcess) -> None:
    n = N_RAW
    rx = Child("-c", RAW_PEER, str(hub.port), "rx", str(n))
    tx = Child("-c", RAW_PEER, str(hub.port), "tx", str(n))
    try:
        rx.json(), tx.json()
        cpu0 = hub.cpu()
        rx.go()
        tx.go()
        rt, rr = tx.json(), rx.json()
        cpu = hub.cpu() - cpu0
        report("raw protocol client -> raw protocol client (the hub alone)", rr["received"],
               rr["last"] - rt["send_start"], n - rr["received"], cpu)
    finally:
        rx.close()
        tx.close()


def stock_ceilings() -> None:
    server = Child("-c", FAKE_SERVER, "blast", str(N_STOCK))
    try:
        port = server.json()["port"]
        client = Child("-c", STOCK_CLIENT, str(port), "recv", str(N_STOCK))
        r = client.json()
        report("stock socketcand client receiving from a fake server (no hub)", r["received"], r["seconds"],
               N_STOCK - r["received"])
        client.close()
    finally:
        server.close()
    server = Child("-c", FAKE_SERVER, "sink", str(N_STOCK))
    try:
        port = server.json()["port"]
        client = Child("-c", STOCK_CLIENT, str(port), "send", str(N_STOCK))
        r = client.json()
        s = server.json()
        report("stock socketcand client sending to a fake server (no hub)", N_STOCK, r["seconds"],
               N_STOCK - s["received"])
        client.close()
    finally:
        server.close()


def slcan_runs(hub: HubProcess) -> None:
    import can

    n = N_SLCAN
    sl = can.Bus(interface="slcan", channel=hub.slcan, sleep_after_open=0, bitrate=1000000)
    try:
        # slcan (this process) -> stock socketcand (child)
        peer = Child("-c", STOCK_PEER, str(hub.port), "7FF", "123", "0", str(n))
        peer.json()
        peer.go()
        time.sleep(0.2)
        cpu0 = hub.cpu()
        t0 = time.time()
        for seq in range(n):
            sl.send(can.Message(arbitration_id=0x123, is_extended_id=False,
                                data=seq.to_bytes(4, "big") + b"\xbe\xef" + (seq & 0xFFFF).to_bytes(2, "big")))
        t1 = time.time()
        r = peer.json()
        cpu = hub.cpu() - cpu0
        report("stock slcan -> stock socketcand", r["received"], (r["last"] or t1) - t0, n - r["received"], cpu)
        report("  of which the stock slcan sender alone", n, t1 - t0, 0)
        peer.close()
        # stock socketcand (child) -> slcan (this process)
        peer = Child("-c", STOCK_PEER, str(hub.port), "124", "7FF", str(n), "0")
        peer.json()
        cpu0 = hub.cpu()
        peer.go()
        count, t_first, t_last = 0, None, None
        deadline = time.monotonic() + 120
        while count < n and time.monotonic() < deadline:
            m = sl.recv(2.0)
            if m is None:
                if t_first is not None:
                    break
                continue
            if m.arbitration_id == 0x124:
                count += 1
                t_last = time.time()
                t_first = t_first or t_last
        r = peer.json()
        cpu = hub.cpu() - cpu0
        report("stock socketcand -> stock slcan", count, t_last - r["send_start"], n - count, cpu)
        peer.close()
    finally:
        sl.shutdown()


def main() -> None:
    print(f"hub throughput (hub, senders and receivers in separate processes; {os.cpu_count()} CPUs)")
    hub = HubProcess()
    try:
        stock_pair(hub, both=False)
        stock_pair(hub, both=True)
        plugin_pair(hub, "fd")
        plugin_pair(hub, "classic")
        raw_pair(hub)
        stock_ceilings()
        slcan_runs(hub)
    finally:
        hub.proc.terminate()
        _, err = hub.proc.communicate(timeout=10)
        for line in err.strip().splitlines():
            print(f"  [hub] {line}")


if __name__ == "__main__":
    main()
