"""`dwt check`: a bring-up check of a robot over its serial port, from its telemetry.

Without motion: the link (frame rate, drops, CRC errors), the firmware's start-up status,
its faults at rest, the alpha sensor (off, reading, or failing: a failed check), the
friction compensation it applies and the USB host's state. With
motion (asked for, or --yes): a slow Manual reference (0.05 m/s straight ahead) for at
most 0.6 s, then Stop. The wiring
mistakes it finds are the ones that telemetry can tell:
- a motor that turns against its drive: a PWM of one sign, encoder counts of the other
  (motor leads or the encoder's A/B swapped, or the encoder mounted the other way). The
  closed loop then runs away, so the test stops at the first frames that show it;
- an encoder that counts nothing while its motor is driven (CLK not on INT0/INT1, or a
  blocked wheel);
- a current sense that reads nothing while the other motor's reads current (VPROPI not
  wired); when neither reads any it can only warn.
A motor and its encoder that are both reversed agree with each other and drive the wheel
backwards: only watching the robot tells that, so the check asks for it.
With --joystick it also asks for button 1 and the stick forward and right, and checks
that telemetry shows them, while the robot is held still."""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, TextIO

from . import friction, link, logger
from .alpha import DIRECTION_HINT, WIRING_HINT
from .drive import KEEPALIVE_S
from .runner import stop_and_close

SETTLE_S = 0.25          # wall time [s] the frames kept from before the open are read in
SETTLE_PERIODS = 3       # and at least this many control periods
SILENT_PERIODS = 4       # no frame for this long (and SETTLE_S) while settling: a reset
USB_RUNNING = 6           # link.USB_STATES: enumerated, polled
V5_TEST = 0.05            # m/s: a slow creep (2 wheel rad/s at r = 0.04 m)
MOTION_S = 0.6            # longest drive [s wall]
MIN_COUNTS = 5            # fewer counts than this while driven: the encoder counts nothing
MIN_CURRENT_A = 0.02      # a driven motor that accelerates its wheel draws more than this


PASS, FAIL, WARN, INFO = "PASS", "FAIL", "WARN", "INFO"   # only FAIL fails the check


@dataclass
class Item:
    status: str
    name: str
    text: str

    def line(self) -> str:
        return f"{self.status}  {self.name}: {self.text}"


def _passed(ok: bool) -> str:
    return PASS if ok else FAIL


def _frames(reader: link.Reader, seconds: float, stop: Callable[[List[link.Telemetry]], bool]
            = lambda fs: False, each: Callable[[], None] = lambda: None) -> List[link.Telemetry]:
    """Frames read for `seconds` of wall time, or until stop(frames) says so; `each` runs
    after every read (it may send commands)."""
    got: List[link.Telemetry] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end and not stop(got):
        got += reader.poll()
        each()
    return got


def _settle(reader: link.Reader, first: link.Telemetry, boot_timeout: float) -> bool:
    """Reads and leaves out what the port kept from before it was opened: a USB-serial
    chip's buffer, or the simulated robot's last 2 KiB after it ran with no host
    (sim/README.md), then a gap in seq to the frames of now; neither is the link's doing.
    Should the frames then stop (the open reset the Uno: its bootloader is silent, 1.5 s
    for Optiboot; `dwt-robot-sim --reset-on-open`), the firmware's first frame is waited
    for, up to boot_timeout, and the settling starts over. False if none came."""
    period = first.period_us * 1e-6
    settle = max(SETTLE_S, SETTLE_PERIODS * period)
    silence = max(SETTLE_S, SILENT_PERIODS * period)
    flowing = max(0.1, 2 * period)
    last = time.monotonic()
    end = last + settle
    while True:
        if reader.poll():
            last = time.monotonic()
        now = time.monotonic()
        if now >= end and now - last <= flowing:
            return True
        if now - last > silence:
            if not _frames(reader, boot_timeout, lambda fs: bool(fs)):
                return False
            last = time.monotonic()
            end = last + settle


def check_link(reader: link.Reader, frames: List[link.Telemetry], seconds: float) -> Item:
    c = reader.counters
    period = frames[-1].period_us * 1e-6
    expected = seconds / period
    text = (f"{len(frames)} frames in {seconds:g} s at {period * 1e3:g} ms, "
            f"{c.dropped} dropped, {c.corrupt} corrupt")
    return Item(_passed(c.dropped == 0 and c.corrupt == 0 and len(frames) >= 0.8 * expected),
                "link", text)


def check_rest(last: link.Telemetry) -> List[Item]:
    items = []
    if last.last_status:
        items.append(Item(FAIL, "firmware", f"it refused its configuration or the last "
                          f"command (dwt::Status {last.last_status}, "
                          f"{link.status_name(last.last_status)}); the motors stay off"))
    else:
        items.append(Item(PASS, "firmware", f"schema {last.version}, state {last.state}, "
                          f"step {last.step}"))
    faults = link.fault_names(last.faults)
    bad = [f for f in faults if f in ("encoder", "overrun", "watchdog-reset")]
    items.append(Item(_passed(not bad), "faults at rest", ", ".join(faults) or "none"))
    items.append(Item(INFO, "usb", link.usb_state_name(last.usb_state)))
    return items


def check_alpha(frames: List[link.Telemetry]) -> Item:
    """The alpha sensor over the frames at rest: off (nothing to check: alpha is
    dead-reckoned), reading (alpha as the latest frame has it), or failing. A sensor that
    reads now but failed in some of the frames warns: a loose contact fails now and then."""
    last = frames[-1]
    failed = sum(f.alpha_status == link.ALPHA_ERROR for f in frames)
    if last.alpha_status == link.ALPHA_OFF and not failed:
        return Item(INFO, "alpha sensor", "off: alpha is dead-reckoned, and `dwt drive "
                    "--chassis` goes forward only (`dwt alpha --help` sets one up)")
    if last.alpha_status == link.ALPHA_OK:
        text = (f"reading (alpha = {math.degrees(last.alpha):+.2f} deg, angle "
                f"{last.alpha_angle})")
        if failed:
            return Item(WARN, "alpha sensor", f"{text}, but {failed} of {len(frames)} "
                        f"readings failed: {WIRING_HINT}")
        return Item(PASS, "alpha sensor", text)
    if last.alpha_status == link.ALPHA_REFUSED:
        return Item(FAIL, "alpha sensor", "refused by the firmware: its readings disagreed "
                    f"with the wheels while driving; {DIRECTION_HINT}")
    return Item(FAIL, "alpha sensor", f"enabled, but {failed} of {len(frames)} readings "
                f"failed: {WIRING_HINT}; `dwt alpha --off` disables it")


def check_friction(reader: link.Reader, timeout: float = 12.0) -> Item:
    """The friction compensation the robot applies (kept in its EEPROM): worth knowing at
    bring-up, since values that do not fit the robot (another robot's, or stale) make it
    track worse than none would."""
    try:
        r = friction.read(reader, timeout)
    except friction.FrictionError as e:
        return Item(WARN, "friction", f"not read: {e}")
    if not any(r.values()):
        return Item(INFO, "friction", "no compensation (see `dwt friction --help`)")
    return Item(INFO, "friction", f"compensating {friction.format_record(r)} (from its "
                "EEPROM; `dwt friction --clear` drops it)")


def _motor(f: link.Telemetry, i: int) -> tuple:
    return (f.pwm1, f.count1, f.i1_mA) if i == 1 else (f.pwm2, f.count2, f.i2_mA)


def against_drive(frames: List[link.Telemetry], i: int) -> bool:
    """Motor i has turned MIN_COUNTS or more against the sign of its PWM."""
    driven = [f for f in frames if f.state == link.STATE_MANUAL]
    if len(driven) < 2:
        return False
    pwm = sum(_motor(f, i)[0] for f in driven)
    counts = _motor(driven[-1], i)[1] - _motor(driven[0], i)[1]
    return pwm * counts < 0 and abs(counts) >= MIN_COUNTS


def _manual_for(reader: link.Reader, seconds: float, v5: float,
                stop: Callable[[List[link.Telemetry]], bool], rho: float = 10.0
                ) -> List[link.Telemetry]:
    """Manual (v5, 0) kept alive for `seconds` of wall time or until stop(frames), then Stop
    (also when anything goes wrong); the frames read meanwhile."""
    sent = [-1.0]

    def keep_alive() -> None:
        now = time.monotonic()
        if now - sent[0] >= KEEPALIVE_S:
            reader.write_command(link.manual_command(0, rho, v5, 0.0))
            sent[0] = now

    try:
        return _frames(reader, seconds, stop, keep_alive)
    finally:
        reader.write_command(link.stop_command())


def check_motion(reader: link.Reader) -> List[Item]:
    def runaway(fs: List[link.Telemetry]) -> bool:
        return against_drive(fs, 1) or against_drive(fs, 2)

    frames = _manual_for(reader, MOTION_S, V5_TEST, runaway)
    frames += _frames(reader, 0.2)
    driven = [f for f in frames if f.state == link.STATE_MANUAL]
    if len(driven) < 2:
        return [Item(FAIL, "motion", "the robot never took the Manual reference "
                     f"({len(driven)} frames in Manual); see the faults above")]
    items = []
    # Motor 1's current is sampled when the step before wrote its pwm (the firmware's ADC
    # alternation, fit.firmware_timings): row j's is under row j-2's pwm. So the currents
    # of the driven rows are those of the rows from the first Manual one to two after the
    # last; a runaway stopped after a few frames leaves motor 1 fewer driven readings.
    idx = [k for k, f in enumerate(frames) if f.state == link.STATE_MANUAL]
    sensed = frames[idx[0]:idx[-1] + 3]
    amps = {i: max(abs(_motor(f, i)[2]) for f in sensed) / 1000.0 for i in (1, 2)}
    for i in (1, 2):
        pwm = sum(_motor(f, i)[0] for f in driven) / len(driven)
        counts = _motor(driven[-1], i)[1] - _motor(driven[0], i)[1]
        if against_drive(driven, i):
            items.append(Item(FAIL, f"motor {i}", f"turned against its drive (mean PWM "
                              f"{pwm:+.0f}, {counts:+d} counts): swap motor {i}'s leads, or "
                              f"encoder {i}'s A and B"))
        elif abs(counts) < MIN_COUNTS:
            items.append(Item(FAIL, f"motor {i}", f"encoder {i} counted {counts:+d} while "
                              f"driven (mean PWM {pwm:+.0f}): its CLK output not on the "
                              "INT pin (firmware/pins.h), or the wheel is blocked"))
        else:
            items.append(Item(PASS, f"motor {i}", f"PWM and encoder agree (mean PWM "
                              f"{pwm:+.0f}, {counts:+d} counts)"))
        items.append(current_item(i, amps[i], amps[3 - i]))
    items.append(Item(INFO, "direction", "the robot should have crept forward, the way its "
                      "planet carrier faces: if it went backwards, both a motor and its "
                      "encoder are reversed"))
    return items


STICK_HALF = 64          # of the telemetry's -127..127: the stick at least half way


def check_joystick(reader: link.Reader, last: link.Telemetry, seconds: float,
                   out: TextIO) -> List[Item]:
    """Button 1, the stick forward and to the right, seen in telemetry within `seconds`.
    Meanwhile a Manual (0, 0) is kept alive: the host has the robot, so the joystick cannot
    drive it (commands.cpp), but its state still reaches telemetry. Stop afterwards also
    disarms it (a fresh press of button 1 is needed to drive)."""
    if last.usb_state != USB_RUNNING:
        return [Item(FAIL, "joystick", f"none running ({link.usb_state_name(last.usb_state)})")]
    print(f"Press and hold button 1, push the stick forward, then to the right, then let "
          f"go (within {seconds:g} s); the robot is held still meanwhile.", file=out,
          flush=True)
    wanted = {"button 1": lambda f: bool(f.joy_buttons & 1),
              "stick forward": lambda f: f.joy_y >= STICK_HALF,
              "stick right": lambda f: f.joy_x >= STICK_HALF}
    seen: Dict[str, link.Telemetry] = {}
    looked = [0]   # frames already looked at

    def all_seen(fs: List[link.Telemetry]) -> bool:
        for f in fs[looked[0]:]:
            for name, test in wanted.items():
                if name not in seen and test(f):
                    seen[name] = f
        looked[0] = len(fs)
        return len(seen) == len(wanted)

    _manual_for(reader, seconds, 0.0, all_seen)  # held still
    return [Item(PASS, name, f"seen (buttons 0x{seen[name].joy_buttons:x}, x {seen[name].joy_x},"
                 f" y {seen[name].joy_y})") if name in seen else
            Item(FAIL, name, f"not seen within {seconds:g} s") for name in wanted]


def current_item(i: int, amps: float, other: float) -> Item:
    """Both motors are driven alike, so one current sense that reads nothing while the
    other reads current is a wiring fault. When neither reads any, the check cannot tell:
    a real DRV8801's VPROPI may carry the current during the PWM on-time only, and at the
    test's few percent of duty that can round to 0 (sim/plant.cpp)."""
    if amps >= MIN_CURRENT_A:
        return Item(PASS, f"current {i}", f"up to {amps:.3f} A while driven")
    if other >= MIN_CURRENT_A:
        return Item(FAIL, f"current {i}", f"up to {amps:.3f} A while driven, against "
                    f"{other:.3f} A on motor {3 - i}: VPROPI {i} not reaching its analog input "
                    "(firmware/pins.h)")
    return Item(WARN, f"current {i}", f"up to {amps:.3f} A while driven, and none on motor "
                f"{3 - i} either: both VPROPI unwired, or too little duty to read; watch "
                "i1_A/i2_A in `dwt log` while driving faster")


def run_checks(reader: link.Reader, motion: bool, out: TextIO = sys.stdout,
               boot_timeout: float = 15.0, joystick: Optional[float] = None,
               prompts: TextIO = sys.stderr) -> List[Item]:
    """Prints each item as it is decided; returns them all."""
    items: List[Item] = []

    def say(new: List[Item]) -> None:
        for it in new:
            print(it.line(), file=out, flush=True)
        items.extend(new)

    first = _frames(reader, boot_timeout, lambda fs: bool(fs))
    if not first:
        say([Item(FAIL, "link", logger.no_frame(boot_timeout, reader.counters))])
        return items
    # Stop in any case: motors off for the checks at rest, and the firmware's NotArmed
    # (from every boot on, and after a command time-out) cleared for the motion test.
    reader.write_command(link.stop_command())
    if not _settle(reader, first[-1], boot_timeout):
        say([Item(FAIL, "link", "the telemetry stopped after the first frame")])
        return items
    reader.write_command(link.stop_command())   # again: a reset by the open lost the first
    seconds = 1.0
    reader.counters.dropped = reader.counters.corrupt = 0
    frames = _frames(reader, seconds)
    if not frames:
        say([Item(FAIL, "link", "the telemetry stopped after the first frame")])
        return items
    say([check_link(reader, frames, seconds)])
    say(check_rest(frames[-1]))
    say([check_alpha(frames)])
    if joystick is not None:
        say(check_joystick(reader, frames[-1], joystick, prompts))
    if motion:
        say(check_motion(reader))
    else:
        say([Item(INFO, "motion", "not tested (--no-motion)")])
    say([check_friction(reader)])  # last: it reads 6.4 to 9.6 s of frames at 50 ms
    return items


def confirm(stream_in: TextIO, out: TextIO) -> bool:
    print("The motion test drives the robot forward at 0.05 m/s for up to 0.6 s "
          "(about 3 cm). Give it room or lift it. Go on? [y/N] ", end="", file=out, flush=True)
    return stream_in.readline().strip().lower() in ("y", "yes")


def run_cli(args: argparse.Namespace) -> int:
    motion = not args.no_motion
    if motion and not args.yes:
        if not sys.stdin.isatty():
            print("dwt check: error: the motion test needs --yes (or a terminal to ask on), "
                  "or --no-motion", file=sys.stderr)
            return 2
        if not confirm(sys.stdin, sys.stderr):
            motion = False
    port = logger.open_port(args.port, args.baud)
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    try:
        items = run_checks(reader, motion, boot_timeout=args.timeout,
                           joystick=args.joystick_seconds if args.joystick else None)
    finally:
        stop_and_close(reader, port)
    failed = [it for it in items if it.status == FAIL]
    warned = [it for it in items if it.status == WARN]
    decided = sum(it.status in (PASS, FAIL, WARN) for it in items)
    print(f"{len(failed)} of {decided} checks failed" if failed else
          f"no check failed, {len(warned)} to look at" if warned else "all checks passed",
          file=sys.stderr)
    return 1 if failed else 0
