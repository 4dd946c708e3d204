"""End-to-end protection: 4-bit rolling counters, a CRC-8/AUTOSAR over data id + payload, and the receiver's check
that classifies a frame as ok, lost-before, frozen, corrupted or wrong length."""

from __future__ import annotations

import enum
import functools
from collections.abc import Sequence
from dataclasses import dataclass

from cantools.database.can import Message

from buscontract.codec import MessageCodec
from buscontract.contract import ContractError, dbc_attribute

# CRC-8/AUTOSAR (AUTOSAR SWS CRC Library, Crc_CalculateCRC8H2F): polynomial 0x2F, initial value 0xFF, no reflection,
# final XOR 0xFF; check value CRC(b"123456789") = 0xDF. A frame's checksum covers its data id (2 bytes,
# little-endian) followed by its payload without the checksum byte.
CRC8_POLY = 0x2F
CRC8_INIT = 0xFF
CRC8_XOR_OUT = 0xFF
COUNTER_MODULO = 16


def _crc8_table() -> tuple[int, ...]:
    rows = []
    for byte in range(256):
        register = byte
        for _ in range(8):
            register = ((register << 1) ^ CRC8_POLY) & 0xFF if register & 0x80 else (register << 1) & 0xFF
        rows.append(register)
    return tuple(rows)


_CRC8_TABLE = _crc8_table()


def crc8_autosar(data: bytes) -> int:
    """CRC-8/AUTOSAR (0x2F) of `data`."""
    return _crc8_register(CRC8_INIT, data) ^ CRC8_XOR_OUT


def _crc8_register(register: int, data: bytes) -> int:
    """The CRC register after feeding `data` into it (no final XOR): lets a fixed prefix be fed once."""
    table = _CRC8_TABLE
    for byte in data:
        register = table[register ^ byte]
    return register


def next_counter(counter: int) -> int:
    """The rolling counter's next value (0..15, wraps)."""
    return (counter + 1) % COUNTER_MODULO


def counter_gap(previous: int, current: int) -> int:
    """How far the counter moved, 0..15: 1 = next frame, 0 = repeated, k > 1 = k - 1 frames missing."""
    return (current - previous) % COUNTER_MODULO


@dataclass(frozen=True)
class E2ELayout:
    """Where a message keeps its counter and checksum (signal indices in codec order), and its data id."""

    message: str
    length: int
    data_id: int
    counter_index: int | None
    crc_index: int | None
    crc_byte: int | None

    @property
    def protected(self) -> bool:
        return self.crc_index is not None

    @property
    def compiled_positions(self) -> tuple[int, int, int]:
        """(counter index, checksum index, checksum byte) as the compiled codecs take them: -1 for none."""
        return tuple(-1 if i is None else i for i in (self.counter_index, self.crc_index, self.crc_byte))

    @functools.cached_property
    def data_id_register(self) -> int:
        """The CRC register after the data id, the same for every frame of the message."""
        return _crc8_register(CRC8_INIT, self.data_id.to_bytes(2, "little"))


def e2e_layout(message: Message) -> E2ELayout:
    """The E2E layout from the DBC: signals with attribute E2ERole = Counter / Crc, message attribute E2EDataId."""
    roles = {str(dbc_attribute(signal, "E2ERole", "None")): index for index, signal in enumerate(message.signals)}
    crc_index = roles.get("Crc")
    crc_byte = None
    if crc_index is not None:
        crc_signal = message.signals[crc_index]
        if crc_signal.length != 8 or crc_signal.start % 8 or crc_signal.byte_order != "little_endian":
            raise ContractError(f"{message.name}.{crc_signal.name}: an E2E checksum must be one whole byte")
        crc_byte = crc_signal.start // 8
    counter_index = roles.get("Counter")
    if counter_index is not None:
        counter_signal = message.signals[counter_index]
        if counter_signal.length != 4 or counter_signal.is_signed or counter_signal.scale != 1 \
                or counter_signal.offset != 0:
            raise ContractError(f"{message.name}.{counter_signal.name}: an E2E counter must be an unsigned 4-bit "
                                f"raw value (0..15)")
    data_id = int(dbc_attribute(message, "E2EDataId", 0) or 0)  # type: ignore[arg-type]
    return E2ELayout(message.name, message.length, data_id, counter_index, crc_index, crc_byte)


def frame_checksum(layout: E2ELayout, data: bytes) -> int:
    """The checksum a frame should carry: CRC-8 over the data id and the payload without its checksum byte."""
    k = layout.crc_byte
    if k is None:
        raise ContractError(f"{layout.message}: the message has no E2E checksum")
    register = _crc8_register(layout.data_id_register, data[:k])
    return _crc8_register(register, data[k + 1:]) ^ CRC8_XOR_OUT


def protect(layout: E2ELayout, data: bytes) -> bytes:
    """The payload with its checksum byte set."""
    if layout.crc_byte is None:
        return bytes(data)
    frame = bytearray(data)
    frame[layout.crc_byte] = frame_checksum(layout, data)
    return bytes(frame)


class E2ESender:
    """Encodes a protected message's data signals, filling in the next counter value and the checksum."""

    def __init__(self, codec: MessageCodec, counter: int = 0) -> None:
        self.codec = codec
        self.layout = e2e_layout(codec.message)
        self.counter = counter % COUNTER_MODULO
        managed = {i for i in (self.layout.counter_index, self.layout.crc_index) if i is not None}
        self.data_signals: tuple[str, ...] = tuple(n for i, n in enumerate(codec.signal_names) if i not in managed)
        self._managed = sorted(managed)
        self._compiled = compiled_e2e(codec, self.layout).protected_encode

    def encode(self, values: Sequence[float]) -> bytes:
        """One frame from the data signals' physical values (in codec order, counter and checksum left out)."""
        return self._protected(values, False)

    def encode_raw(self, raws: Sequence[int | float]) -> bytes:
        """The same from raw values (e.g. a signal's not-available value on dropout)."""
        return self._protected(raws, True)

    def _protected(self, values: Sequence, raw: bool) -> bytes:
        values, counter = list(values), self.counter   # as the reference: list() first, then the counter moves
        self.counter = (counter + 1) % COUNTER_MODULO
        return self._compiled(values, counter, raw)

    def reference_encode(self, values: Sequence[float]) -> bytes:
        """`encode` in Python, through the reference codec: what the compiled path is held to."""
        return protect(self.layout, self.codec.reference[0](self._with_managed(values)))

    def reference_encode_raw(self, raws: Sequence[int | float]) -> bytes:
        return protect(self.layout, self.codec.reference[1](self._with_managed(raws)))

    def _with_managed(self, values: Sequence) -> list:
        """The values with the next counter and a checksum placeholder inserted; advances the counter."""
        full = list(values)
        for index in self._managed:  # ascending, so each lands where the codec expects it
            full.insert(index, self.counter if index == self.layout.counter_index else 0)
        self.counter = next_counter(self.counter)
        return full


def compiled_e2e(codec: MessageCodec, layout: E2ELayout) -> object:
    """The message's compiled codec with its counter and checksum: one call encodes a protected frame
    (`protected_encode`) or checks one (`check`)."""
    return codec.compiled_codec(*layout.compiled_positions, layout.data_id_register)


class FrameStatus(enum.Enum):
    """What a receiver makes of one frame."""

    OK = "ok"
    LOST = "lost"  # the counter jumped: frames were lost before this one (this one is fine)
    FROZEN = "frozen"  # the counter repeated: the sender is stuck or the frame was replayed
    CORRUPTED = "corrupted"  # checksum mismatch
    WRONG_LENGTH = "wrong_length"


@dataclass(frozen=True)
class FrameCheck:
    status: FrameStatus
    counter: int | None = None
    lost: int = 0  # frames missing before this one (LOST only)

    @property
    def usable(self) -> bool:
        """True if the frame's values may be used (ok, or ok after a gap)."""
        return self.status in (FrameStatus.OK, FrameStatus.LOST)


# FrameCheck is immutable: the common outcomes are made once and shared.
_OK = FrameCheck(FrameStatus.OK)
_OK_AT = tuple(FrameCheck(FrameStatus.OK, counter) for counter in range(COUNTER_MODULO))
_FROZEN_AT = tuple(FrameCheck(FrameStatus.FROZEN, counter) for counter in range(COUNTER_MODULO))
_CORRUPTED = FrameCheck(FrameStatus.CORRUPTED)
_WRONG_LENGTH = FrameCheck(FrameStatus.WRONG_LENGTH)


class E2EChecker:
    """Receiver-side check of one message's frames, in arrival order. The first frame after construction or
    reset() is ok (nothing to compare with); a gap of 16 frames is indistinguishable from none."""

    def __init__(self, codec: MessageCodec) -> None:
        self.codec = codec
        self.layout = e2e_layout(codec.message)
        self.last_counter: int | None = None
        self._check = compiled_e2e(codec, self.layout).check

    def reset(self) -> None:
        self.last_counter = None

    def check(self, data: bytes) -> FrameCheck:
        status, counter = self._check(data)   # length, checksum and counter in one compiled call
        if status:
            return _CORRUPTED if status == 1 else _WRONG_LENGTH
        if counter < 0:
            return _OK
        return self._counted(counter)

    def reference_check(self, data: bytes) -> FrameCheck:
        """`check` in Python: what the compiled path is held to (it moves the same counter state)."""
        layout = self.layout
        if len(data) != layout.length:
            return _WRONG_LENGTH
        if layout.crc_byte is not None and data[layout.crc_byte] != frame_checksum(layout, data):
            return _CORRUPTED
        if layout.counter_index is None:
            return _OK
        return self._counted(int(self.codec.reference[3](data)[layout.counter_index]))

    def _counted(self, counter: int) -> FrameCheck:
        previous, self.last_counter = self.last_counter, counter
        if previous is None:
            return _OK_AT[counter]
        gap = counter_gap(previous, counter)
        if gap == 0:
            return _FROZEN_AT[counter]
        if gap == 1:
            return _OK_AT[counter]
        return FrameCheck(FrameStatus.LOST, counter, lost=gap - 1)
