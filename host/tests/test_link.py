"""The serial link decoder against link.h (through the C shim) and known vectors."""
from __future__ import annotations

import ctypes
import struct

import pytest

from dwt import link


def sample(seq: int = 7, **kw: object) -> link.Telemetry:
    vals = dict(type=1, version=link.SCHEMA_VERSION, seq=seq, step=1000 + seq, period_us=50000, state=1, mode=2,
                kind=4, rx_rejects=3, faults=0x21, overruns=2, step_cycles=31000, t=1.25,
                count1=-12345, count2=67890, v5_ref=0.5, w5_ref=1.0, thd1_ref=10.0,
                thd2_ref=15.0, thd1=9.5, thd2=14.5, x5_ref=-0.1, y5_ref=0.4, x5=-0.11,
                y5=0.39, th5=2.0, alpha=0.25, tau1=0.01, tau2=-0.02, i1_mA=150, i2_mA=-20,
                vtau1_mV=1200, vtau2_mV=-300, vemf1_mV=8000, vemf2_mV=7000, vf1_mV=5,
                vf2_mV=-5, pwm1=120, pwm2=-255, joy_buttons=0x201, joy_x=-127, joy_y=127,
                usb_state=3, status_page=0)
    vals.update(kw)
    return link.Telemetry(**vals)  # type: ignore[arg-type]


def test_layout_matches_the_c_struct(native: ctypes.CDLL) -> None:
    assert native.dwt_link_sizeof_telemetry() == link.TELEMETRY_SIZE == 114
    n = native.dwt_link_telemetry_field_count()
    assert n == len(link.TELEMETRY_FIELDS)
    offs = (ctypes.c_size_t * n)()
    sizes = (ctypes.c_size_t * n)()
    names = ctypes.create_string_buffer(2048)
    assert native.dwt_link_telemetry_layout(offs, sizes, names, 2048) == n
    c_names = names.raw.split(b"\0")[:n]
    assert [x.decode() for x in c_names] == list(link.TELEMETRY_FIELDS)
    assert list(offs) == link.telemetry_offsets()
    codes = link.TELEMETRY_FORMAT[1:]
    assert list(sizes) == [struct.calcsize("<" + c) for c in codes]
    assert native.dwt_link_schema_version() == link.SCHEMA_VERSION
    assert native.dwt_link_state_chassis() == link.STATE_CHASSIS
    assert native.dwt_link_max_payload() == link.MAX_PAYLOAD


def test_command_sizes_match_the_c_structs(native: ctypes.CDLL) -> None:
    assert len(link.start_command(2, 0, 10.0)) == native.dwt_link_sizeof_start()
    assert len(link.manual_command(0, 10.0, 0.5, 1.0)) == native.dwt_link_sizeof_manual()
    assert len(link.stop_command()) == native.dwt_link_sizeof_stop()
    assert len(link.config_command(50)) == native.dwt_link_sizeof_config()
    assert link.config_command(50) == bytes([0x13, 50, 0])
    assert link.start_command(2, 1, 10.0)[:3] == bytes([0x10, 2, 1])


def test_crc_is_xmodem() -> None:
    assert link.crc16(b"123456789") == 0x31C3  # the CRC-16/XMODEM check value


def test_crc_matches_c(native: ctypes.CDLL) -> None:
    for data in [b"123456789", bytes(range(256)), sample().pack()]:
        buf = (ctypes.c_uint8 * len(data)).from_buffer_copy(data)
        assert native.dwt_link_crc16(buf, len(data)) == link.crc16(data)


@pytest.mark.parametrize("raw,enc", [
    (b"\x00", b"\x01\x01"), (b"\x00\x00", b"\x01\x01\x01"), (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
    (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"), (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
    (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255)) + b"\x01"),
])
def test_cobs_known_vectors(raw: bytes, enc: bytes) -> None:
    assert link.cobs_encode(raw) == enc
    assert link.cobs_decode(enc) == raw


def test_frames_match_c_encoder_and_decoder(native: ctypes.CDLL) -> None:
    payloads = [sample(seq=s).pack() for s in range(3)] + [link.start_command(4, 2, 10.0)]
    for p in payloads:
        src = (ctypes.c_uint8 * len(p)).from_buffer_copy(p)
        out = (ctypes.c_uint8 * (len(p) + 8))()
        n = native.dwt_link_encode_frame(src, len(p), out)
        assert bytes(out[:n]) == link.encode_frame(p)
    stream = link.frames(payloads)
    data = (ctypes.c_uint8 * len(stream)).from_buffer_copy(stream)
    buf = (ctypes.c_uint8 * 1024)()
    sizes = (ctypes.c_size_t * 8)()
    errors = ctypes.c_int(0)
    k = native.dwt_link_decode_stream(data, len(stream), buf, 1024, sizes, 8, ctypes.byref(errors))
    assert k == len(payloads) and errors.value == 0
    got, pos = [], 0
    for i in range(k):
        got.append(bytes(buf[pos:pos + sizes[i]]))
        pos += sizes[i]
    assert got == payloads


def test_round_trip() -> None:
    t = sample()
    dec = link.StreamDecoder(synced=True)
    out = dec.feed(link.encode_frame(t.pack()))
    assert len(out) == 1
    u = out[0]
    assert (u.seq, u.count1, u.joy_x, u.pwm2, u.faults) == (7, -12345, -127, -255, 0x21)
    assert u.t == pytest.approx(1.25) and u.alpha == pytest.approx(0.25)
    assert link.fault_names(u.faults) == ["command-timeout", "saturated"]


def test_flipped_bit_is_corrupt_and_seq_gap_is_dropped() -> None:
    good = [link.encode_frame(sample(seq=s).pack()) for s in range(6)]
    bad = bytearray(good[2])
    bad[40] ^= 0x04           # one flipped bit inside the payload
    stream = b"\x00" + good[0] + good[1] + bytes(bad) + good[3] + good[5]  # seq 4 lost
    dec = link.StreamDecoder()
    out = []
    for i in range(0, len(stream), 7):   # arbitrary chunking
        out += dec.feed(stream[i:i + 7])
    assert [t.seq for t in out] == [0, 1, 3, 5]
    c = dec.counters
    assert c.corrupt == 1
    assert c.good == 4
    assert c.dropped == 2     # seq 2 (the corrupt one) and seq 4


def test_wrong_length_wrong_version_and_wraparound() -> None:
    dec = link.StreamDecoder(synced=True)
    short = sample().pack()[:-1]
    assert dec.feed(link.encode_frame(short)) == []
    assert dec.feed(link.encode_frame(sample(version=link.SCHEMA_VERSION + 1).pack())) == []
    assert dec.counters.corrupt == 2
    # the 16-bit seq wraps while step goes on increasing: no frame lost, no restart
    out = dec.feed(link.encode_frame(sample(seq=65535, step=70000).pack())
                   + link.encode_frame(sample(seq=0, step=70001).pack()))
    assert len(out) == 2 and dec.counters.dropped == 0 and dec.counters.restarts == 0
    assert dec.feed(b"\x05\x01\x02\x00") == []   # truncated COBS block
    assert dec.counters.corrupt == 3


def test_bytes_before_the_first_delimiter_are_not_counted() -> None:
    f = link.encode_frame(sample().pack())
    dec = link.StreamDecoder()
    assert len(dec.feed(f[10:] + f)) == 1
    assert dec.counters.corrupt == 0 and dec.counters.good == 1
    dec = link.StreamDecoder()   # a whole first frame without a leading 0x00 is kept
    assert len(dec.feed(f + f)) == 2


def feed_frames(pairs: "list[tuple[int, int]]") -> link.LinkCounters:
    """A synced decoder fed frames of the given (seq, step)."""
    dec = link.StreamDecoder(synced=True)
    out = dec.feed(b"".join(link.encode_frame(sample(seq=q, step=s).pack()) for q, s in pairs))
    assert [(t.seq, t.step) for t in out] == pairs
    return dec.counters


def test_a_robot_restart_is_not_counted_as_dropped_frames() -> None:
    # a watchdog reset: the firmware starts again at seq 0, step 0
    c = feed_frames([(40000, 90000), (40001, 90001), (0, 0), (1, 1), (2, 2)])
    assert (c.good, c.dropped, c.restarts) == (5, 0, 1)


def test_real_gaps_are_still_dropped_also_across_the_seq_wrap() -> None:
    c = feed_frames([(5, 5), (6, 6), (9, 9)])           # seq 7 and 8 lost
    assert (c.dropped, c.restarts) == (2, 0)
    # seq 65534, 65535, [0 lost], 1, [2, 3 lost], 4; step keeps counting
    c = feed_frames([(65534, 131070), (65535, 131071), (1, 131073), (4, 131076)])
    assert (c.dropped, c.restarts) == (3, 0)
    # a gap after a restart counts again: 0, 1, [2 lost], 3
    c = feed_frames([(100, 100), (0, 0), (1, 1), (3, 3)])
    assert (c.dropped, c.restarts) == (1, 1)
