"""Benchmark: µs per encode + decode of the compiled codecs (buscontract/wire/codec.c) against their generated-Python
reference and cantools, for the Tendril's sensor and command frames, and the E2E sender and checker (prints
figures; no asserts). Run: .venv/bin/python bench/bench_codec.py"""

from __future__ import annotations

import timeit

from buscontract.codec import MessageCodec
from buscontract.contract import load_database
from buscontract import _wire
from buscontract.e2e import E2EChecker, E2ESender
from buscontract.frame_bits import classic_frame_bits

MESSAGES = ("TendonLengths", "TendonTensions", "MotorPositions", "MotorCommand", "TensionCommand", "Sync")
NUMBER = 20_000
REPEAT = 5


def per_call_us(function, number: int = NUMBER) -> float:
    """Best of REPEAT runs, µs per call."""
    return min(timeit.repeat(function, number=number, repeat=REPEAT)) / number * 1e6


def typical_values(message) -> tuple[float, ...]:
    """A mid-range value for each signal (counters and checksums mid-range too)."""
    return tuple(s.minimum + 0.37 * (s.maximum - s.minimum) if s.scale != 1 else int((s.minimum + s.maximum) // 3)
                 for s in message.signals)


def bench_message(message) -> dict[str, float]:
    strict, clamped = MessageCodec(message), MessageCodec(message, strict=False)
    values = typical_values(message)
    named = dict(zip(strict.signal_names, values))
    data = strict.encode(values)
    reference_encode, _, reference_decode, _ = strict.reference
    return {
        "compiled strict": per_call_us(lambda: strict.decode(strict.encode(values))),
        "Python reference": per_call_us(lambda: reference_decode(reference_encode(values))),
        "compiled clamped": per_call_us(lambda: clamped.decode(clamped.encode(values))),
        "  encode": per_call_us(lambda: strict.encode(values)),
        "  decode": per_call_us(lambda: strict.decode(data)),
        "cantools strict": per_call_us(lambda: message.decode(message.encode(named)), NUMBER // 4),
        "cantools strict=False": per_call_us(
            lambda: message.decode(message.encode(named, strict=False)), NUMBER // 4),
    }


def main() -> None:
    database = load_database("tendril")
    columns = None
    for name in MESSAGES:
        figures = bench_message(database.get_message_by_name(name))
        if columns is None:
            columns = list(figures)
            print(f"{'µs per encode+decode':<22}" + "".join(f"{c:>23}" for c in columns))
        ratio = figures["cantools strict"] / figures["compiled strict"]
        print(f"{name:<22}" + "".join(f"{figures[c]:>23.2f}" for c in columns) + f"   ({ratio:.1f}× faster)")
    command = database.get_message_by_name("MotorCommand")
    sender = E2ESender(MessageCodec(command))
    command_values = (0.01, -0.02, 0.0)
    print(f"\nE2ESender.encode MotorCommand (counter + CRC-8): compiled "
          f"{per_call_us(lambda: sender.encode(command_values)):.2f} µs, Python reference "
          f"{per_call_us(lambda: sender.reference_encode(command_values)):.2f} µs")
    frame = sender.encode(command_values)
    checker = E2EChecker(sender.codec)
    print(f"E2EChecker.check MotorCommand: compiled {per_call_us(lambda: checker.check(frame)):.2f} µs, Python "
          f"reference {per_call_us(lambda: checker.reference_check(frame)):.2f} µs")
    print(f"exact frame length, 8 bytes (stuffing + CRC-15): compiled "
          f"{per_call_us(lambda: _wire.classic_frame_bits(0x100, frame, False)):.2f} µs, Python reference "
          f"{per_call_us(lambda: classic_frame_bits(0x100, frame)):.2f} µs")


if __name__ == "__main__":
    main()
