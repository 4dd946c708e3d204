"""An independent, bit-by-bit model of a classic CAN data frame on the wire (ISO 11898-1): the test oracle for
the rig's table-driven frame lengths. Deliberately naive: build the bit list, divide by the CRC polynomial one bit
at a time, insert stuff bits one at a time."""
from __future__ import annotations

CRC15_POLY = 0x4599


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def crc15(bits: list[int]) -> int:
    crc = 0
    for bit in bits:
        feedback = bit ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= CRC15_POLY
    return crc


def stuffed_region(can_id: int, data: bytes, extended: bool = False) -> list[int]:
    """SOF through CRC sequence, before stuffing."""
    if extended:
        header = [0] + _bits(can_id >> 18, 11) + [1, 1] + _bits(can_id & 0x3FFFF, 18) + [0, 0, 0]
    else:
        header = [0] + _bits(can_id, 11) + [0, 0, 0]
    bits = header + _bits(len(data), 4)
    for byte in data:
        bits += _bits(byte, 8)
    return bits + _bits(crc15(bits), 15)


def stuff(bits: list[int]) -> list[int]:
    out: list[int] = []
    run_value, run_length = None, 0
    for bit in bits:
        out.append(bit)
        if bit == run_value:
            run_length += 1
        else:
            run_value, run_length = bit, 1
        if run_length == 5:
            out.append(1 - bit)
            run_value, run_length = 1 - bit, 1
    return out


def frame_bits(can_id: int, data: bytes, extended: bool = False) -> int:
    """Bits on the wire including CRC delimiter, ACK slot/delimiter, EOF and the 3-bit intermission."""
    return len(stuff(stuffed_region(can_id, data, extended))) + 1 + 2 + 7 + 3


# --- CAN FD (ISO 11898-1:2015), just as naive ------------------------------------------------------------------
CRC17_POLY, CRC21_POLY = 0x1685B, 0x102899
FD_DLC = {0: 0, 1: 1, 2: 2, 3: 3, 4: 4, 5: 5, 6: 6, 7: 7, 8: 8, 12: 9, 16: 10, 20: 11, 24: 12, 32: 13, 48: 14, 64: 15}
NOMINAL, DATA = "nominal", "data"


def crc_bits(bits: list[int], width: int, poly: int) -> int:
    """CRC over a bit list, one bit at a time; the FD register starts with a 1 in its top bit (ISO 11898-1:2015)."""
    crc = 1 << (width - 1)
    top, mask = width - 1, (1 << width) - 1
    for bit in bits:
        feedback = bit ^ ((crc >> top) & 1)
        crc = (crc << 1) & mask
        if feedback:
            crc ^= poly
    return crc


def fd_wire(can_id: int, data: bytes, extended: bool = False, brs: bool = True) -> list[tuple[int, str]]:
    """Every bit of an FD data frame from SOF through intermission, as (value, phase): the data phase runs from the
    bit after BRS (a stuff bit right after BRS included) through the CRC delimiter, when `brs`; otherwise every bit
    is nominal."""
    if extended:
        arbitration = [0] + _bits(can_id >> 18, 11) + [1, 1] + _bits(can_id & 0x3FFFF, 18) + [0]   # SRR IDE RRS
    else:
        arbitration = [0] + _bits(can_id, 11) + [0, 0]                                              # RRS IDE
    arbitration += [1, 0, int(brs)]                                                                 # FDF res BRS
    body = [0] + _bits(FD_DLC[len(data)], 4)                                                        # ESI DLC
    for byte in data:
        body += _bits(byte, 8)
    fast = DATA if brs else NOMINAL
    # dynamic stuffing from SOF to the last data bit; no stuff bit after the last data bit (the fixed one follows)
    wire: list[tuple[int, str]] = []
    stream = arbitration + body
    run_value, run_length, dynamic = None, 0, 0
    for i, bit in enumerate(stream):
        wire.append((bit, NOMINAL if i < len(arbitration) else fast))
        if bit == run_value:
            run_length += 1
        else:
            run_value, run_length = bit, 1
        if run_length == 5 and i < len(stream) - 1:
            wire.append((1 - bit, NOMINAL if i < len(arbitration) - 1 else fast))
            run_value, run_length, dynamic = 1 - bit, 1, dynamic + 1
    gray = (dynamic % 8) ^ ((dynamic % 8) >> 1)
    stuff_count = _bits(gray, 3) + [bin(gray).count("1") & 1]
    width, poly = (17, CRC17_POLY) if len(data) <= 16 else (21, CRC21_POLY)
    crc = crc_bits([b for b, _ in wire] + stuff_count, width, poly)
    fixed_region = stuff_count + _bits(crc, width)
    last = wire[-1][0]
    for i, bit in enumerate(fixed_region):          # a fixed stuff bit before it and after every 4th bit
        if i % 4 == 0:
            wire.append((1 - last, fast))
        wire.append((bit, fast))
        last = bit
    wire.append((1, fast))                          # CRC delimiter
    wire += [(1, NOMINAL), (1, NOMINAL)] + [(1, NOMINAL)] * 7 + [(1, NOMINAL)] * 3    # ACK, ACK delim, EOF, IFS
    return wire


def fd_phase_bits(can_id: int, data: bytes, extended: bool = False, brs: bool = True) -> tuple[int, int]:
    """(nominal-rate bits, data-rate bits) of an FD frame, intermission included (in the nominal count)."""
    wire = fd_wire(can_id, data, extended, brs)
    data_bits = sum(1 for _, phase in wire if phase == DATA)
    return len(wire) - data_bits, data_bits


def fd_delivery_ns(can_id: int, data: bytes, bitrate: int, data_bitrate: int | None, extended: bool = False,
                   brs: bool = True) -> float:
    """Nanoseconds from SOF to the end of EOF (delivery) of an FD frame; the data phase at `data_bitrate` (None:
    `bitrate`) only with `brs`."""
    nominal, fast = fd_phase_bits(can_id, data, extended, brs)
    return (nominal - 3) * 1e9 / bitrate + fast * 1e9 / (data_bitrate or bitrate)
