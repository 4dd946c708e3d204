"""Random frames and bytes into everything that decodes what arrives from a bus or a socket (property-based, with
hypothesis): the bus contract's codecs and E2E checker, the rig's event assembler, the production node's receive
path, and the hub's socketcand and SLCAN parsers. Whatever arrives is decoded, refused or counted — never a crash."""
from __future__ import annotations

import os
import socket
import time

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from buscontract.codec import CodecError, codecs_for
from buscontract.e2e import E2EChecker, FrameStatus
from buscontract.events import EventAssembler
from buscontract.socketcand_wire import take_elements
from buscontract.sync import SyncConvention
from harness.bus.direct import DirectChannel
from harness.hub.socketcand import FD_LENGTHS, SocketcandEndpoint, parse_send, parse_sendfd

CONTRACT = "tendril"
CODECS = codecs_for(CONTRACT)
IDS = sorted(codec.frame_id for codec in CODECS.values())
FAST = settings(max_examples=150, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])

payloads = st.binary(min_size=0, max_size=64)
frame_ids = st.one_of(st.sampled_from(IDS), st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF))


def _right_length(codec):
    return st.binary(min_size=codec.message.length, max_size=codec.message.length)


@FAST
@given(st.sampled_from(sorted(CODECS)), st.data())
def test_codecs_decode_or_refuse_any_payload(name, data):
    codec = CODECS[name]
    payload = data.draw(st.one_of(payloads, _right_length(codec)))
    try:
        values = codec.decode(payload)
    except CodecError:
        assert len(payload) != codec.message.length   # only a frame of the wrong length is refused
        return
    assert len(values) == len(codec.signal_names)
    assert set(codec.decode_dict(payload)) == set(codec.signal_names)


@FAST
@given(st.sampled_from(sorted(name for name, c in CODECS.items() if E2EChecker(c).layout.crc_index is not None)),
       st.lists(payloads, min_size=1, max_size=20))
def test_the_e2e_checker_gives_every_frame_a_status(name, frames):
    checker = E2EChecker(CODECS[name])
    for payload in frames:
        check = checker.check(payload)
        assert isinstance(check.status, FrameStatus) and check.lost >= 0
        if len(payload) != CODECS[name].message.length:
            assert check.status is FrameStatus.WRONG_LENGTH and not check.usable


@FAST
@given(st.lists(st.tuples(frame_ids, payloads), max_size=40))
def test_the_rigs_event_assembler_takes_any_frames(frames):
    assembler = EventAssembler(CONTRACT)
    for frame_id, payload in frames:
        assembler.feed(frame_id, payload)
    for event in assembler.events:
        assert event.detector is not None


@FAST
@given(payloads)
def test_sync_and_heartbeat_decoding_refuse_bad_lengths(payload):
    convention = SyncConvention.for_robot(CONTRACT)
    for decode in (convention.decode_sync, convention.decode_heartbeat, convention.decode_version):
        try:
            decode(payload)
        except CodecError:
            pass


@pytest.fixture(scope="module")
def continuum_node():
    from contact.continuum import ContinuumNode

    channel = DirectChannel()
    rig, node_bus = channel.attach("rig"), channel.attach("dut")
    node = ContinuumNode(node_bus, None, "tuned-static")
    yield node, rig
    channel.close()


@settings(max_examples=80, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(st.tuples(frame_ids, payloads, st.booleans()), max_size=8), min_size=1, max_size=12))
def test_the_continuum_node_counts_what_it_cannot_use(continuum_node, steps):
    """Random frames, some on the contract's ids (SYNC, sensor frames, goals), step after step: the node steps on,
    and every sensor frame it receives is counted under its status."""
    node, rig = continuum_node
    sync = SyncConvention.for_robot(CONTRACT)
    sensor_ids = set(node.checkers)
    before = sum(node.frames.values())
    sent_sensor = 0
    for n, frames in enumerate(steps):
        rig.send(can.Message(arbitration_id=sync.sync.frame_id, data=sync.encode_sync(n % 16, n * 1_000_000),
                             is_extended_id=False))
        for frame_id, payload, fd in frames:
            rig.send(can.Message(arbitration_id=frame_id, data=payload, is_fd=fd or len(payload) > 8,
                                 is_extended_id=frame_id > 0x7FF, check=False))
            sent_sensor += frame_id in sensor_ids
        node.step(n * 1_000_000)
        rig.drain()
    assert sum(node.frames.values()) - before == sent_sensor


tokens = st.lists(st.one_of(st.binary(max_size=10), st.sampled_from([b"1", b"8", b"64", b"123", b"1FFFFFFF", b"00",
                                                                     b"FF", b"01", b"-1", b"+1", b"1_0", b"g"])),
                  max_size=70)


@FAST
@given(tokens)
def test_socketcand_send_elements_parse_or_refuse(rest):
    for parse, word in ((parse_send, b"send"), (parse_sendfd, b"sendfd")):
        message = parse([word, *rest], 1.0, "c")
        if message is None:
            continue
        limit = 0x1FFFFFFF if message.is_extended_id else 0x7FF
        assert 0 <= message.arbitration_id <= limit
        assert len(message.data) == message.dlc
        assert message.dlc <= 8 if word == b"send" else message.dlc in FD_LENGTHS


@FAST
@given(st.lists(st.binary(max_size=80), max_size=20), st.integers(8, 600))
def test_the_element_splitter_keeps_the_buffer_bounded(chunks, limit):
    buffer = bytearray()
    for chunk in chunks:
        buffer += chunk
        elements, overlong = take_elements(buffer, limit)
        assert len(buffer) <= limit
        assert all(isinstance(token, bytes) for element in elements for token in element)
        assert not overlong or not buffer


@settings(max_examples=60, deadline=None, database=None)
@given(st.lists(st.one_of(st.binary(max_size=100),
                          st.sampled_from([b"< open c >", b"< rawmode >", b"< rawmode fd >", b"< send 123 2 1 2 >",
                                           b"< sendfd 10 12 01 " + b"00" * 12 + b" >", b"< echo >", b"<", b">"])),
                max_size=25))
def test_a_socketcand_client_sending_garbage_is_counted(chunks):
    ours, theirs = socket.socketpair()
    ours.setblocking(False)
    endpoint = SocketcandEndpoint(ours, "fuzz", "socketpair", max_buffer=1 << 16, grace=0.0)
    try:
        frames = []
        for chunk in chunks:
            theirs.sendall(chunk)
            while (got := endpoint.read(time.monotonic())):
                frames.extend(got)
        for message in frames:
            assert message.dlc == len(message.data)
        assert endpoint.stats.rejected >= 0
    finally:
        endpoint.close()
        theirs.close()


@pytest.fixture(scope="module")
def slcan_endpoint():
    from harness.hub.slcan import SlcanEndpoint

    endpoint = SlcanEndpoint("fuzz", max_buffer=1 << 20)
    client = os.open(endpoint.path, os.O_RDWR | os.O_NOCTTY)
    yield endpoint, client
    os.close(client)
    endpoint.close()


@settings(max_examples=100, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.one_of(st.binary(max_size=40),
                          st.sampled_from([b"O\r", b"C\r", b"L\r", b"S6\r", b"Z1\r", b"V\r", b"F\r", b"t1232ABCD\r",
                                           b"T1FFFFFFF0\r", b"r7FF0\r", b"t8000\r", b"d12340\r", b"\r"])),
                max_size=25))
def test_slcan_lines_are_frames_replies_or_counted_errors(slcan_endpoint, chunks):
    endpoint, client = slcan_endpoint
    for chunk in chunks:
        if chunk:
            os.write(client, chunk)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            frames = endpoint.read(time.monotonic())
            for message in frames or ():
                assert message.arbitration_id <= (0x1FFFFFFF if message.is_extended_id else 0x7FF)
                assert message.dlc <= 8 and (message.is_remote_frame or len(message.data) == message.dlc)
            if not frames:
                break
        endpoint.discard_pending()
