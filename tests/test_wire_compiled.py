"""The compiled frame lengths (buscontract._wire, from buscontract/wire/wire.c) equal the Python reference
(buscontract.frame_bits) and the naive bit-by-bit oracle (tests/can_wire_oracle.py) for every frame hypothesis
draws — classic and FD, 11- and 29-bit ids, payloads biased to the all-0/all-1 bytes that stuff the most — and
refuse what the reference refuses."""
from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import can_wire_oracle as oracle
from buscontract import _wire, frame_bits

STUFFY = st.one_of(st.sampled_from([0x00, 0xFF, 0x0F, 0xF0, 0x1F, 0x83]), st.integers(0, 255))
ids = st.booleans().flatmap(lambda extended: st.tuples(st.just(extended),
                                                       st.integers(0, (1 << (29 if extended else 11)) - 1)))


def payload(lengths) -> st.SearchStrategy[bytes]:
    return st.sampled_from(lengths).flatmap(lambda n: st.lists(STUFFY, min_size=n, max_size=n).map(bytes))


@settings(max_examples=3000, deadline=None)
@given(ids, payload(range(9)))
def test_classic_lengths_equal_the_reference_and_the_oracle(frame_id, data):
    extended, can_id = frame_id
    bits = _wire.classic_frame_bits(can_id, data, extended)
    assert bits == frame_bits.classic_frame_bits(can_id, data, extended)
    assert bits == oracle.frame_bits(can_id, data, extended)


@settings(max_examples=3000, deadline=None)
@given(ids, payload(frame_bits.FD_LENGTHS), st.booleans())
def test_fd_lengths_equal_the_reference_and_the_oracle(frame_id, data, brs):
    extended, can_id = frame_id
    nominal, data_phase = _wire.fd_frame_bits(can_id, data, extended, brs)
    reference = frame_bits.fd_frame_bits(can_id, data, extended, brs)
    assert (nominal, data_phase) == (reference.nominal, reference.data)
    # the oracle counts a frame without BRS all at the nominal rate
    expected = oracle.fd_phase_bits(can_id, data, extended, brs)
    assert (nominal, data_phase) == expected if brs else (nominal + data_phase, 0) == expected


@pytest.mark.parametrize("call, fragment", [
    (lambda: _wire.classic_frame_bits(0x800, b"", False), "11-bit"),
    (lambda: _wire.classic_frame_bits(1 << 29, b"", True), "29-bit"),
    (lambda: _wire.classic_frame_bits(0x10, bytes(9), False), "at most 8"),
    (lambda: _wire.fd_frame_bits(0x10, bytes(9), False, True), "FD payload"),
    (lambda: _wire.fd_frame_bits(0x800, bytes(8), False, True), "11-bit"),
    (lambda: _wire.classic_frame_bits(1 << 40, b"", True), "32 bits"),
])
def test_what_the_reference_refuses_is_refused(call, fragment):
    with pytest.raises(ValueError, match=fragment):
        call()


def test_wrong_types_are_type_errors():
    with pytest.raises(TypeError):
        _wire.classic_frame_bits(0x10, "text", False)
    with pytest.raises((TypeError, OverflowError)):
        _wire.classic_frame_bits(-1, b"", False)
