"""The compiled codec (buscontract._wire.Codec, from buscontract/wire/codec.c) against its reference, the Python
that buscontract/codec.py generates from the same layout, on messages hypothesis invents: Intel and Motorola
signals of 1–64 bits anywhere in classic and FD payloads, signed or not, IEEE floats, identity, integer and
linear conversions, with and without ranges and value tables, strict and clamped. For any values (in range, on
the limits, outside, NaN, infinities, ints past 2^53, numpy floats, strings) both give the same bytes, or raise
the same error with the same message; any payload decodes to the same values of the same Python types. The E2E
sender and checker are held to their Python references the same way."""
from __future__ import annotations

import math

import numpy as np
import pytest
from cantools.database.can import Message, Signal
from cantools.database.conversion import BaseConversion
from hypothesis import given, settings
from hypothesis import strategies as st

from buscontract.codec import CodecError, MessageCodec
from buscontract.e2e import E2EChecker, E2ESender

FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)


def _bit_positions(space: str, shift: int, length: int, size: int) -> set[tuple[int, int]]:
    """The payload bits (byte, bit) a field of the little or big space covers."""
    out = set()
    for i in range(length):
        p = shift + i
        out.add((p // 8 if space == "little" else size - 1 - p // 8, p % 8))
    return out


def _cantools_start(space: str, shift: int, length: int, size: int) -> int:
    if space == "little":
        return shift
    network_start = 8 * size - shift - length
    return 8 * (network_start // 8) + (7 - network_start % 8)


@st.composite
def messages(draw) -> Message:
    size = draw(st.sampled_from(FD_LENGTHS[1:]))
    used: set[tuple[int, int]] = set()
    signals = []
    for n in range(draw(st.integers(1, 6))):
        is_float = draw(st.booleans()) and size >= 4
        length = draw(st.sampled_from([32, 64] if size >= 8 else [32])) if is_float else \
            draw(st.integers(1, min(64, 8 * size)))
        space = draw(st.sampled_from(["little", "big"]))
        shift = draw(st.integers(0, 8 * size - length))
        bits = _bit_positions(space, shift, length, size)
        if bits & used:
            continue
        used |= bits
        is_signed = not is_float and draw(st.booleans())
        kind = draw(st.sampled_from(["identity", "integer", "linear"]))
        scale, offset = 1, 0
        if kind == "integer":
            scale, offset = draw(st.integers(1, 50)), draw(st.integers(-1000, 1000))
        elif kind == "linear":
            scale = draw(st.sampled_from([0.5, 0.01, 1e-3, 0.1, 2.5, -0.25, 1e-6, 3.0]))
            offset = draw(st.sampled_from([0.0, -40.0, 0.5, 1e3, -0.001]))
        choices = {draw(st.integers(0, 3)): "A"} if not is_float and draw(st.booleans()) else None
        bounded = draw(st.booleans())
        minimum = maximum = None
        if bounded:
            a, b = sorted(draw(st.floats(-1e6, 1e6, allow_nan=False)) + 0.0 for _ in range(2))
            minimum, maximum = (a, b) if is_float or kind == "linear" else (math.floor(a), math.ceil(b))
        conversion = BaseConversion.factory(scale=scale, offset=offset, choices=choices, is_float=is_float)
        byte_order = "little_endian" if space == "little" else "big_endian"
        signals.append(Signal(f"S{n}", _cantools_start(space, shift, length, size), length, byte_order, is_signed,
                              conversion=conversion, minimum=minimum, maximum=maximum))
    return Message(0x123, "Fuzzed", size, signals, is_fd=size > 8, strict=False)


def _value(draw, signal: Signal):
    low = signal.minimum if signal.minimum is not None else -1e4
    high = signal.maximum if signal.maximum is not None else 1e4
    return draw(st.one_of(
        st.floats(low, high) if low < high else st.just(low),
        st.sampled_from([low, high, low - 1e-9, high + 1e-9, 0.0, -0.0, 0.5, 1.5, 2.5, -2.5]),
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-2**70, 2**70), st.integers(-300, 300),
        st.builds(np.float64, st.floats(-1e3, 1e3)),
        st.sampled_from(["x", None, True]),
    ))


def _outcome(call, *args):
    try:
        result = call(*args)
    except (CodecError, TypeError, ValueError, OverflowError) as error:
        return ("raised", type(error).__name__, str(error))
    return ("ok", repr(result))


@settings(max_examples=1500, deadline=None)
@given(messages(), st.booleans(), st.data())
def test_encode_and_decode_equal_the_reference(message, strict, data):
    codec = MessageCodec(message, strict)
    values = [_value(data.draw, s) for s in message.signals]
    reference_encode, reference_encode_raw, reference_decode, reference_decode_raw = codec.reference
    assert _outcome(codec.encode, values) == _outcome(reference_encode, values)
    raws = [data.draw(st.one_of(st.integers(-2**64, 2**64), st.integers(-40, 40), st.floats(), st.just(1.0)))
            for _ in message.signals]
    assert _outcome(codec.encode_raw, raws) == _outcome(reference_encode_raw, raws)
    payload = data.draw(st.one_of(st.binary(min_size=message.length, max_size=message.length),
                                  st.sampled_from([bytes(message.length), b"\xff" * message.length]),
                                  st.binary(max_size=65)))
    assert _outcome(codec.decode, payload) == _outcome(reference_decode, payload)
    assert _outcome(codec.decode_raw, payload) == _outcome(reference_decode_raw, payload)


@pytest.mark.parametrize("name", ["MotorCommand", "TendonLengths", "TendonTensions"])
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_e2e_sender_and_checker_equal_the_reference(name, data):
    from buscontract.codec import codecs_for
    codec = codecs_for("tendril")[name]
    compiled, reference, framer = E2ESender(codec), E2ESender(codec), E2ESender(codec)
    checker, reference_checker = E2EChecker(codec), E2EChecker(codec)
    for _ in range(data.draw(st.integers(1, 20))):
        values = [data.draw(st.one_of(st.floats(-1.0, 1.0), st.floats(), st.integers(-5, 5)))
                  for _ in compiled.data_signals]
        assert _outcome(compiled.encode, values) == _outcome(reference.reference_encode, values)
        assert compiled.counter == reference.counter
        # a good frame (its counter moving on, or not), or any bytes
        payload = data.draw(st.one_of(st.builds(lambda: framer.reference_encode([0.0] * len(values))),
                                      st.binary(max_size=9)))
        if data.draw(st.booleans()):
            framer.counter = (framer.counter - 1) % 16   # a repeated or skipped counter next time
        assert checker.check(payload) == reference_checker.reference_check(payload)
        assert checker.last_counter == reference_checker.last_counter
