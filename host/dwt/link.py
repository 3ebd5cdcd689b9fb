"""The serial link of lib/dwt/src/dwt/link.h (docs/protocol.md), in pure Python.

A frame on the wire is COBS(payload || crc16_xmodem(payload) little-endian) 0x00. The robot
sends one Telemetry frame (116-byte payload, schema version 3) per control step; the host
sends Start, Manual, Stop, Config, Chassis, Friction and AlphaSensor commands. The friction
compensation in force and the alpha sensor's configuration come back a nibble per frame
(SettingsPages; FrictionPages for the friction record alone).

`Reader` turns a byte stream (a serial port or any object with read()) into Telemetry
records and counts good, corrupt (COBS/CRC/length/version) and dropped (seq gap) frames,
and robot restarts (step going back: no frames counted dropped for those)."""
from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass, fields
from typing import Callable, Iterable, List, Optional, Protocol, Tuple

# 2: the friction record paged in status_page has the joint's too; 3: alpha_sensor added at
# the end, and the AlphaSensorRecord paged after the friction record
SCHEMA_VERSION = 3
MAX_PAYLOAD = 128

TYPE_TELEMETRY = 0x01
TYPE_START = 0x10
TYPE_MANUAL = 0x11
TYPE_STOP = 0x12
TYPE_CONFIG = 0x13
TYPE_CHASSIS = 0x14   # Manual's layout, carrying the chassis' (v6, w6)
TYPE_FRICTION = 0x15  # one motor's or the joint's friction compensation (while idle; kept in
#                       EEPROM)
TYPE_ALPHA_SENSOR = 0x16  # the alpha sensor's configuration (while idle; kept in EEPROM)

# Telemetry, field by field as in link.h (packed, little-endian).
TELEMETRY_FORMAT = "<BBHIHBBBBHHHfiiffffffffffffffhhhhhhhhhhHbbBBH"
TELEMETRY_SIZE = struct.calcsize(TELEMETRY_FORMAT)  # 116
_TELEMETRY = struct.Struct(TELEMETRY_FORMAT)

# Fault bits (Telemetry.faults).
FAULTS = {
    1 << 0: "command-timeout", 1 << 1: "bad-frame", 1 << 2: "watchdog-reset",
    1 << 3: "overrun", 1 << 4: "encoder", 1 << 5: "saturated", 1 << 6: "joystick-lost",
    1 << 7: "usb", 1 << 8: "hid-layout", 1 << 9: "deadman", 1 << 10: "tx-overflow",
    1 << 11: "encoder-1-silent", 1 << 12: "encoder-2-silent",
    1 << 13: "encoder-1-reversed", 1 << 14: "encoder-2-reversed", 1 << 15: "wheel-stalled",
}

FAULT_COMMAND_TIMEOUT = 1 << 0
FAULT_BAD_FRAME = 1 << 1
FAULT_OVERRUN = 1 << 3
FAULT_ENCODER = 1 << 4
FAULT_WHEEL_STALLED = 1 << 15
# The faults on which the firmware itself stops a run, and what each means for the robot.
# kFaultOverrun only in an Idle frame (stop_faults below).
STOP_FAULTS = {
    FAULT_OVERRUN: "a control step ran two periods over (hung, or starved by interrupts: "
                   "noise at a very high rate on an encoder line); the motors were off "
                   "from its second period on",
    FAULT_ENCODER: "an implausible count jump (noise on an encoder line), or the alpha sensor "
                   "silent for 0.25 s while the chassis reversed (the log's alpha_status "
                   "says which)",
    1 << 11: "motor 1 was driven hard while encoder 1 counted nothing (its cable unplugged, "
             "or the rotor blocked)",
    1 << 12: "motor 2 was driven hard while encoder 2 counted nothing (its cable unplugged, "
             "or the rotor blocked)",
    1 << 13: "motor 1 sped up against its drive: encoder 1 counts the wrong way (swap its "
             "A/B or UP/DN wires; `dwt check` finds this at rest)",
    1 << 14: "motor 2 sped up against its drive: encoder 2 counts the wrong way (swap its "
             "A/B or UP/DN wires; `dwt check` finds this at rest)",
    FAULT_WHEEL_STALLED: "a wheel did not turn under a fifth of its torque limit or more for 1.5 s "
                         "(blocked on the floor, or jammed; the wheel rates in the log say "
                         "which)",
}

# Telemetry.usb_state: firmware/usb_host.h UsbState (0x10 | n: enumeration step n).
USB_STATES = {
    0: "nothing plugged in", 1: "chip starting", 2: "no MAX3421E (no shield?)",
    3: "device seen, settling", 4: "bus reset", 6: "joystick running",
    7: "transfer error, re-enumerating", 8: "not a HID device with an interrupt-IN endpoint",
    9: "HID layout refused (no X, Y and button 1)",
}


def usb_state_name(code: int) -> str:
    if code & 0x10:
        return f"enumerating (step {code & 0x0F})"
    return USB_STATES.get(code, f"state {code}")

# Telemetry.state: dwt::LoopState, and link.h's kStateChassis (a Manual of the chassis)
STATE_IDLE, STATE_TRAJECTORY, STATE_MANUAL, STATE_CHASSIS = 0, 1, 2, 3
STATE_NAMES = {STATE_IDLE: "idle", STATE_TRAJECTORY: "trajectory", STATE_MANUAL: "manual",
               STATE_CHASSIS: "chassis"}
MANUAL_STATES = (STATE_MANUAL, STATE_CHASSIS)  # driven by a set-point (host or joystick)


def state_name(code: int) -> str:
    return STATE_NAMES.get(code, f"state {code}")


# dwt::Status (lib/dwt/src/dwt/params.h): why a command (or the boot's configuration) was
# refused, as Telemetry.last_status carries it.
STATUS_NAMES = {
    0: "Ok", 1: "BadGeometry", 2: "BadGear", 3: "BadLimit", 4: "BadMotor", 5: "BadGain",
    6: "BadPeriod", 7: "BadEncoder", 8: "BadTrajectory", 9: "BadMode", 10: "BadReference",
    11: "NotArmed", 12: "BadFriction", 13: "BadSensor",
}
STATUS_BAD_REFERENCE = 10   # e.g. a Chassis reversing while the alpha sensor does not read
STATUS_NOT_ARMED = 11
STATUS_BAD_FRICTION = 12
STATUS_BAD_SENSOR = 13      # an AlphaSensor out of range, or sent while not idle


def status_name(code: int) -> str:
    """dwt::Status's name, e.g. 'BadSensor' for 13."""
    return STATUS_NAMES.get(code, f"status {code}")


# Telemetry.alpha_sensor (link.h AlphaStatus, kAlphaCountsPerTurn; AlphaSensorRecord flags).
ALPHA_COUNTS = 16384        # the AS5047P's angle: 14 bits a turn
ALPHA_OFF, ALPHA_OK, ALPHA_ERROR, ALPHA_REFUSED = 0, 1, 2, 3
ALPHA_STATUS_NAMES = {ALPHA_OFF: "off", ALPHA_OK: "reading", ALPHA_ERROR: "error",
                      ALPHA_REFUSED: "refused (disagrees with the wheels)"}
ALPHA_ENABLED = 1 << 0      # read the sensor (D8 becomes its chip select)
ALPHA_REVERSED = 1 << 1     # its angle grows as alpha decreases


def alpha_status_name(code: int) -> str:
    return ALPHA_STATUS_NAMES.get(code, f"status {code}")


def alpha_counts(angle: int, zero: int, reversed: bool) -> int:
    """alpha in sensor counts, in [-8192, 8192): what dwt::alpha_of_reading (alpha_sensor.h)
    scales to [-pi, pi), from the angle read, the reading at alpha = 0 and the direction
    (the host's use: how far apart two readings are, in whole counts)."""
    d = (angle - zero) % ALPHA_COUNTS
    if reversed:
        d = -d % ALPHA_COUNTS
    return d - ALPHA_COUNTS if d >= ALPHA_COUNTS // 2 else d


def _alpha_flags(enabled: bool, reversed: bool) -> int:
    return (ALPHA_ENABLED if enabled else 0) | (ALPHA_REVERSED if reversed else 0)


@dataclass(frozen=True)
class Telemetry:
    """dwt::link::Telemetry (link.h), SI units as sent except the *_mA / *_mV fields."""
    type: int
    version: int
    seq: int
    step: int
    period_us: int
    state: int
    mode: int
    kind: int
    rx_rejects: int
    faults: int
    overruns: int
    step_cycles: int
    t: float
    count1: int
    count2: int
    v5_ref: float
    w5_ref: float
    thd1_ref: float
    thd2_ref: float
    thd1: float
    thd2: float
    x5_ref: float
    y5_ref: float
    x5: float
    y5: float
    th5: float
    alpha: float
    tau1: float
    tau2: float
    i1_mA: int
    i2_mA: int
    vtau1_mV: int
    vtau2_mV: int
    vemf1_mV: int
    vemf2_mV: int
    vf1_mV: int
    vf2_mV: int
    pwm1: int
    pwm2: int
    joy_buttons: int
    joy_x: int
    joy_y: int
    usb_state: int
    status_page: int = 0   # bits 0-3 the last refused dwt::Status, 4-7 nibble seq % 64 of the
    #                        FrictionRecord then the AlphaSensorRecord (0 past their 56)
    alpha_sensor: int = 0  # bits 0-13 the angle the alpha sensor read, 14-15 its status

    @property
    def last_status(self) -> int:
        """The last dwt::Status a command (or the boot) was refused with; 0 = none."""
        return self.status_page & 0x0F

    @property
    def alpha_angle(self) -> int:
        """The alpha sensor's angle this step, 0..16383 (ALPHA_COUNTS a turn; 0 unless
        alpha_status is ALPHA_OK or ALPHA_REFUSED)."""
        return self.alpha_sensor & 0x3FFF

    @property
    def alpha_status(self) -> int:
        """ALPHA_OFF (no sensor configured: alpha dead-reckoned), ALPHA_OK (this step's
        alpha is the sensor's), ALPHA_ERROR (configured, but this step's reading failed) or
        ALPHA_REFUSED (read, but the loop refuses the sensor: its readings disagreed with
        the wheels' dead reckoning; until a Stop, a joystick taking over or an AlphaSensor
        command)."""
        return self.alpha_sensor >> 14

    def pack(self) -> bytes:
        return _TELEMETRY.pack(*[getattr(self, f.name) for f in fields(self)])


TELEMETRY_FIELDS: Tuple[str, ...] = tuple(f.name for f in fields(Telemetry))
assert len(TELEMETRY_FIELDS) == len(TELEMETRY_FORMAT) - 1


def telemetry_offsets() -> List[int]:
    """Byte offset of each Telemetry field implied by TELEMETRY_FORMAT (for the C check)."""
    offs, pos = [], 0
    for code in TELEMETRY_FORMAT[1:]:
        offs.append(pos)
        pos += struct.calcsize("<" + code)
    return offs


class FrameError(ValueError):
    """A frame that fails COBS, CRC, length or version checks."""


class SchemaVersionError(FrameError):
    """A sound telemetry frame of another schema version: firmware and host do not match."""

    def __init__(self, version: int) -> None:
        super().__init__(f"telemetry schema version {version}, expected {SCHEMA_VERSION}")
        self.version = version


# ---- CRC and COBS --------------------------------------------------------------------------

def crc16(data: bytes) -> int:
    """CRC-16/XMODEM (poly 0x1021, init 0), as avr-libc's _crc_xmodem_update."""
    return binascii.crc_hqx(data, 0)


def cobs_encode(data: bytes) -> bytes:
    out = bytearray()
    block = bytearray()
    for b in data:
        if b == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(b)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of cobs_encode (no 0x00 delimiter). Raises FrameError."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise FrameError("zero byte inside a COBS frame")
        i += 1
        end = i + code - 1
        if end > n:
            raise FrameError("truncated COBS block")
        out += data[i:end]
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)


def encode_frame(payload: bytes) -> bytes:
    """payload -> COBS(payload || crc16 LE) 0x00."""
    if not 0 < len(payload) <= MAX_PAYLOAD:
        raise ValueError(f"payload length {len(payload)} outside 1..{MAX_PAYLOAD}")
    return cobs_encode(payload + struct.pack("<H", crc16(payload))) + b"\x00"


def decode_frame(frame: bytes) -> bytes:
    """One frame without its 0x00 delimiter -> payload. Raises FrameError."""
    raw = cobs_decode(frame)
    if len(raw) < 3:
        raise FrameError(f"frame too short ({len(raw)} bytes)")
    if len(raw) > MAX_PAYLOAD + 2:
        raise FrameError(f"frame too long ({len(raw)} bytes)")
    payload, (crc,) = raw[:-2], struct.unpack("<H", raw[-2:])
    if crc16(payload) != crc:
        raise FrameError("bad CRC")
    return payload


# ---- payloads ------------------------------------------------------------------------------

def decode_telemetry(payload: bytes) -> Telemetry:
    """A telemetry payload of this schema. A sound frame of another version is named as
    such (SchemaVersionError) whatever its length: schema 2's was 114 bytes."""
    if len(payload) >= 2 and payload[0] == TYPE_TELEMETRY and payload[1] != SCHEMA_VERSION:
        raise SchemaVersionError(payload[1])
    if len(payload) != TELEMETRY_SIZE:
        raise FrameError(f"telemetry payload of {len(payload)} bytes, expected {TELEMETRY_SIZE}")
    t = Telemetry(*_TELEMETRY.unpack(payload))
    if t.type != TYPE_TELEMETRY:
        raise FrameError(f"not a telemetry frame (type 0x{t.type:02x})")
    return t


def start_command(kind: int, mode: int, rho: float) -> bytes:
    """StartCommand payload: run trajectory `kind` (1..5) with controller `mode`."""
    return struct.pack("<BBBf", TYPE_START, kind, mode, rho)


def manual_command(mode: int, rho: float, v5: float, w5: float) -> bytes:
    return struct.pack("<BBfff", TYPE_MANUAL, mode, rho, v5, w5)


def chassis_command(mode: int, rho: float, v6: float, w6: float) -> bytes:
    """Manual reference of the chassis (chassis velocity control: v6 >= 0)."""
    return struct.pack("<BBfff", TYPE_CHASSIS, mode, rho, v6, w6)


def friction_command(motor: int, coulomb: float, viscous: float) -> bytes:
    """FrictionCommand payload: motor 1 or 2's compensation, c [N m] and b [N m s/rad] at
    the rotor, or (motor = JOINT_FRICTION) the carrier-chassis joint's, c and b at alpha.
    The robot refuses values outside dwt::friction_ok (joint_friction_ok for the joint),
    and any while running."""
    return struct.pack("<BBff", TYPE_FRICTION, motor, coulomb, viscous)


def alpha_sensor_command(enabled: bool, reversed: bool, zero: int) -> bytes:
    """AlphaSensorCommand payload: read the sensor (enabled) or not, its direction (reversed:
    its angle grows as alpha decreases) and zero, the angle it reads at alpha = 0. Raises
    ValueError for a zero outside 0..16383 (the robot refuses it with BadSensor)."""
    if isinstance(zero, bool) or not isinstance(zero, int) or not 0 <= zero < ALPHA_COUNTS:
        raise ValueError(f"the alpha sensor's zero must be an integer in 0..{ALPHA_COUNTS - 1} "
                         f"(its counts a turn), not {zero!r}")
    return struct.pack("<BBH", TYPE_ALPHA_SENSOR, _alpha_flags(enabled, reversed), zero)


def stop_command() -> bytes:
    return struct.pack("<B", TYPE_STOP)


def config_command(period_ms: int) -> bytes:
    return struct.pack("<BH", TYPE_CONFIG, period_ms)


def stop_faults(faults: int, state: int, prev_state: Optional[int]) -> int:
    """The STOP_FAULTS bits of one frame (prev_state: the state of the frame before it,
    None for the first). kFaultOverrun counts only in the Idle frame right after a running
    one: the step after a hung one stops the run there (and keeps the bit until a start),
    while a step that merely started late, in a run that goes on or while idle, stopped
    nothing."""
    stop = faults & sum(STOP_FAULTS)
    if state == STATE_IDLE and prev_state not in (None, STATE_IDLE):
        return stop
    return stop & ~FAULT_OVERRUN


def stop_reasons(faults: int) -> List[str]:
    """What each STOP_FAULTS bit set in `faults` means, in bit order."""
    return [why for bit, why in STOP_FAULTS.items() if faults & bit]


def fault_names(faults: int) -> List[str]:
    return [name for bit, name in FAULTS.items() if faults & bit]


# ---- the settings, a nibble per frame (link.h FrictionRecord, AlphaSensorRecord) ----------

SETTINGS_PAGES = 64   # frame seq carries nibble seq % 64 of the 28 bytes, 0 past them
FRICTION_PAGES = SETTINGS_PAGES
FRICTION_RECORD_BYTES = 24
ALPHA_RECORD_BYTES = 4
SETTINGS_BYTES = FRICTION_RECORD_BYTES + ALPHA_RECORD_BYTES   # nibbles 0..55
JOINT_FRICTION = 3    # friction_command's `motor` for the carrier-chassis joint


@dataclass(frozen=True)
class FrictionRecord:
    """The robot's friction compensation in force: c [N m] and b [N m s/rad] per rotor,
    and at the joint between the planet-carrier and the chassis (alpha)."""
    coulomb1: float
    viscous1: float
    coulomb2: float
    viscous2: float
    coulomb_joint: float = 0.0
    viscous_joint: float = 0.0

    def values(self) -> Tuple[float, ...]:
        return (self.coulomb1, self.viscous1, self.coulomb2, self.viscous2,
                self.coulomb_joint, self.viscous_joint)


@dataclass(frozen=True)
class AlphaSensorRecord:
    """The alpha sensor's configuration as the robot keeps it: zero, the angle it reads at
    alpha = 0 (0..16383), and the ALPHA_ENABLED / ALPHA_REVERSED flags."""
    zero: int = 0
    flags: int = 0

    @classmethod
    def of(cls, enabled: bool, reversed: bool, zero: int) -> "AlphaSensorRecord":
        return cls(zero, _alpha_flags(enabled, reversed))

    @property
    def enabled(self) -> bool:
        return bool(self.flags & ALPHA_ENABLED)

    @property
    def reversed(self) -> bool:
        return bool(self.flags & ALPHA_REVERSED)

    def command(self) -> bytes:
        """The AlphaSensor command that sets this record."""
        return alpha_sensor_command(self.enabled, self.reversed, self.zero)


@dataclass(frozen=True)
class Settings:
    """What status_page pages: the friction compensation, then the alpha sensor's."""
    friction: FrictionRecord
    alpha: AlphaSensorRecord


def decode_settings(raw: bytes) -> Settings:
    """The SETTINGS_BYTES bytes the pages carry -> the two records. The alpha record's
    reserved byte is not looked at (the robot sends 0 there)."""
    zero, flags, _reserved = struct.unpack("<HBB", raw[FRICTION_RECORD_BYTES:SETTINGS_BYTES])
    return Settings(FrictionRecord(*struct.unpack("<6f", raw[:FRICTION_RECORD_BYTES])),
                    AlphaSensorRecord(zero, flags))


class SettingsPages:
    """Rebuilds the records from status_page's high nibbles. They are complete after
    SETTINGS_PAGES frames of consecutive seq (a gap starts over: the nibbles of lost frames
    are unknown), and taken as settled when two complete cycles agree (a change mid-cycle
    would mix old and new bytes) and the nibbles past the records are 0 (as the robot sends
    them: anything else is not this layout)."""

    def __init__(self) -> None:
        self._nibbles: List[Optional[int]] = [None] * SETTINGS_PAGES
        self._last_seq: Optional[int] = None
        self._run = 0
        self._previous: Optional[bytes] = None
        self.settings: Optional[Settings] = None   # the settled ones, once there are

    def feed(self, t: Telemetry) -> Optional[Settings]:
        """One frame; returns the settled records once known (None before)."""
        if self._last_seq is not None and t.seq != (self._last_seq + 1) & 0xFFFF:
            self._nibbles = [None] * SETTINGS_PAGES
            self._run = 0
            self._previous = None
        self._last_seq = t.seq
        self._nibbles[t.seq % SETTINGS_PAGES] = t.status_page >> 4
        self._run += 1
        if self._run >= SETTINGS_PAGES and t.seq % SETTINGS_PAGES == SETTINGS_PAGES - 1:
            raw = bytes(n_lo | (n_hi << 4) for n_lo, n_hi in
                        zip(self._nibbles[0::2], self._nibbles[1::2]))  # type: ignore[operator]
            padding_ok = not any(raw[SETTINGS_BYTES:])
            if raw == self._previous and padding_ok:
                self.settings = decode_settings(raw)
            self._previous = raw
        return self.settings


class FrictionPages:
    """SettingsPages for the friction record alone (`dwt friction`, `dwt check`)."""

    def __init__(self) -> None:
        self.pages = SettingsPages()

    @property
    def record(self) -> Optional[FrictionRecord]:
        """The settled friction record, once there is one."""
        s = self.pages.settings
        return None if s is None else s.friction

    def feed(self, t: Telemetry) -> Optional[FrictionRecord]:
        """One frame; returns the settled record once known (None before)."""
        self.pages.feed(t)
        return self.record


# ---- the stream reader ---------------------------------------------------------------------

class ByteSource(Protocol):
    def read(self, size: int = ...) -> bytes: ...


@dataclass
class LinkCounters:
    good: int = 0      # telemetry frames decoded
    corrupt: int = 0   # frames refused: COBS, CRC, length, type or version
    dropped: int = 0   # frames missing according to seq gaps
    other: int = 0     # good frames of another type (ignored)
    bytes: int = 0
    restarts: int = 0  # robot resets seen (step went back; seq restarted uncounted)
    wrong_version: int = 0   # of the corrupt: sound frames of another schema version
    last_version: int = 0    # the version they carried
    before_rows: int = 0     # dropped or corrupt before a log's first row (set_aside)

    def set_aside(self) -> None:
        """At a log's first row: what was dropped or corrupt until then moves to before_rows.
        A session's rows start after its set-up, and the frames a port kept from before it
        was opened (the simulated robot's last 2 KiB, a USB-serial chip's buffer) come first,
        then the gap of those nobody heard: not losses of the log (a clean `dwt run` on the
        simulator said "597 dropped")."""
        self.before_rows += self.dropped + self.corrupt
        self.dropped = self.corrupt = 0

    def diagnosis(self) -> str:
        """Why no (or few) frames were decoded, when the counters tell: '' otherwise."""
        if self.wrong_version:
            return (f"{self.wrong_version} frames of telemetry schema {self.last_version}, "
                    f"this host reads schema {SCHEMA_VERSION}: flash the firmware of this "
                    "checkout or use the host of the firmware's")
        if self.good == 0 and self.bytes:
            return (f"{self.bytes} bytes received but no frame in them (a wrong baud rate, "
                    "or not this project's firmware?)")
        return ""


class StreamDecoder:
    """Splits a byte stream at 0x00 and decodes telemetry frames. Bytes before the first
    delimiter are discarded uncounted unless they form a good frame (we may have started
    mid-frame)."""

    def __init__(self, synced: bool = False) -> None:
        self.counters = LinkCounters()
        self._buf = bytearray()
        self._synced = synced
        self._last_seq: Optional[int] = None
        self._last_step = 0

    def feed(self, data: bytes) -> List[Telemetry]:
        out: List[Telemetry] = []
        self.counters.bytes += len(data)
        start = 0
        while True:
            z = data.find(b"\x00", start)
            if z < 0:
                self._buf += data[start:]
                if len(self._buf) > 4 * (MAX_PAYLOAD + 8):  # runaway garbage: count once
                    self._buf.clear()
                    if self._synced:
                        self.counters.corrupt += 1
                    self._synced = False
                return out
            chunk = bytes(self._buf) + data[start:z]
            self._buf.clear()
            start = z + 1
            if not self._synced:
                self._synced = True
                try:  # a whole first frame is kept; a partial one dropped uncounted
                    decode_telemetry(decode_frame(chunk))
                except FrameError:
                    continue
            if not chunk:
                continue  # idle delimiters
            t = self._decode(chunk)
            if t is not None:
                out.append(t)

    def _decode(self, chunk: bytes) -> Optional[Telemetry]:
        c = self.counters
        try:
            payload = decode_frame(chunk)
            if payload[0] != TYPE_TELEMETRY:
                c.other += 1
                return None
            t = decode_telemetry(payload)
        except SchemaVersionError as e:
            c.corrupt += 1
            c.wrong_version += 1
            c.last_version = e.version
            return None
        except FrameError:
            c.corrupt += 1
            return None
        if self._last_seq is not None:
            if t.step < self._last_step:
                # The robot restarted (e.g. a watchdog reset): seq and step begin at 0
                # again, so the seq gap says nothing about frames lost.
                c.restarts += 1
            else:
                gap = (t.seq - self._last_seq - 1) & 0xFFFF
                if 0 < gap < 0x8000:
                    c.dropped += gap
        self._last_seq, self._last_step = t.seq, t.step
        c.good += 1
        return t


class Reader:
    """Reads telemetry from a port-like object: read(n) returns what is there (possibly b"").
    Exceptions of the port (serial.SerialException, OSError) propagate to the caller."""

    def __init__(self, port: ByteSource, synced: bool = False, chunk: int = 4096,
                 in_waiting: Optional[Callable[[], int]] = None) -> None:
        self.port = port
        self.decoder = StreamDecoder(synced=synced)
        self._chunk = chunk
        self._in_waiting = in_waiting

    @property
    def counters(self) -> LinkCounters:
        return self.decoder.counters

    def poll(self) -> List[Telemetry]:
        """One read (blocking at most the port's timeout) -> the frames completed."""
        n = self._chunk
        if self._in_waiting is not None:
            n = max(1, min(self._chunk, self._in_waiting()))
        data = self.port.read(n)
        return self.decoder.feed(data) if data else []

    def write_command(self, payload: bytes) -> None:
        """Sends one command frame, after a 0x00: should the last write have been cut off
        mid-frame (Ctrl-C), the firmware drops that part instead of merging it with this
        one (a 0x00 with nothing before it is not a frame there, and is not counted)."""
        write = getattr(self.port, "write")
        write(b"\x00" + encode_frame(payload))
        flush = getattr(self.port, "flush", None)
        if flush is not None:
            flush()


def frames(payloads: Iterable[bytes]) -> bytes:
    """Concatenated frames (for tests and tools)."""
    return b"".join(encode_frame(p) for p in payloads)
