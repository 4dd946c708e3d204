"""Codecs compiled from the DBC: for each message a `MessageCodec` giving the same bytes and values as cantools. Its
encode/decode are the compiled `buscontract._wire.Codec` (buscontract/wire/codec.c); the Python functions generated
here from the message's layout (shifts, masks, scale and offset as literals) are the readable reference it is held
to (tests/test_codec_compiled.py) and the path it defers to for whatever it does not take on itself: every error,
value-table entries outside the range, values that are neither floats nor ints below 2^53."""

from __future__ import annotations

import functools
import math
import re
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import can
from cantools.database.can import Database, Message, Signal
from cantools.database.conversion import BaseConversion, IdentityConversion, LinearIntegerConversion

from buscontract import _wire
from buscontract.contract import dbc_attribute, load_database

Number = int | float


class CodecError(ValueError):
    """A value or frame a codec cannot encode or decode; the message names the DBC message (and signal)."""


class SignalRangeError(CodecError):
    """A physical value outside its signal's [minimum, maximum] (strict mode)."""


class FrameLengthError(CodecError):
    """A frame whose payload length differs from the message's length."""


@dataclass(frozen=True)
class SignalLayout:
    """Where one signal sits in the payload and how its raw value maps to the physical one."""

    name: str
    space: str  # "little": bits of int.from_bytes(data, "little"); "big": of int.from_bytes(data, "big")
    shift: int
    length: int
    is_signed: bool
    is_float: bool
    conversion: str  # "identity" | "integer" | "linear" (cantools' conversion classes)
    scale: Number
    offset: Number
    minimum: Number | None
    maximum: Number | None
    choices: frozenset[int]
    not_available: int | float | None  # the raw value a sender puts on dropout (DBC comment), None if there is none

    @property
    def mask(self) -> int:
        return (1 << self.length) - 1

    @property
    def raw_min(self) -> int:
        return -(1 << (self.length - 1)) if self.is_signed else 0

    @property
    def raw_max(self) -> int:
        return (1 << (self.length - 1)) - 1 if self.is_signed else self.mask

    def physical(self, raw: Number) -> Number:
        return raw * self.scale + self.offset

    def fits_range(self) -> bool:
        """True if both limits are given and [minimum, maximum] lies inside what the bit field can carry."""
        if self.is_float:
            return self.minimum is not None and self.maximum is not None
        if self.minimum is None or self.maximum is None:
            return False
        ends = sorted((self.physical(self.raw_min), self.physical(self.raw_max)))
        return ends[0] <= self.minimum and self.maximum <= ends[1]


def signal_layout(signal: Signal, message_length: int) -> SignalLayout:
    """The layout of a cantools Signal inside a payload of `message_length` bytes."""
    conversion = signal.conversion
    # The conversion cantools applies to numbers (a value table only adds labels): rebuild it without choices.
    numeric = BaseConversion.factory(conversion.scale, conversion.offset, None, conversion.is_float)
    kind = {IdentityConversion: "identity", LinearIntegerConversion: "integer"}.get(type(numeric), "linear")
    if signal.byte_order == "little_endian":
        space, shift = "little", signal.start
    else:
        network_start = 8 * (signal.start // 8) + (7 - signal.start % 8)
        space, shift = "big", 8 * message_length - network_start - signal.length
    return SignalLayout(
        name=signal.name, space=space, shift=shift, length=signal.length, is_signed=signal.is_signed,
        is_float=signal.is_float, conversion=kind, scale=numeric.scale, offset=numeric.offset,
        minimum=signal.minimum, maximum=signal.maximum, choices=frozenset(signal.choices or ()),
        not_available=documented_not_available(signal),
    )


_NOT_AVAILABLE_RAW = re.compile(r"Not available: raw 0x([0-9A-Fa-f]+)")


def documented_not_available(signal: Signal) -> int | float | None:
    """The not-available raw value the signal's DBC comment documents ("Not available: raw 0x…" as a bit pattern,
    "Not available: NaN" for floats), or None."""
    comment = signal.comment or ""
    if signal.is_float:
        return math.nan if "Not available: NaN" in comment else None
    match = _NOT_AVAILABLE_RAW.search(comment)
    if match is None:
        return None
    pattern = int(match.group(1), 16)
    if signal.is_signed and pattern >> (signal.length - 1):
        return pattern - (1 << signal.length)
    return pattern


# ---------------------------------------------------------------------------------------------------------------
# Float bit patterns (IEEE 754 single and double), the only non-integer raw values.

_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_U64 = struct.Struct("<Q")


def _f32_from_bits(bits: int) -> float:
    return _F32.unpack(_U32.pack(bits))[0]


def _f32_to_bits(value: float) -> int:
    return _U32.unpack(_F32.pack(value))[0]


def _f64_from_bits(bits: int) -> float:
    return _F64.unpack(_U64.pack(bits))[0]


def _f64_to_bits(value: float) -> int:
    return _U64.unpack(_F64.pack(value))[0]


# ---------------------------------------------------------------------------------------------------------------
# Code generation: one expression per signal, literals inlined (repr round-trips floats exactly).


def _raw_from_physical(field: SignalLayout, var: str) -> str:
    """Expression turning physical `var` into the raw value exactly as cantools' numeric_scaled_to_raw does."""
    if field.conversion == "identity":
        return var if field.is_float else f"round({var})"
    if field.conversion == "integer":
        return f"_integer_raw({var}, {field.offset!r}, {field.scale!r})"
    # v - 0 is v bit for bit (also -0.0 and NaN), so a zero offset is left out
    shifted = f"({var} - {field.offset!r})" if field.offset != 0 else var
    quotient = f"{shifted} / {field.scale!r}"
    return quotient if field.is_float else f"round({quotient})"


def _integer_raw(value: Number, offset: int, scale: int) -> int:
    """cantools' LinearIntegerConversion.numeric_scaled_to_raw (keeps integers exact)."""
    raw = value - offset
    quotient, remainder = divmod(raw, scale)
    return round(quotient if remainder == 0 else raw / scale)


def _placed_bits(field: SignalLayout, raw: str) -> str:
    """Expression of the raw value's bits, masked and shifted into the payload integer."""
    bits = raw
    if field.is_float:
        bits = f"{'_f32_to_bits' if field.length == 32 else '_f64_to_bits'}({raw})"
    elif field.is_signed:  # two's complement; unsigned raws are range-checked or clamped before
        bits = f"({bits} & {field.mask:#x})"
    return f"{bits} << {field.shift}" if field.shift else bits


def _extracted_raw(field: SignalLayout, message_bits: int) -> str:
    """Expression of the signal's raw value read from the payload integer (x: little space, y: big space)."""
    source = "x" if field.space == "little" else "y"
    bits = f"({source} >> {field.shift})" if field.shift else source
    if field.shift + field.length < message_bits:
        bits = f"({bits} & {field.mask:#x})"
    if field.is_float:
        return f"{'_f32_from_bits' if field.length == 32 else '_f64_from_bits'}({bits})"
    if field.is_signed:
        sign = 1 << (field.length - 1)
        return f"(({bits} ^ {sign:#x}) - {sign:#x})"
    return bits


def _physical_from_raw(field: SignalLayout, raw: str) -> str:
    """Expression as cantools' raw_to_scaled: raw * scale + offset, or the raw itself for identity conversions."""
    if field.conversion == "identity":
        return raw
    if field.offset == 0 and field.scale > 0 and not field.is_float:
        return f"{raw} * {field.scale!r}"  # an int times a positive scale is never -0.0, so + 0 changes nothing
    return f"{raw} * {field.scale!r} + {field.offset!r}"


def _strict_limits(field: SignalLayout) -> tuple[float, float]:
    """cantools' strict range test: minimum - |scale|·1e-6 ≤ value ≤ maximum + |scale|·1e-6 (absent limits: none)."""
    tolerance = abs(field.scale) * 1e-6
    low = field.minimum - tolerance if field.minimum is not None else -math.inf
    high = field.maximum + tolerance if field.maximum is not None else math.inf
    return low, high


def _clamp_limits(field: SignalLayout) -> tuple[float, float]:
    """[minimum, maximum], narrowed to what the bit field can carry."""
    low = field.minimum if field.minimum is not None else -math.inf
    high = field.maximum if field.maximum is not None else math.inf
    if not field.is_float:
        ends = sorted((field.physical(field.raw_min), field.physical(field.raw_max)))
        low, high = max(low, ends[0]), min(high, ends[1])
    return low, high


_CONVERSIONS = {"identity": 0, "integer": 1, "linear": 2}


def _compiled_row(field: SignalLayout, strict: bool) -> tuple:
    """The signal as buscontract/wire/codec.h's SignalSpec: where it sits, its conversion and its encode window."""
    low, high = _strict_limits(field) if strict else _clamp_limits(field)
    return (field.space == "big", field.is_signed, field.shift, field.length, field.is_float, not strict,
            _CONVERSIONS[field.conversion], float(field.scale), float(field.offset), float(low), float(high))


def _literal(value: float) -> str:
    return {math.inf: "_inf", -math.inf: "-_inf"}.get(value, repr(value))


def _pack_expression(fields: Sequence[SignalLayout], raws: Sequence[str], length: int) -> str:
    """Expression of the payload bytes from the raw-value expressions."""
    little = " | ".join(_placed_bits(f, r) for f, r in zip(fields, raws) if f.space == "little") or "0"
    big = " | ".join(_placed_bits(f, r) for f, r in zip(fields, raws) if f.space == "big")
    if not big:
        return f"({little}).to_bytes({length}, 'little')"
    if little == "0":
        return f"({big}).to_bytes({length}, 'big')"
    return f"(({little}) | int.from_bytes(({big}).to_bytes({length}, 'big'), 'little')).to_bytes({length}, 'little')"


def _encode_source(fields: Sequence[SignalLayout], length: int, strict: bool) -> str:
    names = [f"v{i}" for i in range(len(fields))]
    lines = ["def encode(values):", "    try:", f"        [{', '.join(names)}] = values"]
    for i, field in enumerate(fields):
        if strict:
            low, high = _strict_limits(field)
            lines.append(f"        if not ({_literal(low)} <= v{i} <= {_literal(high)}): _out_of_range({i}, v{i})")
        else:
            low, high = _clamp_limits(field)
            lines.append(f"        v{i} = {_literal(low)} if v{i} < {_literal(low)} else "
                         f"{_literal(high)} if v{i} > {_literal(high)} else v{i}")
    raws = [_raw_from_physical(field, f"v{i}") for i, field in enumerate(fields)]
    if strict:
        unchecked = [i for i, field in enumerate(fields) if not field.is_float and not field.fits_range()]
        for i in unchecked:
            lines.append(f"        r{i} = {raws[i]}")
            lines.append(f"        if not ({fields[i].raw_min} <= r{i} <= {fields[i].raw_max}): _out_of_range({i}, v{i})")
            raws[i] = f"r{i}"
    lines += [f"        return {_pack_expression(fields, raws, length)}",
              "    except CodecError:", "        raise",
              "    except (TypeError, ValueError, OverflowError) as error:",
              "        raise _invalid(values, error) from None"]
    return "\n".join(lines) + "\n"


def _encode_raw_source(fields: Sequence[SignalLayout], length: int) -> str:
    names = [f"r{i}" for i in range(len(fields))]
    lines = ["def encode_raw(raws):", "    try:", f"        [{', '.join(names)}] = raws"]
    for i, field in enumerate(fields):
        if not field.is_float:
            lines.append(f"        if not ({field.raw_min} <= r{i} <= {field.raw_max}): _bad_raw({i}, r{i})")
    lines += [f"        return {_pack_expression(fields, names, length)}",
              "    except CodecError:", "        raise",
              "    except (TypeError, ValueError, OverflowError, AttributeError) as error:",  # a float has no to_bytes
              "        raise _invalid(raws, error, True) from None"]
    return "\n".join(lines) + "\n"


def _decode_source(fields: Sequence[SignalLayout], length: int, physical: bool) -> str:
    name = "decode" if physical else "decode_raw"
    lines = [f"def {name}(data):", f"    if len(data) != {length}: _wrong_length(data)"]
    if any(f.space == "little" for f in fields):
        lines.append("    x = int.from_bytes(data, 'little')")
    if any(f.space == "big" for f in fields):
        lines.append("    y = int.from_bytes(data, 'big')")
    items = []
    for field in fields:
        raw = _extracted_raw(field, 8 * length)
        items.append(_physical_from_raw(field, raw) if physical else raw)
    lines.append(f"    return ({', '.join(items)},)" if items else "    return ()")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------------------------


class MessageCodec:
    """Encode/decode one DBC message over its signals in the DBC's order.

    strict=True (default): a physical value outside [minimum, maximum] (cantools' tolerance of 1e-6 scale) raises
    SignalRangeError naming message and signal, exactly where cantools' strict encode raises.
    strict=False: values are clamped into [minimum, maximum] — for senders whose output saturates anyway (a
    controller's commands); it never silently wraps a raw value as cantools' strict=False does.
    Physical values are rounded to the nearest raw value the way cantools does (Python round: half to even).
    `encode_raw`/`decode_raw` work on raw values, e.g. to send a signal's not-available raw value on dropout.
    """

    def __init__(self, message: Message, strict: bool = True) -> None:
        if message.is_multiplexed() or message.is_container:
            raise CodecError(f"{message.name}: multiplexed and container messages are not supported")
        self.message = message
        self.name: str = message.name
        self.frame_id: int = message.frame_id
        self.length: int = message.length
        self.is_extended_frame: bool = message.is_extended_frame
        self.is_fd: bool = message.is_fd
        #: CAN FD frames switch to the data bitrate unless the DBC's CANFD_BRS attribute says "0"
        self.bitrate_switch: bool = message.is_fd and str(dbc_attribute(message, "CANFD_BRS", "1")) == "1"
        self.strict = strict
        self.layouts: tuple[SignalLayout, ...] = tuple(signal_layout(s, message.length) for s in message.signals)
        self.signal_names: tuple[str, ...] = tuple(f.name for f in self.layouts)
        self.not_available: tuple[int | float | None, ...] = tuple(f.not_available for f in self.layouts)
        self._index = {name: i for i, name in enumerate(self.signal_names)}
        self.source = "\n".join((
            _encode_source(self.layouts, self.length, strict),
            _encode_raw_source(self.layouts, self.length),
            _decode_source(self.layouts, self.length, physical=True),
            _decode_source(self.layouts, self.length, physical=False),
        ))
        namespace = self._namespace()
        exec(compile(self.source, f"<codec {self.name}>", "exec"), namespace)
        #: the generated Python: the reference, and where the compiled codec defers
        self.reference: tuple[Callable, ...] = tuple(namespace[f] for f in ("encode", "encode_raw", "decode",
                                                                             "decode_raw"))
        self.compiled_rows: tuple[tuple, ...] = tuple(_compiled_row(f, strict) for f in self.layouts)
        self.compiled = self.compiled_codec()
        self.encode: Callable[[Sequence[Number]], bytes] = self.compiled.encode
        self.encode_raw: Callable[[Sequence[Number]], bytes] = self.compiled.encode_raw
        self.decode: Callable[[bytes], tuple[Number, ...]] = self.compiled.decode
        self.decode_raw: Callable[[bytes], tuple[Number, ...]] = self.compiled.decode_raw

    def compiled_codec(self, counter_index: int = -1, crc_index: int = -1, crc_byte: int = -1,
                       data_id_register: int = 0) -> "_wire.Codec":
        """The compiled codec of this message, with an E2E counter and checksum where given (buscontract.e2e)."""
        return _wire.Codec(self.length, self.compiled_rows, self.reference, counter_index, crc_index, crc_byte,
                           data_id_register)

    def frame(self, data: bytes) -> can.Message:
        """A python-can frame of this message carrying `data`, with the DBC's id format, FD and BRS flags."""
        return can.Message(arbitration_id=self.frame_id, data=data, is_extended_id=self.is_extended_frame,
                           is_fd=self.is_fd, bitrate_switch=self.bitrate_switch, check=False)

    def index(self, signal: str) -> int:
        """Position of a signal in the value tuples."""
        try:
            return self._index[signal]
        except KeyError:
            raise CodecError(f"{self.name}: no signal {signal!r}; signals: {', '.join(self.signal_names)}") from None

    def encode_dict(self, values: Mapping[str, Number]) -> bytes:
        """Encode from a {signal name: physical value} mapping holding exactly this message's signals."""
        unknown = set(values) - set(self.signal_names)
        if unknown:
            raise CodecError(f"{self.name}: unknown signals {sorted(unknown)}")
        try:
            return self.encode(tuple(values[name] for name in self.signal_names))
        except KeyError as error:
            raise CodecError(f"{self.name}: missing signal {error.args[0]!r}") from None

    def decode_dict(self, data: bytes) -> dict[str, Number]:
        """Decode to a {signal name: physical value} dict."""
        return dict(zip(self.signal_names, self.decode(data)))

    # -- error helpers the generated code calls (off the hot path) --------------------------------------------

    def _namespace(self) -> dict[str, object]:
        return {
            "CodecError": CodecError, "_inf": math.inf, "_integer_raw": _integer_raw,
            "_f32_to_bits": _f32_to_bits, "_f32_from_bits": _f32_from_bits,
            "_f64_to_bits": _f64_to_bits, "_f64_from_bits": _f64_from_bits,
            "_out_of_range": self._out_of_range, "_bad_raw": self._bad_raw,
            "_wrong_length": self._wrong_length, "_invalid": self._invalid,
        }

    def _out_of_range(self, index: int, value: Number) -> None:
        field = self.layouts[index]
        if field.choices and not field.is_float:
            raw = self.message.signals[index].conversion.numeric_scaled_to_raw(value)
            if raw in field.choices:  # cantools skips the range test for value-table entries
                return
        raise SignalRangeError(f"{self.name}.{field.name}: {value!r} outside [{field.minimum}, {field.maximum}]")

    def _bad_raw(self, index: int, raw: Number) -> None:
        field = self.layouts[index]
        raise SignalRangeError(f"{self.name}.{field.name}: raw {raw!r} outside [{field.raw_min}, {field.raw_max}]")

    def _wrong_length(self, data: bytes) -> None:
        raise FrameLengthError(f"{self.name}: {len(data)} bytes, expected {self.length}")

    def _invalid(self, values: object, error: Exception, raw: bool = False) -> CodecError:
        try:
            count = len(values)  # type: ignore[arg-type]
        except TypeError:
            return CodecError(f"{self.name}: expected a sequence of {len(self.layouts)} numbers, got {values!r}")
        if count != len(self.layouts):
            return CodecError(f"{self.name}: {count} values for {len(self.layouts)} signals "
                              f"({', '.join(self.signal_names)})")
        for field, value in zip(self.layouts, values):  # type: ignore[call-overload]
            if raw and not field.is_float and not isinstance(value, int):
                return CodecError(f"{self.name}.{field.name}: raw value {value!r} is not an int")
            if not isinstance(value, (int, float)) or (not field.is_float and not math.isfinite(value)):
                return CodecError(f"{self.name}.{field.name}: cannot encode {value!r}")
        return CodecError(f"{self.name}: {error}")

    def __repr__(self) -> str:
        mode = "strict" if self.strict else "clamped"
        return f"MessageCodec({self.name}, 0x{self.frame_id:X}, {self.length} bytes, {mode})"


def compile_codecs(database: Database, strict: bool = True) -> dict[str, MessageCodec]:
    """A codec for every message of a database, by message name."""
    return {message.name: MessageCodec(message, strict) for message in database.messages}


@functools.lru_cache(maxsize=None)
def codecs_for(robot: str, diag: bool = False, strict: bool = True) -> Mapping[str, MessageCodec]:
    """The compiled codecs of a robot's contract database, built once per process."""
    return compile_codecs(load_database(robot, diag), strict)
