"""Counters and checksums: the CRC-8 check value, the sender, and the receiver's classification of frames."""

import dataclasses
import random

import pytest
from crccheck.crc import Crc8Autosar

from buscontract.codec import codecs_for
from buscontract.contract import load_database
from buscontract.e2e import (E2EChecker, E2ESender, FrameStatus, counter_gap, crc8_autosar, e2e_layout,
                             frame_checksum, next_counter, protect)

CODECS = codecs_for("tendril")


def test_crc8_check_value():
    assert crc8_autosar(b"123456789") == 0xDF  # reveng CRC-8/AUTOSAR "check"
    assert crc8_autosar(b"") == 0x00  # init 0xFF, final XOR 0xFF


@pytest.mark.parametrize(("data", "expected"), [
    ("00000000", 0x12), ("F20183", 0xC2), ("0FAA0055", 0xC6), ("00FF5511", 0x77),
    ("332255AABBCCDDEEFF", 0x11), ("926B55", 0x33), ("FFFFFFFF", 0x6C),
])
def test_crc8_autosar_specification_examples(data, expected):
    # AUTOSAR SWS CRC Library, Crc_CalculateCRC8H2F check values
    assert crc8_autosar(bytes.fromhex(data)) == expected


def test_crc8_matches_crccheck():
    rng = random.Random(5)
    for _ in range(200):
        data = rng.randbytes(rng.randint(0, 16))
        assert crc8_autosar(data) == Crc8Autosar.calc(data)


def test_counter_helpers_wrap_at_16():
    assert next_counter(14) == 15 and next_counter(15) == 0
    assert counter_gap(15, 0) == 1 and counter_gap(3, 3) == 0 and counter_gap(14, 2) == 4


def test_layouts_come_from_the_dbc():
    layout = e2e_layout(load_database("tendril").get_message_by_name("MotorCommand"))
    assert (layout.counter_index, layout.crc_index, layout.crc_byte, layout.data_id) == (3, 4, 7, 0x0A02)
    lengths = e2e_layout(load_database("tendril").get_message_by_name("TendonLengths"))
    assert (lengths.counter_index, lengths.crc_index, lengths.crc_byte) == (3, 4, 7) and lengths.protected


def test_the_checksum_covers_data_id_and_payload_but_not_itself():
    codec = CODECS["TendonTensions"]
    layout = e2e_layout(codec.message)
    frame = protect(layout, codec.encode([5.0, 6.0, 7.0, 3, 0]))
    expected = crc8_autosar(layout.data_id.to_bytes(2, "little") + frame[:7])
    assert frame[7] == expected == frame_checksum(layout, frame)
    other_id = dataclasses.replace(layout, data_id=layout.data_id + 1)
    assert frame_checksum(other_id, frame) != expected


def test_sender_increments_the_counter_and_protects_each_frame():
    codec = CODECS["MotorCommand"]
    sender = E2ESender(codec, counter=14)
    assert sender.data_signals == ("u_cmd_1", "u_cmd_2", "u_cmd_3")
    frames = [sender.encode([0.001 * i, -0.002, 0.0]) for i in range(3)]
    counters = [codec.decode_raw(f)[3] for f in frames]
    assert counters == [14, 15, 0]
    layout = sender.layout
    assert all(f[7] == frame_checksum(layout, f) for f in frames)
    assert codec.decode(frames[1])[:3] == pytest.approx((0.001, -0.002, 0.0), abs=1e-6)


def stream(name, count):
    sender = E2ESender(CODECS[name])
    return [sender.encode([0.01, 0.02, 0.03]) for _ in range(count)]


def test_classification_of_lost_frozen_corrupted_and_wrong_length():
    frames = stream("MotorCommand", 8)
    checker = E2EChecker(CODECS["MotorCommand"])
    corrupted = bytearray(frames[4])
    corrupted[2] ^= 0x10
    received = [frames[0], frames[1], frames[3], frames[3], bytes(corrupted), frames[4], frames[5][:7], frames[7]]
    results = [checker.check(f) for f in received]
    assert [r.status for r in results] == [
        FrameStatus.OK, FrameStatus.OK, FrameStatus.LOST, FrameStatus.FROZEN,
        FrameStatus.CORRUPTED, FrameStatus.OK, FrameStatus.WRONG_LENGTH, FrameStatus.LOST,
    ]
    assert results[2].lost == 1 and results[7].lost == 2
    assert [r.usable for r in results] == [True, True, True, False, False, True, False, True]


def test_every_single_bit_flip_of_a_protected_frame_is_caught():
    frame = stream("TendonTensions", 1)[0]
    for bit in range(64):
        damaged = bytearray(frame)
        damaged[bit // 8] ^= 1 << (bit % 8)
        assert E2EChecker(CODECS["TendonTensions"]).check(bytes(damaged)).status is FrameStatus.CORRUPTED


def test_counter_only_frames_detect_loss_and_freezing():
    codec = CODECS["GoalTrajectory"]  # a counter, no checksum
    assert not e2e_layout(codec.message).protected
    frames = [codec.encode([0.3, -0.1, c % 16]) for c in range(5)]
    checker = E2EChecker(codec)
    statuses = [checker.check(f).status for f in (frames[0], frames[2], frames[2], frames[3])]
    assert statuses == [FrameStatus.OK, FrameStatus.LOST, FrameStatus.FROZEN, FrameStatus.OK]
    checker.reset()
    assert checker.check(frames[0]).status is FrameStatus.OK


@pytest.mark.parametrize("counter", ["0|5@1+ (1,0) [0|31]", "0|4@1- (1,0) [-8|7]", "0|4@1+ (2,0) [0|30]",
                                     "0|4@1+ (1,1) [1|16]"], ids=["5 bits", "signed", "scaled", "offset"])
def test_a_counter_that_is_not_an_unsigned_4_bit_raw_is_a_contract_error(counter):
    import cantools

    from buscontract.contract import ContractError

    dbc = f'''VERSION ""
BU_: A
BO_ 512 Wide: 2 A
 SG_ WideCounter : {counter} "" A
 SG_ WideCrc : 8|8@1+ (1,0) [0|255] "" A
BA_DEF_ SG_ "E2ERole" ENUM "None","Counter","Crc";
BA_DEF_DEF_ "E2ERole" "None";
BA_ "E2ERole" SG_ 512 WideCounter 1;
BA_ "E2ERole" SG_ 512 WideCrc 2;
'''
    message = cantools.database.load_string(dbc, database_format="dbc").get_message_by_name("Wide")
    with pytest.raises(ContractError, match="WideCounter: an E2E counter must be an unsigned 4-bit"):
        e2e_layout(message)
