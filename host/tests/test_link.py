"""The serial link decoder against link.h (through the C shim) and known vectors."""
from __future__ import annotations

import ctypes
import math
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
                usb_state=3, status_page=0, alpha_sensor=0)
    vals.update(kw)
    return link.Telemetry(**vals)  # type: ignore[arg-type]


def test_layout_matches_the_c_struct(native: ctypes.CDLL) -> None:
    assert native.dwt_link_sizeof_telemetry() == link.TELEMETRY_SIZE == 116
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
    # docs/protocol.md, schema 3: alpha_sensor, a u16, is the last field, at offset 114
    assert link.TELEMETRY_FIELDS[-1] == "alpha_sensor"
    assert (offs[n - 1], sizes[n - 1]) == (114, 2)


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


# ---- schema 3: the alpha sensor ----------------------------------------------------------

def alpha_layout(native: ctypes.CDLL) -> "list[int]":
    out = (ctypes.c_size_t * 32)()
    n = native.dwt_link_alpha_layout(out, 32)
    return list(out[:n])


def test_the_alpha_sensor_structs_match_the_c_ones(native: ctypes.CDLL) -> None:
    (rec_size, rec_zero, rec_flags, rec_reserved, cmd_size, cmd_flags, cmd_zero, cmd_type,
     enabled, reversed_, turn, off, ok, error, refused, friction_size,
     max_command) = alpha_layout(native)
    assert (rec_size, rec_zero, rec_flags, rec_reserved) == (link.ALPHA_RECORD_BYTES, 0, 2, 3)
    assert friction_size == link.FRICTION_RECORD_BYTES
    assert link.SETTINGS_BYTES == friction_size + rec_size == 28
    assert (cmd_size, cmd_flags, cmd_zero, cmd_type) == (4, 1, 2, link.TYPE_ALPHA_SENSOR)
    assert (enabled, reversed_) == (link.ALPHA_ENABLED, link.ALPHA_REVERSED)
    assert (turn, off, ok, error, refused) == (link.ALPHA_COUNTS, link.ALPHA_OFF,
                                               link.ALPHA_OK, link.ALPHA_ERROR,
                                               link.ALPHA_REFUSED)
    assert len(link.alpha_sensor_command(True, False, 0)) == cmd_size <= max_command


def test_the_alpha_sensor_command_bytes_and_ranges() -> None:
    # type 0x16, flags (bit 0 enabled, bit 1 reversed), u16 zero little-endian
    assert link.alpha_sensor_command(True, True, 0x2A5C) == bytes([0x16, 3, 0x5C, 0x2A])
    assert link.alpha_sensor_command(False, True, 16383) == bytes([0x16, 2, 0xFF, 0x3F])
    assert link.alpha_sensor_command(True, False, 0) == bytes([0x16, 1, 0, 0])
    for bad in (16384, -1, 70000, 1.0, True, None):
        with pytest.raises(ValueError, match=r"0\.\.16383"):
            link.alpha_sensor_command(True, False, bad)  # type: ignore[arg-type]
    r = link.AlphaSensorRecord.of(False, True, 99)
    assert (r.zero, r.flags, r.enabled, r.reversed) == (99, 2, False, True)
    assert r.command() == bytes([0x16, 2, 99, 0])


def test_the_alpha_sensor_field() -> None:
    t = sample(alpha_sensor=(1 << 14) | 16383)
    assert (t.alpha_angle, t.alpha_status) == (16383, link.ALPHA_OK)
    t = link.StreamDecoder(synced=True).feed(link.encode_frame(
        sample(alpha_sensor=(2 << 14)).pack()))[0]
    assert (t.alpha_angle, t.alpha_status) == (0, link.ALPHA_ERROR)
    assert link.decode_telemetry(sample(alpha_sensor=0x4321).pack()).alpha_sensor == 0x4321
    assert link.decode_telemetry(sample(alpha_sensor=0x4321).pack()[:-2] + b"\x21\x43"
                                 ).alpha_angle == 0x0321
    assert [link.alpha_status_name(s) for s in range(3)] == ["off", "reading", "error"]


def test_a_schema_2_frame_is_another_version_not_garbage() -> None:
    """Schema 2's frames were 114 bytes: they are named by their version, not counted as
    bytes without a frame (which would send the user after the baud rate)."""
    old = bytearray(sample().pack()[:114])   # schema 2: 114 bytes, version 2
    old[1] = 2
    dec = link.StreamDecoder(synced=True)
    assert dec.feed(link.encode_frame(bytes(old)) * 3) == []
    c = dec.counters
    assert (c.corrupt, c.wrong_version, c.last_version) == (3, 3, 2)
    assert "frames of telemetry schema 2, this host reads schema 3" in c.diagnosis()
    with pytest.raises(link.FrameError, match="payload of 115 bytes"):   # ours, cut short
        link.decode_telemetry(sample().pack()[:115])


@pytest.mark.parametrize("zero", [0, 1, 5000, 8191, 8192, 16383])
@pytest.mark.parametrize("reversed_", [False, True])
def test_alpha_counts_as_the_library(native: ctypes.CDLL, zero: int,
                                     reversed_: bool) -> None:
    """link.alpha_counts are the counts that dwt::alpha_of_reading scales to radians."""
    for angle in list(range(0, 16384, 97)) + [zero, (zero + 8192) % 16384,
                                              (zero + 8191) % 16384, (zero - 1) % 16384]:
        got = native.dwt_alpha_of_reading(angle, zero, int(reversed_))
        want = link.alpha_counts(angle, zero, reversed_) * (2 * math.pi / 16384)
        assert got == want, (angle, zero)
        assert -8192 <= link.alpha_counts(angle, zero, reversed_) < 8192
    # half a turn from the zero is -pi, not +pi ([-pi, pi)); one count past the zero is
    # +1 count, or -1 reversed
    assert link.alpha_counts((zero + 8192) % 16384, zero, reversed_) == -8192
    assert link.alpha_counts((zero + 1) % 16384, zero, reversed_) == (-1 if reversed_ else 1)


def test_the_status_names_are_the_librarys(native: ctypes.CDLL) -> None:
    from dwt import model
    codes = sorted(link.STATUS_NAMES)
    assert codes == list(range(len(codes))) and link.STATUS_NAMES[13] == "BadSensor"
    assert all(model.status_name(c) != "unknown" for c in codes)
    assert model.status_name(codes[-1] + 1) == "unknown"   # none beyond BadSensor
    assert model.status_name(link.STATUS_BAD_SENSOR) == "bad alpha sensor configuration"
    assert model.status_name(link.STATUS_BAD_REFERENCE) == "bad reference"


def c_pages(native: ctypes.CDLL, status: int, friction: bytes, alpha: bytes,
            seqs: "range") -> "list[link.Telemetry]":
    """Frames whose status_page is the library's status_page() of the two records."""
    f = (ctypes.c_uint8 * 24).from_buffer_copy(friction)
    a = (ctypes.c_uint8 * 4).from_buffer_copy(alpha)
    return [sample(seq=q & 0xFFFF, step=q, status_page=native.dwt_link_status_page(
        status, f, a, q & 0xFFFF)) for q in seqs]


@pytest.mark.parametrize("start", [0, 37, 65500])
def test_the_pages_of_the_library_give_both_records_back(native: ctypes.CDLL,
                                                         start: int) -> None:
    friction = link.FrictionRecord(0.0021, 1.9e-6, 0.0032, 7.5e-7, 0.006, 0.025)
    raw = struct.pack("<6f", *friction.values())
    frames = c_pages(native, 12, raw, struct.pack("<HBB", 0x2A5C, 3, 0), range(start, start + 200))
    pages = link.SettingsPages()
    got = [pages.feed(t) for t in frames]
    s = got[-1]
    assert s is not None and s.alpha == link.AlphaSensorRecord(0x2A5C, 3)
    assert s.friction == link.FrictionRecord(*struct.unpack("<6f", raw))
    assert s.alpha.enabled and s.alpha.reversed
    assert {t.last_status for t in frames} == {12}
    first = next(i for i, r in enumerate(got) if r is not None)
    assert 128 <= first + 1 <= 191     # two whole cycles from a page 0
    # the friction pager, on the same frames, as before
    fp = link.FrictionPages()
    assert [fp.feed(t) for t in frames][-1] == s.friction


def test_the_pages_need_zeros_past_the_28_bytes_and_two_agreeing_cycles(
        native: ctypes.CDLL) -> None:
    raw = bytes(24)
    frames = c_pages(native, 0, raw, struct.pack("<HBB", 100, 1, 0), range(0, 256))
    # nibble 56 (past the alpha record) not 0: not this layout
    bad = [t if t.seq % 64 != 56 else sample(seq=t.seq, step=t.step, status_page=0x10)
           for t in frames]
    pages = link.SettingsPages()
    assert all(pages.feed(t) is None for t in bad)
    # the zero changed (100 -> 300, 0x0064 -> 0x012C) at seq 50, among its nibbles (48-51):
    # the first cycle reads byte 24 old and byte 25 new, zero 0x0164 = 356, never taken;
    # the new one is, once two whole cycles of it agree (seq 64-127, 128-191)
    mixed = frames[:50] + c_pages(native, 0, raw, struct.pack("<HBB", 300, 1, 0),
                                  range(50, 256))
    pages = link.SettingsPages()
    got = [pages.feed(t) for t in mixed]
    assert all(r is None for r in got[:191])
    assert got[191] is not None and got[191].alpha == link.AlphaSensorRecord(300, 1)
