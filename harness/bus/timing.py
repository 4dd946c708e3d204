"""Wire time of a python-can message at a bus's bitrates: exact (stuff bits counted for the actual payload, CRC
computed) or the worst-case formula as a fast mode. The exact lengths are the compiled buscontract._wire's, held
bit for bit to buscontract.frame_bits, which stays the readable reference (tests/test_wire_compiled.py)."""
from __future__ import annotations

from functools import lru_cache

import can

from buscontract import _wire, frame_bits

INTERMISSION_BITS = 3
CACHE_LIMIT = 4096  # frames whose lengths are remembered (repeated payloads: commands, heartbeats, SYNC)


class FrameTiming:
    """Frame lengths in bits and nanoseconds; `bits` counts the 3-bit intermission, `duration_ns` ends at EOF."""

    def __init__(self, bitrate: int, data_bitrate: int | None = None, exact: bool = True):
        if bitrate <= 0 or (data_bitrate is not None and data_bitrate <= 0):
            raise ValueError(f"bitrates must be positive, got {bitrate} and {data_bitrate}")
        self.bitrate = bitrate
        self.data_bitrate = data_bitrate or bitrate
        self.exact = exact
        self.bit_ns = 1e9 / bitrate
        self.data_bit_ns = 1e9 / self.data_bitrate
        self._worst_classic = lru_cache(maxsize=None)(frame_bits.worst_case_classic_bits)
        self._worst_fd = lru_cache(maxsize=None)(frame_bits.worst_case_fd_bits)
        self._cache: dict[tuple, tuple[int, int]] = {}

    def _split(self, message: can.Message) -> tuple[int, int]:
        """(bits at the nominal rate, bits at the data rate), intermission included."""
        data = bytes(message.data)
        extended = message.is_extended_id
        if message.is_fd:
            if self.exact:
                nominal, data_phase = _wire.fd_frame_bits(message.arbitration_id, data, extended,
                                                          message.bitrate_switch)
            else:
                worst = self._worst_fd(len(data), extended)
                nominal, data_phase = worst.nominal, worst.data
            if message.bitrate_switch:
                return nominal, data_phase
            return nominal + data_phase, 0
        if message.is_remote_frame:
            data = b""
        bits = _wire.classic_frame_bits(message.arbitration_id, data, extended) if self.exact \
            else self._worst_classic(len(data), extended)
        return bits, 0

    def frame(self, message: can.Message) -> tuple[int, int]:
        """(bits including intermission, ns from start of frame to the end of end-of-frame = delivery)."""
        key = (message.arbitration_id, message.is_extended_id, message.is_fd, message.bitrate_switch,
               message.is_remote_frame, bytes(message.data))
        cached = self._cache.get(key)
        if cached is None:
            nominal, data = self._split(message)
            cached = (nominal + data, round((nominal - INTERMISSION_BITS) * self.bit_ns + data * self.data_bit_ns))
            if len(self._cache) >= CACHE_LIMIT:
                self._cache.clear()
            self._cache[key] = cached
        return cached

    def elapsed_ns(self, message: can.Message, bits: int) -> float:
        """Nanoseconds the first `bits` bits of `message` take from its SOF: the data phase of a bit-rate-switched
        FD frame (the bit after BRS through the CRC delimiter) at the data rate, every other bit at the nominal."""
        if not (message.is_fd and message.bitrate_switch):
            return bits * self.bit_ns
        nominal, data = self._split(message)
        head = nominal - frame_bits.FD_TAIL_BITS          # SOF..BRS with its stuff bits
        in_data = min(max(bits - head, 0), data)
        return (bits - in_data) * self.bit_ns + in_data * self.data_bit_ns

    def bits(self, message: can.Message) -> int:
        return self.frame(message)[0]

    def duration_ns(self, message: can.Message) -> int:
        return self.frame(message)[1]
