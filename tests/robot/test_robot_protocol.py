"""Protocol 1.0 packets, status parsing with resync, error bits, control table conversions.

Byte-exact cases come from the ROBOTIS e-Manual examples (notes/dynamixel.md §1).
"""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given
from hypothesis import strategies as st

from zeno_session.robot import control_table as ct
from zeno_session.robot import protocol as p


def test_emanual_example_packets():
    # the e-Manual's example "FF FF 01 05 03 0C 64 AA DC": WRITE_DATA of 0x64, 0xAA at 0x0C
    assert p.write_packet(1, 0x0C, bytes([0x64, 0xAA])) == bytes.fromhex("FFFF0105030C64AADC")
    assert p.ping_packet(1) == bytes.fromhex("FFFF010201FB")
    assert p.checksum(bytes([0x01, 0x02, 0x00])) == 0xFC
    # e-Manual READ_DATA example: internal temperature (0x2B, 1 byte) of id 1, and its answer
    # "FF FF 01 03 00 20 DB" (32 °C, no error)
    assert p.read_packet(1, 0x2B, 1) == bytes.fromhex("FFFF0104022B01CC")
    parser = p.StatusParser()
    parser.feed(bytes.fromhex("FFFF01030020DB"))
    assert parser.next_packet() == p.StatusPacket(1, 0, b"\x20")
    # e-Manual SYNC_WRITE example: goal position + moving speed (0x1E, 4 bytes) for ids 0-3
    emanual = bytes.fromhex("FFFFFE1883 1E04 0010005001 0120026003 0230007001 0320028003 12"
                            .replace(" ", ""))
    assert p.sync_write_packet(0x1E, 4, {0: bytes.fromhex("10005001"),
                                         1: bytes.fromhex("20026003"),
                                         2: bytes.fromhex("30007001"),
                                         3: bytes.fromhex("20028003")}) == emanual
    # READ 2 bytes of present position (36 = 0x24) from id 1: sum 1+4+2+0x24+2 = 0x2D -> D2
    assert p.read_packet(1, 36, 2) == bytes.fromhex("FFFF0104022402D2")


def test_sync_write_layout_and_size():
    pkt = p.sync_write_packet(30, 4, {1: bytes([0x10, 0x02, 0x50, 0x03]),
                                      2: bytes([0x20, 0x02, 0x60, 0x03])})
    # FF FF FE LEN 83 1E 04 | 01 10 02 50 03 | 02 20 02 60 03 | CHK ; LEN = (4+1)*2 + 4 = 14
    assert pkt[:7] == bytes([0xFF, 0xFF, 0xFE, 14, 0x83, 30, 4])
    assert pkt[7:17] == bytes([1, 0x10, 2, 0x50, 3, 2, 0x20, 2, 0x60, 3])
    assert pkt[-1] == (~sum(pkt[2:-1])) & 0xFF
    assert len(pkt) == p.sync_write_size(2, 4) == 18
    nine = p.sync_write_packet(30, 4, {i: bytes(4) for i in range(1, 10)})
    assert len(nine) == p.sync_write_size(9, 4) == 53
    with pytest.raises(ValueError):
        p.sync_write_packet(30, 4, {1: bytes(3)})
    with pytest.raises(ValueError):
        p.sync_write_packet(30, 2, {254: bytes(2)})


def test_status_error_bits_decode_to_names():
    parser = p.StatusParser()
    parser.feed(bytes.fromhex("FFFF010224D8"))  # e-Manual: overload and overheating
    pkt = parser.next_packet()
    assert pkt == p.StatusPacket(1, 0x24, b"")
    assert pkt.errors == ("overheating", "overload")
    assert p.decode_errors(0x7F) == ("input_voltage", "angle_limit", "overheating", "range",
                                     "checksum", "overload", "instruction")
    assert p.encode_errors(["overload", "range"]) == 0x28
    with pytest.raises(ValueError):
        p.encode_errors(["melting"])
    alarm = p.ServoAlarm(4, ("overload",), "right_theta")
    assert "servo 4 (right_theta) reports overload" in str(alarm)


def _status(sid: int, err: int, data: bytes) -> bytes:
    body = bytes([sid, len(data) + 2, err]) + data
    return b"\xff\xff" + body + bytes([(~sum(body)) & 0xFF])


def test_parser_skips_garbage_and_corrupt_packets():
    good = _status(3, 0, b"\x00\x02")
    bad = bytearray(_status(3, 0, b"\x11\x01"))
    bad[-1] ^= 0xFF
    parser = p.StatusParser()
    parser.feed(b"\x00\x13\xff" + bytes(bad) + b"\xff\xff\xff" + good)
    assert parser.next_packet() == p.StatusPacket(3, 0, b"\x00\x02")
    assert parser.bad_checksums == 1
    assert parser.discarded > 0
    assert parser.next_packet() is None


@given(prefix=st.binary(max_size=40), data=st.binary(max_size=8),
       sid=st.integers(0, 253), err=st.integers(0, 0x7F),
       cuts=st.lists(st.integers(0, 80), max_size=5))
def test_parser_finds_a_packet_after_any_noise_in_any_chunking(prefix, data, sid, err, cuts):
    # noise free of 0xFF cannot fake a header, so the real packet must always be found
    noise = prefix.replace(b"\xff", b"\x00")
    stream = noise + _status(sid, err, data)
    parser = p.StatusParser()
    points = sorted({0, len(stream), *(c for c in cuts if c < len(stream))})
    found = []
    for a, b in itertools.pairwise(points):
        parser.feed(stream[a:b])
        pkt = parser.next_packet()
        while pkt is not None:
            found.append(pkt)
            pkt = parser.next_packet()
    assert found[-1:] == [p.StatusPacket(sid, err, data)]


def test_control_table_addresses_match_the_emanual():
    # addresses and sizes typed from the e-Manual RX-28 control table (notes/dynamixel.md)
    expect = {"model_number": (0, 2), "id": (3, 1), "baud_rate": (4, 1),
              "return_delay_time": (5, 1), "cw_angle_limit": (6, 2), "ccw_angle_limit": (8, 2),
              "status_return_level": (16, 1), "alarm_shutdown": (18, 1),
              "torque_enable": (24, 1), "goal_position": (30, 2), "moving_speed": (32, 2),
              "torque_limit": (34, 2), "present_position": (36, 2), "present_speed": (38, 2),
              "present_load": (40, 2), "present_voltage": (42, 1),
              "present_temperature": (43, 1), "moving": (46, 1), "punch": (48, 2)}
    for name, (addr, size) in expect.items():
        assert (ct.REG[name].address, ct.REG[name].size) == (addr, size), name
    assert ct.REG["model_number"].eeprom and not ct.REG["goal_position"].eeprom
    assert ct.STATE_BLOCK_START == 36 and ct.STATE_BLOCK_SIZE == 11


def test_unit_conversions():
    assert ct.ticks_to_deg(1023) == 300.0
    assert ct.ticks_to_deg(512) == pytest.approx(150.147, abs=1e-3)
    assert ct.deg_to_ticks(150.0) == 512  # 511.5 ticks: halves round up
    assert ct.deg_to_ticks(-5) == 0 and ct.deg_to_ticks(400) == 1023
    for t in range(0, 1024, 7):
        assert ct.deg_to_ticks(ct.ticks_to_deg(t)) == t
    assert ct.speed_units_to_dps(100) == pytest.approx(66.6)
    assert ct.dps_to_speed_units(66.6) == 100
    assert ct.dps_to_speed_units(0.0) == 1  # never 0: that would be "full speed"
    assert ct.dps_to_speed_units(5000) == 1023
    assert ct.signed_speed_dps(0x400 | 100) == pytest.approx(-66.6)
    assert ct.signed_load_pct(0x400 | 1023) == pytest.approx(-100.0)
    assert ct.baud_from_value(1) == 1_000_000 and ct.baud_from_value(34) == pytest.approx(57142.86,
                                                                                          abs=0.01)
    reg = ct.REG["goal_position"]
    assert reg.encode(0x0210) == b"\x10\x02"
    with pytest.raises(ValueError):
        reg.encode(1024)
    with pytest.raises(ValueError):
        ct.REG["present_position"].encode(3)
    assert reg.decode(bytes([0, 0, 0x10, 0x02]), offset=28) == 0x0210


def test_bus_timing_figures_match_the_notes():
    # notes/dynamixel.md §4: byte time 173.6 us at 57600; READ 16 B at 1 Mbps = 0.16 ms + delay
    assert p.wire_time_s(1, 57600) == pytest.approx(173.6e-6, rel=1e-3)
    assert p.read_roundtrip_s(1_000_000, 2, 500, 0) == pytest.approx(0.66e-3, rel=1e-3)
    assert p.read_roundtrip_s(57600, 2, 500, 0) == pytest.approx(3.28e-3, rel=2e-3)


def test_errors_are_said_in_words_not_python_names():
    """Messages show the error in words: not "input_voltage", not "(5, 'Input/output error')"."""
    import termios

    from zeno_session.robot.bus import _reason

    assert p.describe_errors(("input_voltage", "overload")) == ("input voltage out of its "
                                                                "range, overload")
    assert str(p.ServoAlarm(2, ("input_voltage",), "right_beta")) == (
        "servo 2 (right_beta) reports input voltage out of its range")
    assert _reason(termios.error(5, "Input/output error")) == "Input/output error"
    assert _reason(OSError(5, "Input/output error")) == "Input/output error"
    assert _reason(OSError("[Errno 2] could not open port x: [Errno 2] No such file")) == (
        "could not open port x: No such file")
