"""The compiled BLF writer (harness._blf, from harness/kernel/blf.c) writes the file python-can 4.6.1's
can.io.BLFWriter writes, byte for byte, for every sequence hypothesis draws — classic, remote, error and FD frames
(BRS, ESI), 11- and 29-bit ids, random payloads, the channels the rig passes (None, ints, names), timestamps of the
rig's virtual clock in ns steps, 0 to several thousand frames so that 128 KiB containers overflow and objects
straddle them — and can.BLFReader reads the frames back; the Recorder writes through it; what python-can refuses
it refuses with the same exception, leaving the same file; a path it cannot open or write is an OSError naming it."""
from __future__ import annotations

import random
import struct
import tempfile
from pathlib import Path

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from buscontract.sync import EPOCH_UNIX_NS
from harness import _blf
from harness.bus.faults import build_bus_faults
from harness.bus.network import LockstepNetwork
from harness.bus.recorder import BLF_COMPRESSION_LEVEL, REALTIME_BLF_CONTAINER, Recorder
from harness.bus.vtime import timestamp_of

FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
CHANNELS = (None, 0, 1, 3, "can0", "vcan1", "plant", "dut_12", "lockstep:dut", "x7\n", "ch٣")
KINDS = ("classic", "remote", "error", "fd")
MS = 1_000_000


# --- frames ------------------------------------------------------------------------------------------------------
def frame(kind: str, extended: bool, can_id: int, data: bytes, dlc: int, channel, is_rx: bool,
          brs: bool = False, esi: bool = False) -> dict:
    return dict(kind=kind, extended=extended, can_id=can_id, data=data, dlc=dlc, channel=channel, is_rx=is_rx,
                brs=brs, esi=esi)


@st.composite
def frames(draw) -> dict:
    kind = draw(st.sampled_from(KINDS))
    extended = draw(st.booleans())
    can_id = draw(st.integers(0, 0x1FFFFFFF if extended else 0x7FF))
    channel, is_rx = draw(st.sampled_from(CHANNELS)), draw(st.booleans())
    if kind == "fd":
        length = draw(st.sampled_from(FD_LENGTHS))
        data = draw(st.binary(min_size=length, max_size=length))
        return frame(kind, extended, can_id, data, length, channel, is_rx, draw(st.booleans()), draw(st.booleans()))
    dlc = draw(st.integers(0, 8))
    data = b"" if kind == "remote" or (kind == "error" and draw(st.booleans())) else \
        draw(st.binary(min_size=dlc, max_size=dlc))
    return frame(kind, extended, can_id, data, dlc, channel, is_rx)


def random_frame(rng: random.Random) -> dict:
    """A frame as the rig's buses carry them, mostly classic 8-byte data frames."""
    kind = rng.choices(KINDS, weights=(80, 4, 4, 12))[0]
    extended = rng.random() < 0.2
    can_id = rng.randrange(1 << 29 if extended else 1 << 11)
    channel, is_rx = rng.choice(CHANNELS[:5]), rng.random() < 0.9
    if kind == "fd":
        length = rng.choice(FD_LENGTHS)
        return frame(kind, extended, can_id, rng.randbytes(length), length, channel, is_rx,
                     rng.random() < 0.5, rng.random() < 0.1)
    dlc = 8 if rng.random() < 0.7 else rng.randrange(9)
    return frame(kind, extended, can_id, b"" if kind != "classic" else rng.randbytes(dlc), dlc, channel, is_rx)


def message(f: dict, timestamp: float) -> can.Message:
    return can.Message(timestamp=timestamp, arbitration_id=f["can_id"], is_extended_id=f["extended"],
                       is_remote_frame=f["kind"] == "remote", is_error_frame=f["kind"] == "error",
                       is_fd=f["kind"] == "fd", bitrate_switch=f["brs"], error_state_indicator=f["esi"],
                       is_rx=f["is_rx"], dlc=f["dlc"], data=f["data"], channel=f["channel"], check=False)


def timestamps(start_ns: int, steps: list[int], style: str) -> list[float]:
    """The rig's virtual clock in ns: (ns + EPOCH) / 1e9 as buscontract.sync computes it, or n*1e-3 + k*1e-9 on
    top of the epoch (a clock that sums floats), or a bare clock near 0 (SYSTEMTIME zeros)."""
    ns, out = start_ns, []
    for step in steps:
        ns += step
        if style == "rig":
            out.append(timestamp_of(ns))
        elif style == "sum":
            out.append(EPOCH_UNIX_NS / 1e9 + (ns // MS) * 1e-3 + (ns % MS) * 1e-9)
        else:
            out.append(ns / 1e9)
    return out


STEPS = st.one_of(st.just(MS), st.integers(0, 3), st.integers(0, 2 * MS), st.integers(0, 10**10))


@st.composite
def sequences(draw) -> list[can.Message]:
    """Hypothesis-drawn frames, then (often) a seeded bulk of up to 8000 rig-like frames behind them (from 2700 on,
    8-byte frames overflow a 128 KiB container)."""
    head = draw(st.lists(frames(), max_size=40))
    bulk = draw(st.one_of(st.just(0), st.integers(0, 3000), st.integers(2700, 8000)))
    rng = random.Random(draw(st.integers(0, 2**32)))
    bodies = head + [random_frame(rng) for _ in range(bulk)]
    steps = draw(st.lists(STEPS, min_size=len(head), max_size=len(head)))
    regular = rng.choice([MS, MS // 3, 1, 250_000])
    steps += [regular if rng.random() < 0.8 else rng.randrange(2 * MS) for _ in range(bulk)]
    start_ns = draw(st.one_of(st.integers(0, 10**15), st.just(0)))
    stamps = timestamps(start_ns, steps, draw(st.sampled_from(["rig", "rig", "sum", "bare"])))
    return [message(b, t) for b, t in zip(bodies, stamps)]


# --- writing both ------------------------------------------------------------------------------------------------
def python_can_bytes(directory: Path, messages, **options) -> bytes:
    writer = can.BLFWriter(str(directory / "python-can.blf"), **options)
    for m in messages:
        writer.on_message_received(m)
    writer.stop()
    return (directory / "python-can.blf").read_bytes()


def compiled_bytes(directory: Path, messages, **options) -> bytes:
    with _blf.BlfWriter(str(directory / "compiled.blf"), **options) as writer:
        for m in messages:
            writer.write_message(m)
    return (directory / "compiled.blf").read_bytes()


def fields(m: can.Message) -> tuple:
    """What write() takes for a message: (timestamp, arbitration_id, flags, dlc, data, channel)."""
    flags = ((_blf.EXTENDED if m.is_extended_id else 0) | (_blf.REMOTE if m.is_remote_frame else 0)
             | (0 if m.is_rx else _blf.TX) | (_blf.FD if m.is_fd else 0) | (_blf.BRS if m.bitrate_switch else 0)
             | (_blf.ESI if m.error_state_indicator else 0) | (_blf.ERROR if m.is_error_frame else 0))
    return m.timestamp, m.arbitration_id, flags, m.dlc, bytes(m.data), m.channel


def blf_channel(channel) -> int:
    """python-can's numbering as BLFReader gives it back (BLF channel - 1): None -> the writer's 1 -> 0."""
    number = can.util.channel2int(channel)
    return 0 if number is None else number


def read_data(m: can.Message) -> bytes:
    """The payload BLFReader gives back: an FD frame's bytes; a classic or error frame's 8-byte field cut to dlc;
    none for a remote frame (can.Message drops a remote frame's data)."""
    if m.is_remote_frame and not m.is_error_frame:
        return b""
    return bytes(m.data) if m.is_fd and not m.is_error_frame else bytes(m.data).ljust(8, b"\0")[:m.dlc]


def containers(blf: bytes) -> int:
    """The LOG_CONTAINER objects after the 144-byte file header."""
    position, count = 144, 0
    while position < len(blf):
        signature, _, _, size, kind = struct.unpack_from("<4sHHLL", blf, position)
        assert signature == b"LOBJ" and kind == 10
        position += size + size % 4
        count += 1
    return count


def assert_reads_back(path: Path, messages) -> None:
    read = list(can.BLFReader(str(path)))
    assert len(read) == len(messages)
    for got, sent in zip(read, messages):
        assert (got.arbitration_id, got.is_extended_id, got.is_error_frame, got.is_fd, got.dlc, bytes(got.data),
                got.channel) == (sent.arbitration_id, sent.is_extended_id, sent.is_error_frame, sent.is_fd,
                                 sent.dlc, read_data(sent), blf_channel(sent.channel))
        if not sent.is_error_frame:
            assert (got.is_remote_frame, got.is_rx) == (sent.is_remote_frame, sent.is_rx)
        if sent.is_fd:
            assert (got.bitrate_switch, got.error_state_indicator) == (sent.bitrate_switch,
                                                                        sent.error_state_indicator)
    if messages:
        # relative to the first frame, to the ns-resolution of the floats (the header keeps the start in ms)
        first_got, first_sent = read[0].timestamp, messages[0].timestamp
        for got, sent in zip(read, messages):
            if sent.timestamp >= messages[0].timestamp:
                assert got.timestamp - first_got == pytest.approx(sent.timestamp - first_sent, abs=2e-6)


# --- byte identity -----------------------------------------------------------------------------------------------
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(sequences())
def test_the_file_is_python_cans_byte_for_byte_and_reads_back(messages):
    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        expected = python_can_bytes(directory, messages)
        assert compiled_bytes(directory, messages) == expected
        assert_reads_back(directory / "compiled.blf", messages)
        with _blf.BlfWriter(str(directory / "fields.blf")) as writer:       # the per-frame and the bulk calls
            half = len(messages) // 2
            for m in messages[:half]:
                writer.write(*fields(m))
            assert writer.write_many(fields(m) for m in messages[half:]) == len(messages) - half
            assert writer.object_count == len(messages)
        assert (directory / "fields.blf").read_bytes() == expected


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(frames(), max_size=120), st.lists(STEPS, min_size=120, max_size=120),
       st.sampled_from([1, 40, 47, 48, 100, 115, 116, 117, 1000, 4096]), st.sampled_from([-1, 0, 1, 9]))
def test_small_containers_and_every_compression_level(bodies, steps, container, level):
    """Objects cut across many containers (python-can splits at exactly max_container_size), stored or deflated.
    Below the largest object (116 bytes, an FD frame) python-can's writer loses frames — one flush per frame,
    one at stop — and so does this one, to the byte."""
    messages = [message(b, t) for b, t in zip(bodies, timestamps(10**12, steps, "rig"))]
    options = dict(max_container_size=container, compression_level=level)
    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        assert compiled_bytes(directory, messages, **options) == python_can_bytes(directory, messages, **options)
        if container >= 116:
            assert_reads_back(directory / "compiled.blf", messages)


@settings(max_examples=1500, deadline=None)
@given(st.one_of(st.floats(0, 2.5e11), st.floats(631152000.0, 4102444800.0),
                 st.integers(631152000 * 16, 4102444800 * 16).map(lambda k: k / 16),   # exact ms ties: .0625
                 st.integers(631152000 * 1000, 4102444800 * 1000).map(lambda k: k / 1000 - 5e-7)),
       st.floats(0, 1e6))
def test_header_times_equal_for_any_timestamp(first, span):
    """SYSTEMTIME start (truncated to the ms) and stop (round(t, 3), ties to even, carried into the second, day,
    year) as datetime computes them; before 1990 zeros."""
    messages = [message(frame("classic", False, 1, b"", 0, None, True), t) for t in (first, first + span)]
    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        assert compiled_bytes(directory, messages) == python_can_bytes(directory, messages)


def test_a_realistic_mixed_run_is_python_cans(tmp_path):
    """Lockstep traffic — sensor frames, FD commands with BRS, remote requests, 29-bit ids, retransmissions after
    wire bit errors (error frames) — for 3 s of virtual time, recorded by the Recorder and by python-can's
    BLFWriter at the rig's compression level side by side: the same file, several containers long."""
    faults = build_bus_faults([{"kind": "bit_errors", "node": "plant", "rate": 2e-4}], {}, {"plant", "dut"}, 7)
    network = LockstepNetwork(data_bitrate=4_000_000, wire_faults=faults.wire)
    recorder = Recorder(tmp_path / "rig.blf")
    reference = can.BLFWriter(str(tmp_path / "python-can.blf"), compression_level=BLF_COMPRESSION_LEVEL)
    network.listeners += [recorder, reference]
    plant, dut = network.attach("plant"), network.attach("dut")
    rng = random.Random(3)
    for n in range(3000):
        network.advance(n * MS)
        for can_id in (0x200, 0x201, 0x202):
            plant.send(can.Message(arbitration_id=can_id, data=rng.randbytes(8), is_extended_id=False))
        if n % 10 == 0:
            dut.send(can.Message(arbitration_id=0x18FF0010, data=rng.randbytes(64), is_fd=True, bitrate_switch=True,
                                 is_extended_id=True))
        if n % 97 == 0:
            dut.send(can.Message(arbitration_id=0x300, is_remote_frame=True, dlc=4, is_extended_id=False))
        plant.drain(), dut.drain()
    network.advance(3001 * MS)
    recorder.close()
    reference.stop()
    written = (tmp_path / "rig.blf").read_bytes()
    assert isinstance(recorder.frames, int) and recorder.frames > 9000
    assert written == (tmp_path / "python-can.blf").read_bytes()
    assert containers(written) >= 3
    kinds = [(m.is_error_frame, m.is_fd, m.is_remote_frame) for m in can.BLFReader(str(tmp_path / "rig.blf"))]
    assert len(kinds) == recorder.frames and {(True, False, False), (False, True, False), (False, False, True)} <= set(kinds)


def test_the_recorder_writes_hub_frames_as_python_can(tmp_path):
    """Hub-style frames: channel names, wall-clock timestamps, frames sent (is_rx False)."""
    rng = random.Random(11)
    t = 1_767_225_600.123456
    messages = []
    for _ in range(5000):
        t += rng.random() * 1e-3
        body = random_frame(rng)
        body["channel"] = rng.choice(["can0", "can1", "vcan0", "righub", None])
        messages.append(message(body, t))
    recorder = Recorder(tmp_path / "hub.blf")
    assert isinstance(recorder._writer, _blf.BlfWriter)
    for m in messages:
        recorder(m)
    recorder.close()
    assert (tmp_path / "hub.blf").read_bytes() == python_can_bytes(tmp_path, messages,
                                                                   compression_level=BLF_COMPRESSION_LEVEL)
    realtime = Recorder(tmp_path / "realtime.blf", REALTIME_BLF_CONTAINER)     # a real-time run's smaller containers
    for m in messages:
        realtime(m)
    realtime.close()
    assert (tmp_path / "realtime.blf").read_bytes() == python_can_bytes(
        tmp_path, messages, compression_level=BLF_COMPRESSION_LEVEL, max_container_size=REALTIME_BLF_CONTAINER)


# --- the edges python-can has --------------------------------------------------------------------------------------
def odd_messages() -> list[can.Message]:
    """Frames python-can's writer accepts or refuses in its own way; each is written or refused by both alike."""
    base = dict(arbitration_id=0x123, is_extended_id=False, check=False)
    t = 946_684_800.0
    out = [
        can.Message(timestamp=t, data=bytes(range(20)), **base),                      # classic: truncated to 8
        can.Message(timestamp=t + 1, dlc=3, data=bytes(8), **base),                   # dlc != len(data)
        can.Message(timestamp=t + 2, dlc=15, data=b"", **base),
        can.Message(timestamp=t + 2, dlc=300, data=b"", **base),                      # struct.error
        can.Message(timestamp=t + 2, dlc=-1, data=b"", **base),
        can.Message(timestamp=t + 3, is_fd=True, dlc=10, data=bytes(range(10)), **base),  # len2dlc(10) = 9
        can.Message(timestamp=t + 3, is_fd=True, dlc=100, data=bytes(70), **base),    # data cut to 64, dlc 15
        can.Message(timestamp=t + 3, is_fd=True, dlc=8, data=bytes(300), **base),     # valid bytes > 255
        can.Message(timestamp=t + 4, is_error_frame=True, is_fd=True, dlc=12, data=bytes(range(12)), **base),
        can.Message(timestamp=t + 5, arbitration_id=1 << 32, check=False),
        can.Message(timestamp=t + 5, arbitration_id=0x80000001, is_extended_id=True, check=False),
        can.Message(timestamp=t + 5, arbitration_id=-1, check=False),
        can.Message(timestamp=t + 5, arbitration_id=3.0, check=False),
        can.Message(timestamp=t + 6, channel=True, **base),                           # an int: 2
        can.Message(timestamp=t + 6, channel=-1, **base),                             # 0
        can.Message(timestamp=t + 6, channel=65534, **base),                          # 65535
        can.Message(timestamp=t + 6, channel=65535, **base),                          # struct.error
        can.Message(timestamp=t + 6, channel=10**30, **base),
        can.Message(timestamp=t + 6, channel="a\nb1", **base),                        # no match: default
        can.Message(timestamp=t + 6, channel="b1\n\n", **base),
        can.Message(timestamp=t + 6, channel="can007", **base),
        can.Message(timestamp=t + 6, channel="9" * 5000, **base),                     # int()'s digit limit
        can.Message(timestamp=t + 6, channel=1.0, **base),                            # neither: default
        can.Message(timestamp=t + 6, channel=b"can5", **base),
        can.Message(timestamp=t - 10, **base),                                        # before the start: 0 ns
        can.Message(timestamp=float("nan"), **base),                                  # ValueError, stop = nan
        can.Message(timestamp=t + 7, **base),
        can.Message(timestamp=None, **base),                                          # the last timestamp
        can.Message(timestamp=float("inf"), **base),
        can.Message(timestamp=-float("inf"), **base),
        can.Message(timestamp=t + 1e11, **base),                                      # ns beyond "Q"
        can.Message(timestamp=t + 8, data=[1, 2, 3], **base),
        can.Message(timestamp=7, **base),                                             # an int timestamp
    ]
    out[-2].data = [1, 2, 3]            # not a bytearray: bytes() of it
    return out


def feed(write, messages) -> list:
    outcome = []
    for m in messages:
        try:
            write(m)
            outcome.append(None)
        except Exception as error:      # noqa: BLE001 - the point is which one
            outcome.append(type(error))
    return outcome


def close_both(reference, compiled) -> tuple:
    try:
        reference.stop()
        expected = None
    except Exception as error:          # noqa: BLE001
        expected = type(error)
        reference.file.close()          # python-can leaves its file open then: what reaches the disk is this
    try:
        compiled.close()
        got = None
    except Exception as error:          # noqa: BLE001
        got = type(error)
    return expected, got


@pytest.mark.parametrize("first", [None, float("nan"), float("inf"), 946_684_800.5, 1e17, 3e11, 5.0, 1e300])
def test_odd_frames_are_written_or_refused_as_python_can_does(tmp_path, first):
    messages = odd_messages()
    if first is not None:       # the first frame sets the start; the last the stop (a header time may fail)
        messages = [can.Message(timestamp=first, arbitration_id=1, check=False)] + messages
        messages.append(can.Message(timestamp=first, arbitration_id=2, check=False))
    reference = can.BLFWriter(str(tmp_path / "python-can.blf"), channel=1)
    compiled = _blf.BlfWriter(str(tmp_path / "compiled.blf"))
    assert feed(compiled.write_message, messages) == feed(reference.on_message_received, messages)
    expected, got = close_both(reference, compiled)
    assert got == expected
    assert (tmp_path / "compiled.blf").read_bytes() == (tmp_path / "python-can.blf").read_bytes()


def test_messages_of_any_class_are_read_as_python_can_reads_them(tmp_path):
    """write_message reads can.Message's slots directly while the class is unchanged: a subclass, a property
    added to the class between frames, an object that is not a can.Message at all are read like getattr does."""
    class Tagged(can.Message):
        __slots__ = ("tag",)

    class Plain:                        # attributes in a __dict__, not slots
        def __init__(self, **fields):
            message = can.Message(**fields, check=False)
            self.__dict__.update({name: getattr(message, name) for name in can.Message.__slots__
                                  if not name.startswith("_")})

    batches = [[can.Message(timestamp=start + n * 1e-3, arbitration_id=n, data=bytes([n] * 8), is_extended_id=False)
                for n in range(3)] + [Tagged(timestamp=start + 0.01, arbitration_id=0x77, data=b"ab", dlc=2),
                                      Plain(timestamp=start + 0.02, arbitration_id=0x78, data=b"xyz", channel="can2")]
               for start in (946_684_800, 946_684_801, 946_684_802)]
    reference = can.BLFWriter(str(tmp_path / "python-can.blf"))
    compiled = _blf.BlfWriter(str(tmp_path / "compiled.blf"))
    for round_, batch in enumerate(batches):
        if round_ == 1:
            Tagged.dlc = property(lambda self: 1)                # a changed class: its new version is seen
        if round_ == 2:
            Tagged.is_rx = False
        for m in batch:
            reference.on_message_received(m)
            compiled.write_message(m)
    reference.stop()
    compiled.close()
    assert (tmp_path / "compiled.blf").read_bytes() == (tmp_path / "python-can.blf").read_bytes()
    read = list(can.BLFReader(str(tmp_path / "compiled.blf")))
    assert [(m.dlc, m.is_rx) for m in read[3::5]] == [(2, True), (1, True), (1, False)]


def test_field_errors_are_struct_errors_and_change_nothing(tmp_path):
    with _blf.BlfWriter(tmp_path / "x.blf", channel=70000) as writer:
        with pytest.raises(struct.error):
            writer.write(1.0, 1, 0, 0, b"")                       # the default channel does not fit: as python-can
        writer.write(1.0, 1, 0, 0, b"", "can3")
        with pytest.raises(ValueError, match="flags"):
            writer.write(1.0, 1, 1 << 9, 0, b"")
        with pytest.raises(TypeError):
            writer.write(1.0, 1, 0, 0)
        assert writer.object_count == 1 and writer.channel == 70000
    assert writer.closed
    with pytest.raises(ValueError, match="closed"):
        writer.write(2.0, 1, 0, 0, b"")
    writer.close()                                                # idempotent


# --- paths -----------------------------------------------------------------------------------------------------------
def test_a_path_it_cannot_open_is_an_oserror_naming_it(tmp_path):
    missing = tmp_path / "no" / "such" / "run.blf"
    with pytest.raises(FileNotFoundError, match="no/such/run.blf"):
        _blf.BlfWriter(missing)
    (tmp_path / "dir.blf").mkdir()
    with pytest.raises(IsADirectoryError, match="dir.blf"):
        Recorder(tmp_path / "dir.blf")


def test_a_write_that_fails_is_an_oserror_naming_the_path():
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    writer = _blf.BlfWriter("/dev/full")
    with pytest.raises(OSError, match="/dev/full") as failure:
        for n in range(20_000):
            writer.write(946_684_800 + n * 1e-3, n & 0x7FF, 0, 8, n.to_bytes(8, "little"))
        writer.close()
    assert failure.value.errno == 28        # ENOSPC
    try:
        writer.close()                      # a failed close still closes the file
    except OSError:
        pass
    assert writer.closed


@given(st.lists(st.tuples(st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF), st.integers(0, 63),
                          st.sampled_from([0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64]),
                          st.integers(0, 5_000_000)), max_size=60))
@settings(max_examples=60, deadline=None)
def test_the_diag_channel_records_frames_as_python_can_records_their_messages(frames_sent):
    """A frame sent on the diag channel through the frame-level API is logged (Recorder.record_frame, no
    can.Message) exactly as python-can's BLFWriter logs the message the channel delivers, whatever its flags."""
    from buscontract.frames import frame_message
    from harness.bus.direct import DirectChannel

    with tempfile.TemporaryDirectory() as name:
        directory = Path(name)
        channel = DirectChannel(channel=2)
        recorder = Recorder(directory / "rig.blf")
        reference = can.BLFWriter(str(directory / "python-can.blf"), compression_level=BLF_COMPRESSION_LEVEL)
        channel.listeners += [recorder, reference]
        sender, receiver = channel.attach("dut"), channel.attach("monitor")
        expected = []
        for short_id, long_id, flags, length, advance_ns in frames_sent:
            arbitration_id = long_id if flags & 1 else short_id
            data = bytes(range(length)) if flags & 4 else bytes(range(min(length, 8)))
            channel.now_ns += advance_ns
            if advance_ns % 2:
                sender.send(frame_message(arbitration_id, data, flags & 31))
            else:
                sender.send_frame(arbitration_id, data, flags & 31)
            expected.append((arbitration_id, flags & (1 | 4 | 8), b"" if flags & 2 else data))
        assert receiver.drain_frames() == expected
        channel.close()
        recorder.close()
        reference.stop()
        assert recorder.frames == len(frames_sent)
        assert (directory / "rig.blf").read_bytes() == (directory / "python-can.blf").read_bytes()
