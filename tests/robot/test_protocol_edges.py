"""Protocol 1.0 packet building and parsing at its edges (found by mutation testing,
docs/testing.md): the limits of ids, addresses, lengths and parameter counts, the error
messages, the parser's byte accounting and resynchronisation, and `needed()` at every
stage of a packet. Expected bytes are worked out from the AX-12 manual's packet layout:
FF FF ID LEN INST/ERR PARAMS... CHK, CHK = ~(ID + LEN + ... ) & 0xFF."""

from __future__ import annotations

import pytest

from zeno_session.robot import protocol as p


def status(sid: int, err: int = 0, params: bytes = b"") -> bytes:
    body = bytes([sid, len(params) + 2, err]) + params
    return b"\xff\xff" + body + bytes([(~sum(body)) & 0xFF])


def test_servo_alarm_names_the_servo_joint_and_every_error():
    a = p.ServoAlarm(3, ("overheating", "overload"), "right_gamma")
    assert (a.servo_id, a.errors, a.joint) == (3, ("overheating", "overload"), "right_gamma")
    assert str(a) == "servo 3 (right_gamma) reports overheating, overload"
    assert str(p.ServoAlarm(7, ("overload",))) == "servo 7 reports overload"


def test_encode_errors_round_trips_and_names_an_unknown_bit():
    for bit, name in p.ERROR_BITS:
        assert p.encode_errors([name]) == bit and p.decode_errors(bit) == (name,)
    assert p.encode_errors(["overload", "input_voltage"]) == 0x21
    with pytest.raises(ValueError) as err:
        p.encode_errors(["melted"])
    assert str(err.value) == ("unknown error bit 'melted'; known: input_voltage, angle_limit, "
                              "overheating, range, checksum, overload, instruction")


def test_ids_up_to_253_and_the_broadcast_id_where_allowed():
    assert p.ping_packet(p.MAX_ID)[2] == p.MAX_ID
    assert p.ping_packet(p.BROADCAST_ID)[2] == 0xFE
    with pytest.raises(ValueError, match="servo id must be"):  # SYNC_WRITE names real ids
        p.sync_write_packet(30, 2, {p.BROADCAST_ID: b"\x00\x02"})


@pytest.mark.parametrize("bad", [-1, p.MAX_ID + 1 if p.MAX_ID + 1 != p.BROADCAST_ID else 0xFF,
                                 0xFF])
def test_an_id_out_of_range_is_refused_naming_it(bad):
    with pytest.raises(ValueError) as err:
        p.ping_packet(bad)
    assert str(err.value) == f"servo id must be 0..{p.MAX_ID}, not {bad}"


def test_parameter_count_limit_is_250():
    pkt = p.instruction_packet(1, p.WRITE_DATA, bytes(250))
    assert len(pkt) == 2 + 4 + 250 and pkt[3] == 252
    with pytest.raises(ValueError) as err:
        p.instruction_packet(1, p.WRITE_DATA, bytes(251))
    assert str(err.value) == "too many parameters for one packet"


def test_read_packet_limits_and_bytes():
    # READ 2 bytes at 0x24 of servo 1: FF FF 01 04 02 24 02 CHK, CHK = ~(1+4+2+0x24+2)
    assert p.read_packet(1, 0x24, 2) == bytes([0xFF, 0xFF, 1, 4, 2, 0x24, 2,
                                               (~(1 + 4 + 2 + 0x24 + 2)) & 0xFF])
    assert p.read_packet(1, 255, 255)[5:7] == b"\xff\xff"
    assert p.read_packet(1, 0, 1)[5:7] == b"\x00\x01"


@pytest.mark.parametrize(("address", "length"), [(256, 1), (-1, 1), (0, 0), (0, 256)])
def test_read_packet_refuses_an_address_or_length_out_of_range(address, length):
    with pytest.raises(ValueError) as err:
        p.read_packet(1, address, length)
    assert str(err.value) == "address/length out of range"


def test_write_and_sync_write_refuse_bad_data():
    with pytest.raises(ValueError) as err:
        p.write_packet(1, 30, b"")
    assert str(err.value) == "nothing to write"
    with pytest.raises(ValueError) as err:
        p.sync_write_packet(30, 4, {1: b"\x00\x02\x00\x01", 2: b"\x00\x02"})
    assert str(err.value) == "servo 2: 2 bytes, expected 4"


def test_needed_at_every_stage_of_a_packet():
    parser = p.StatusParser()
    assert parser.needed() == 6                     # nothing: a whole minimal packet
    pkt = status(1, 0, b"\x10\x20")                 # FF FF 01 04 00 10 20 CHK: 8 bytes
    for k in range(1, len(pkt)):
        parser.clear()
        parser.feed(pkt[:k])
        if k < 2:
            assert parser.needed() == 6             # no header yet (a lone FF is not one)
        elif k < 4:
            assert parser.needed() == 6 - k         # header found, LEN not yet
        else:
            assert parser.needed() == len(pkt) - k  # LEN known: exactly the rest
    parser.clear()
    parser.feed(b"\x00\x00" + pkt[:5])              # garbage first: counted from the header
    assert parser.needed() == 3
    parser.feed(pkt[5:])
    assert parser.needed() == 1                     # complete: at least one more (>= 1)


def test_parser_counts_discarded_bytes_across_calls_and_keeps_a_trailing_ff():
    parser = p.StatusParser()
    parser.feed(b"\x01\x02\x03\xff")                # no header; the last FF may start one
    assert parser.next_packet() is None and parser.discarded == 3
    parser.feed(status(5, 0, b"\x07")[1:])          # the rest of a packet after that FF
    pkt = parser.next_packet()
    assert (pkt.servo_id, pkt.error, pkt.params) == (5, 0, b"\x07")
    parser.feed(b"\x09\x09" + status(6))            # two stray bytes, then a packet
    assert parser.next_packet().servo_id == 6 and parser.discarded == 3 + 2
    parser.feed(b"\x08\x08\x08")
    assert parser.next_packet() is None and parser.discarded == 5 + 3


def test_parser_skips_a_third_ff_and_impossible_headers():
    parser = p.StatusParser()
    parser.feed(b"\xff" + status(2))                # FF FF FF 02 ...: header one byte later
    assert parser.next_packet().servo_id == 2 and parser.discarded == 1
    parser.feed(b"\xff\xff" + status(7))            # two more: each one counted
    assert parser.next_packet().servo_id == 7 and parser.discarded == 1 + 2
    parser = p.StatusParser()
    parser.feed(b"\xff\xff\x01\x01" + status(3))    # LEN 1 < 2: not a header
    assert parser.next_packet().servo_id == 3 and parser.discarded == 2 + 2
    parser = p.StatusParser()
    parser.feed(b"\xff\xff" + bytes([p.MAX_ID + 1, 2]) + status(4))  # id 254: not a status
    assert parser.next_packet().servo_id == 4 and parser.discarded == 4
    parser = p.StatusParser()
    parser.feed(status(p.MAX_ID))                   # id 253 is a real id
    assert parser.next_packet().servo_id == p.MAX_ID and parser.discarded == 0


def test_parser_resyncs_inside_a_packet_with_a_bad_checksum():
    bad = bytearray(status(1, 0, b"\x01\x02"))
    bad[-1] ^= 0xFF
    parser = p.StatusParser()
    parser.feed(bytes(bad) + status(2))
    assert parser.next_packet().servo_id == 2
    assert parser.bad_checksums == 1
    assert parser.discarded == len(bad)             # 2 at the bad header, then the rest
    parser = p.StatusParser()
    parser.feed(b"\xff\xff\x01\x04")                # exactly 4 bytes: wait for the rest
    assert parser.next_packet() is None and parser.discarded == 0


def test_needed_uses_the_first_header_and_counts_from_it():
    pkt = status(1, 0, b"\xff\xff")                 # params that look like a header
    parser = p.StatusParser()
    parser.feed(pkt[:7])
    assert parser.needed() == 1                     # the packet that started first
    parser.clear()
    parser.feed(b"\x00\x00" + pkt[:3])              # garbage, then FF FF 01
    assert parser.needed() == 3


def test_parser_counts_accumulate_over_repeated_damage():
    parser = p.StatusParser()
    parser.feed(b"\xff\xff\x01\x01")                # exactly 4 bytes, LEN 1: refused now
    assert parser.next_packet() is None
    assert parser.discarded == 4 and parser.bad_checksums == 0  # all four bytes dropped
    parser = p.StatusParser()
    parser.feed(b"\xff\xff\x01\x01" * 2 + status(3))
    assert parser.next_packet().servo_id == 3
    assert parser.discarded == 8 and parser.bad_checksums == 0
    bad = bytearray(status(1, 0, b"\x05"))
    bad[-1] ^= 0x55
    parser = p.StatusParser()
    parser.feed(bytes(bad) * 2 + status(2))
    assert parser.next_packet().servo_id == 2
    assert parser.bad_checksums == 2 and parser.discarded == 2 * len(bad)
    parser = p.StatusParser()
    parser.feed(b"\xff\xff" + bytes([p.MAX_ID + 1, 2]) + status(4))  # id 254, LEN 2
    assert parser.next_packet().servo_id == 4
    assert parser.bad_checksums == 0                # refused as a header, not a checksum


def test_an_error_name_without_words_is_spelt_out():
    """A name the table has no words for (a bit a future firmware adds) is still readable:
    its underscores become spaces, beside the worded ones."""
    assert p.describe_errors(["angle_limit", "some_new_bit"]) == (
        "a goal outside its angle limits, some new bit")
    assert p.describe_errors([]) == ""


def test_the_adapters_latency_is_added_in_milliseconds():
    """An FTDI latency timer of 16 ms on top of a 2-byte read at 1 Mbps with no return
    delay: 16 bytes x 10 bits / 1e6 = 0.16 ms on the wire, plus 16 ms."""
    assert p.read_roundtrip_s(1_000_000, 2, 0, 16) == pytest.approx(0.01616, rel=1e-12)
