"""`dwt alpha`: the alpha sensor, an AS5047P magnetic angle sensor on the joint between the
planet-carrier and the chassis (the encoder on alpha that the report's §5 lacked).

Enabled, the firmware reads it at every control step and takes alpha from it instead of
dead-reckoning it (eq. 103): alpha = (the angle read - zero) x 2 pi / 16384, the other way
round when reversed, on the branch nearest the last alpha. While it reads, `dwt drive
--chassis` may reverse. Its CSn is D8, which the USB host shield's GPX output also drives
until the shield's trace to D8 is cut (firmware/pins.h), so a sensor that does not answer
once enabled is switched off again (the configuration it had is restored).

The robot keeps the configuration (enabled, reversed, zero) in its EEPROM and pages it in
telemetry after the friction record (link.SettingsPages): reading it takes two whole cycles
of 64 frames, 6.4 to 9.6 s at 50 ms, as for `dwt friction`. Setting it is refused while
the robot runs.

    with open_port(...) as port:
        robot = Robot(link.Reader(port))
        held = robot.settings(15.0).alpha          # what the robot keeps
        zero_here(robot, reversed=False)           # alpha = 0 where the chassis is now"""
from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Callable, List, Optional, Sequence, Tuple, TypeVar

from . import link, logger

SENSOR_WAIT_S = 3.0     # robot time [s] a sensor just enabled has to read (status ok)
ENABLE_RESEND = 20      # frames: the AlphaSensor that enables is sent again while the status
#                         stays off this long (a lost frame)
STORE_RESEND = link.SETTINGS_PAGES   # frames: the record's command sent again (a lost or
#                                      refused frame) while the pages do not show it
ZERO_FRAMES = 10        # readings averaged by --zero (0.5 s at 50 ms)
HOLD_SPREAD = 20        # counts (0.44 deg): a reading further from the mean: the chassis moved
ZERO_TOLERANCE = 2      # counts: |alpha| the robot may show at its new zero
COUNT_RAD = 2 * math.pi / link.ALPHA_COUNTS

# A sensor whose readings the firmware refused (link.ALPHA_REFUSED): they disagreed with
# the wheels' dead reckoning while the robot drove.
DIRECTION_HINT = ("a sensor counting alpha the wrong way, or a magnet slipped on its shaft: "
                  "turn the carrier to the left by hand, `dwt alpha` must show alpha growing; "
                  "else zero it again (`dwt alpha --zero`, with --reversed if it fell)")
WIRING_HINT = ("check its wiring (CSn on D8, SCK, MISO, MOSI, supply) and that the USB host "
               "shield's GPX trace to D8 is cut (firmware/pins.h: with the trace in place "
               "the MAX3421E drives D8 too)")

T = TypeVar("T")


class AlphaError(RuntimeError):
    """The robot did not answer, refused, runs, or the sensor fails."""


def circular_mean(angles: Sequence[int]) -> int:
    """The mean of sensor angles (0..16383) on the circle, rounded to a count: readings on
    both sides of the wrap (16383, 0) average next to it, not half a turn away."""
    if not angles:
        raise ValueError("no angles to average")
    s = sum(math.sin(a * COUNT_RAD) for a in angles)
    c = sum(math.cos(a * COUNT_RAD) for a in angles)
    return round(math.atan2(s, c) / COUNT_RAD) % link.ALPHA_COUNTS


def wrapped(alpha: float) -> float:
    """alpha [rad] on [-pi, pi): the robot's alpha is continuous, whole turns included."""
    return (alpha + math.pi) % (2 * math.pi) - math.pi


def format_record(r: link.AlphaSensorRecord) -> str:
    return (f"{'enabled' if r.enabled else 'disabled'}, zero {r.zero}, "
            f"{'reversed' if r.reversed else 'not reversed'}")


def format_reading(t: link.Telemetry) -> str:
    """What the frame says of the sensor: off, reading (the angle, alpha), error or
    refused."""
    if t.alpha_status == link.ALPHA_OK:
        return (f"reading: angle {t.alpha_angle} of {link.ALPHA_COUNTS}, alpha "
                f"{math.degrees(t.alpha):+.2f} deg")
    if t.alpha_status == link.ALPHA_OFF:
        return "off: alpha is dead-reckoned (eq. 103)"
    if t.alpha_status == link.ALPHA_ERROR:
        return "error: it is enabled but its readings fail"
    if t.alpha_status == link.ALPHA_REFUSED:
        return (f"refused: it reads angle {t.alpha_angle}, but its readings disagreed with "
                "the wheels while driving, so alpha is dead-reckoned until a Stop or a "
                f"fresh press of button 1 ({DIRECTION_HINT})")
    return f"unknown status {t.alpha_status}"


def _robot_seconds(t: link.Telemetry, since: link.Telemetry) -> float:
    return ((t.step - since.step) & 0xFFFFFFFF) * t.period_us * 1e-6


class Robot:
    """The frames of one `dwt alpha` session. Every frame goes through the settings pages;
    once `configuring`, a frame that shows the robot running, or a refusal of our
    AlphaSensor (BadSensor, or three refused frames), raises AlphaError."""

    def __init__(self, reader: link.Reader) -> None:
        self.reader = reader
        self.pages = link.SettingsPages()
        self.last: Optional[link.Telemetry] = None
        self.configuring = False
        self.statuses = [0, 0, 0, 0]   # frames seen per alpha status
        self._rejects: Optional[int] = None  # rx_rejects before our first command
        self._sending: Optional[link.AlphaSensorRecord] = None

    def see(self, t: link.Telemetry) -> None:
        self.last = t
        self.pages.feed(t)
        self.statuses[t.alpha_status] += 1
        if self.configuring:
            self.check(t)

    def check(self, t: link.Telemetry) -> None:
        """AlphaError if `t` shows the robot running or our command refused."""
        if t.state != link.STATE_IDLE:
            raise AlphaError(f"the robot is running ({link.state_name(t.state)}): stop it "
                             "first (it takes the alpha sensor's configuration only while "
                             "idle)")
        refused = self.refused(t)
        if refused and t.last_status == link.STATUS_BAD_SENSOR:
            raise AlphaError("the robot refused the alpha sensor's configuration (dwt::Status "
                             "BadSensor: a value out of range, or it was not idle)")
        if refused >= 3:   # one could be a frame garbled on the way; three are not
            raise AlphaError(f"the robot refused {refused} AlphaSensor commands "
                             "(kFaultBadFrame): not idle, or a firmware without the alpha "
                             "sensor")

    @property
    def changed(self) -> bool:
        """An AlphaSensor command has been sent in this session."""
        return self._sending is not None

    def refused(self, t: link.Telemetry) -> int:
        """Command frames the robot refused since our first (rx_rejects wraps at 256)."""
        return 0 if self._rejects is None else (t.rx_rejects - self._rejects) & 0xFF

    def until(self, done: Callable[[link.Telemetry], Optional[T]], timeout: float,
              why: Callable[[], str]) -> T:
        """Frames until done(frame) gives a value (returned), for at most `timeout` s of
        wall time; then AlphaError(why()), or the no-frame message if none came at all."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for t in self.reader.poll():
                self.see(t)
                got = done(t)
                if got is not None:
                    return got
        if self.last is None:
            raise AlphaError(logger.no_frame(timeout, self.reader.counters))
        raise AlphaError(why())

    def first_frame(self, timeout: float) -> link.Telemetry:
        return self.until(lambda t: t, timeout, lambda: "")

    def settings(self, timeout: float) -> link.Settings:
        """The records the robot pages, once settled."""
        return self.until(lambda t: self.pages.settings, timeout, lambda: (
            f"no complete settings record in the frames of {timeout:g} s (frames lost, or a "
            "firmware without the alpha sensor)"))

    def send(self, r: link.AlphaSensorRecord) -> None:
        """The AlphaSensor command of `r`. A new record starts the pages over: what they
        settle on next comes from frames after it."""
        assert self.last is not None
        if self._rejects is None:
            self._rejects = self.last.rx_rejects
        if r != self._sending:
            self.pages = link.SettingsPages()
            self._sending = r
        self.reader.write_command(r.command())

    def store(self, r: link.AlphaSensorRecord, timeout: float) -> None:
        """Sends `r` until the pages show it kept (the robot stores it in its EEPROM)."""
        self.send(r)
        frames = [0]

        def kept(t: link.Telemetry) -> Optional[bool]:
            s = self.pages.settings
            if s is not None and s.alpha == r:
                return True
            frames[0] += 1
            if frames[0] % STORE_RESEND == 0:
                self.send(r)
            return None

        def why() -> str:
            s = self.pages.settings
            held = "no settled record" if s is None else f"it holds {format_record(s.alpha)}"
            assert self.last is not None
            return (f"the robot did not take {format_record(r)} within {timeout:g} s ({held}, "
                    f"{self.refused(self.last)} command frames refused meanwhile)")

        self.until(kept, timeout, why)

    def readings(self, n: int, timeout: float) -> List[link.Telemetry]:
        """The next n frames in which the sensor read (status ok); more failed readings
        than that is AlphaError, so is an off sensor."""
        ok: List[link.Telemetry] = []
        failed = [0]

        def enough(t: link.Telemetry) -> Optional[bool]:
            if t.alpha_status == link.ALPHA_OK:
                ok.append(t)
            elif t.alpha_status == link.ALPHA_OFF:
                raise AlphaError("the alpha sensor went off")
            else:
                failed[0] += 1
                if failed[0] > n:
                    raise AlphaError(f"{failed[0]} of {failed[0] + len(ok)} of the alpha "
                                     f"sensor's readings failed: {WIRING_HINT}")
            return True if len(ok) >= n else None

        self.until(enough, timeout, lambda: f"only {len(ok)} readings of the alpha sensor "
                   f"within {timeout:g} s")
        return ok

    def wait_reading(self, resend: Optional[link.AlphaSensorRecord], timeout: float) -> None:
        """Frames until the sensor reads, for SENSOR_WAIT_S of robot time; `resend` is sent
        again while the status stays off (the command that enables it, if we sent one)."""
        assert self.last is not None
        since = self.last
        seen = [0, 0, 0, 0]

        def reading(t: link.Telemetry) -> Optional[bool]:
            seen[t.alpha_status] += 1
            if t.alpha_status == link.ALPHA_OK:
                return True
            if resend is not None and t.alpha_status == link.ALPHA_OFF and \
                    seen[link.ALPHA_OFF] % ENABLE_RESEND == 0:
                self.send(resend)
            if _robot_seconds(t, since) >= SENSOR_WAIT_S:
                raise AlphaError(why())
            return None

        def why() -> str:
            if seen[link.ALPHA_ERROR] or not seen[link.ALPHA_OFF]:
                return (f"the alpha sensor does not answer: no reading in {SENSOR_WAIT_S:g} s "
                        f"({seen[link.ALPHA_ERROR]} failed); {WIRING_HINT}")
            return (f"the robot did not enable the alpha sensor: its status stayed off for "
                    f"{SENSOR_WAIT_S:g} s")

        self.until(reading, timeout, why)


def restoring(robot: Robot, held: link.AlphaSensorRecord, timeout: float,
              change: Callable[[], T]) -> T:
    """change(), and should it fail (AlphaError), the configuration `held` set again: a
    failed command leaves the robot as it was. The error says whether that was confirmed."""
    try:
        return change()
    except KeyboardInterrupt:
        # Ctrl-C or SIGTERM (cli.py) between our first command and its confirmation: the
        # robot may hold a half-done change (a silent sensor enabled, a zero not checked),
        # kept in its EEPROM. It gets what it had, then the interrupt goes on (exit 130);
        # a second Ctrl-C abandons the restore.
        if robot.changed and robot.last is not None and \
                robot.last.state == link.STATE_IDLE:
            robot.configuring = False
            print(f"dwt alpha: interrupted: setting what the robot had again "
                  f"({format_record(held)}; Ctrl-C again to leave it as it is) ...",
                  file=sys.stderr, flush=True)
            try:
                robot.store(held, timeout)
                print(f"dwt alpha: interrupted: the robot keeps what it had "
                      f"({format_record(held)})", file=sys.stderr)
            except AlphaError as again:
                print(f"dwt alpha: interrupted: restoring what it had ({format_record(held)}) "
                      f"was not confirmed ({again}): `dwt alpha --port PORT` shows what it "
                      "holds", file=sys.stderr)
        raise
    except AlphaError as e:
        if not robot.changed:   # nothing was sent: nothing to restore
            raise
        if robot.last is not None and robot.last.state != link.STATE_IDLE:
            raise AlphaError(f"{e}; what it had ({format_record(held)}) is not set again "
                             "while it runs: `dwt alpha --port PORT` shows what it holds") \
                from None
        try:
            robot.configuring = False   # a refusal seen above must not stop the restore
            robot.store(held, timeout)
            after = f"; the robot keeps what it had ({format_record(held)})"
        except AlphaError as again:
            after = (f"; restoring what it had ({format_record(held)}) was not confirmed "
                     f"({again}): `dwt alpha --port PORT` shows what it holds")
        raise AlphaError(f"{e}{after}") from None


def _enable_first(robot: Robot, reversed: bool, timeout: float) -> None:
    """A sensor that does not read yet: enabled (zero 0 when it was off) and read once."""
    assert robot.last is not None
    if robot.last.alpha_status == link.ALPHA_OK:
        return
    if robot.last.alpha_status == link.ALPHA_OFF:
        enable = link.AlphaSensorRecord.of(True, reversed, 0)
        robot.send(enable)
        robot.wait_reading(enable, timeout)
    else:
        robot.wait_reading(None, timeout)


def zero_here(robot: Robot, reversed: bool, timeout: float = 15.0
              ) -> Tuple[link.AlphaSensorRecord, List[int], float]:
    """alpha = 0 where the chassis stands now (straight behind the planet-carrier): the
    circular mean of ZERO_FRAMES readings as the zero, stored, and confirmed by the robot's
    own alpha. Returns the record, the readings and the robot's alpha [rad] after."""
    held = robot.settings(timeout).alpha
    assert robot.last is not None
    robot.configuring = True
    robot.check(robot.last)   # idle?

    def change() -> Tuple[link.AlphaSensorRecord, List[int], float]:
        _enable_first(robot, reversed, timeout)
        angles = [t.alpha_angle for t in robot.readings(ZERO_FRAMES, timeout)]
        zero = circular_mean(angles)
        spread = max(abs(link.alpha_counts(a, zero, False)) for a in angles)
        if spread > HOLD_SPREAD:
            raise AlphaError(f"the readings spread over +-{spread} counts "
                             f"({math.degrees(spread * COUNT_RAD):.2f} deg) around {zero}: "
                             "hold the chassis still, straight behind the planet-carrier, "
                             "and zero again")
        want = link.AlphaSensorRecord.of(True, reversed, zero)
        robot.store(want, timeout)
        after = robot.readings(ZERO_FRAMES, timeout)
        alpha = sum(wrapped(t.alpha) for t in after) / len(after)
        if abs(alpha) > ZERO_TOLERANCE * COUNT_RAD:
            raise AlphaError(f"with zero {zero} the robot reads alpha "
                             f"{math.degrees(alpha):+.3f} deg, not 0 within {ZERO_TOLERANCE} "
                             "counts: did the chassis move?")
        return want, angles, alpha

    return restoring(robot, held, timeout, change)


def configure(robot: Robot, want: link.AlphaSensorRecord, timeout: float = 15.0
              ) -> link.Telemetry:
    """Sets `want` (--set-zero, --off) and confirms it: kept (the pages), and the sensor
    reading (enabled) or off. Returns the last frame."""
    held = robot.settings(timeout).alpha
    assert robot.last is not None
    robot.configuring = True
    robot.check(robot.last)

    def change() -> link.Telemetry:
        if want.enabled and robot.last is not None and \
                robot.last.alpha_status == link.ALPHA_OFF:
            robot.send(want)
            robot.wait_reading(want, timeout)   # before waiting for the pages: D8
        robot.store(want, timeout)
        if want.enabled:
            robot.wait_reading(None, timeout)
        else:
            robot.until(lambda t: t.alpha_status == link.ALPHA_OFF or None, timeout,
                        lambda: "the robot stored the sensor as disabled but still reads it")
        assert robot.last is not None
        return robot.last

    return restoring(robot, held, timeout, change)


def show(robot: Robot, timeout: float = 15.0) -> Tuple[List[str], bool]:
    """The lines `dwt alpha` prints, and whether the sensor reads or is off (not failing)."""
    s = robot.settings(timeout)
    t = robot.last
    assert t is not None
    lines = [f"alpha sensor: {format_reading(t)}"]
    n = sum(robot.statuses)
    failed = robot.statuses[link.ALPHA_ERROR]
    if failed and t.alpha_status != link.ALPHA_ERROR:
        lines.append(f"  {failed} of the last {n} readings failed: {WIRING_HINT}")
    lines.append(f"stored: {format_record(s.alpha)}")
    return lines, t.alpha_status != link.ALPHA_ERROR


def run_cli(args: argparse.Namespace) -> int:
    if args.reversed and args.zero is False and args.set_zero is None:
        print("dwt alpha: error: --reversed goes with --zero or --set-zero", file=sys.stderr)
        return 2
    port = logger.open_port(args.port, args.baud)
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    robot = Robot(reader)
    try:
        robot.first_frame(args.timeout)
        if args.zero:
            r, angles, alpha = zero_here(robot, args.reversed, args.timeout)
            spread = max(abs(link.alpha_counts(a, r.zero, False)) for a in angles)
            out = [f"set: {format_record(r)} (the circular mean of {len(angles)} readings, "
                   f"all within +-{spread} counts of it); the robot reads alpha "
                   f"{math.degrees(alpha):+.3f} deg"]
            ok = True
        elif args.set_zero is not None or args.off:
            if args.off:   # the zero and the direction kept for the next --set-zero
                base = robot.settings(args.timeout).alpha
                want = link.AlphaSensorRecord.of(False, base.reversed, base.zero)
            else:
                want = link.AlphaSensorRecord.of(True, args.reversed, args.set_zero)
            t = configure(robot, want, args.timeout)
            out = [f"set: {format_record(want)}; the sensor: {format_reading(t)}"]
            ok = True
        else:
            out, ok = show(robot, args.timeout)
    except AlphaError as e:
        print(f"dwt: error: {e}", file=sys.stderr)
        return 1
    finally:
        port.close()
    for line in out:
        print(line)
    if not ok:
        print(f"dwt: error: the alpha sensor is enabled but does not read: {WIRING_HINT}",
              file=sys.stderr)
        return 1
    return 0


DESCRIPTION = """\
The alpha sensor: an AS5047P magnetic angle sensor on the joint between the planet-carrier
and the chassis (alpha, the angle between them; the report's §5 names the encoder on alpha
its robot lacked). Enabled, the firmware reads it at every control step and takes alpha
from it instead of dead-reckoning it, and `dwt drive --chassis` may then reverse. The robot
keeps its configuration (enabled, zero, reversed) in its EEPROM.

Wiring: the sensor shares the SPI bus with the USB host shield (SCK D13, MISO D12, MOSI
D11); its CSn goes to D8, the only pin left, and only once the shield's GPX trace to D8 is
cut (GPX is an output of the shield's MAX3421E: with the trace in place both drive D8).
firmware/pins.h has the pins. A sensor that does not answer once enabled is switched off
again by this command (the configuration the robot had is restored).

Without an option: print the sensor's status (off, reading or error), the angle it reads
(0..16383, 16384 a turn) and alpha from the latest frame, and the stored configuration
(read from telemetry: 6.4 to 9.6 s at 50 ms). --zero: the robot idle, hold the chassis
straight behind the planet-carrier (alpha = 0); the sensor is enabled if it is off, the
angle of 10 readings is averaged and stored as the zero, and the robot's alpha must then
read 0 within 2 counts. --set-zero sets a zero explicitly, --off disables the sensor
(keeping the zero). Only while the robot is idle.

reversed: the sensor's angle grows as alpha decreases (the sensor or its magnet mounted the
other way round). alpha grows as the planet-carrier turns to the left (counter-clockwise,
seen from above) against the chassis. After --zero, turn the carrier a little to the left
by hand and run `dwt alpha`: alpha must show > 0; if it shows < 0, zero again with
--reversed.

Exit 0 ok, 1 when the robot does not answer, refuses, runs, or the sensor fails, 2 on bad
arguments, 130 when interrupted (a change under way is undone first)."""


def add_parser(sub: "argparse._SubParsersAction", counts: Callable[[str], float],
               positive: Callable[[str], float], baud: Callable[[str], float]) -> None:
    p = sub.add_parser("alpha", description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyACM0")
    p.add_argument("--baud", type=baud, default=500000,
                   help="baud rate, 50..4000000 (default 500000, the firmware's rate)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--zero", action="store_true",
                   help="alpha = 0 where the chassis is now (held straight behind the "
                        "planet-carrier): enables the sensor and stores the mean angle it "
                        "reads as its zero")
    g.add_argument("--set-zero", type=counts, default=None, metavar="N",
                   help="enable the sensor with zero N (0..16383: the angle it reads at "
                        "alpha = 0)")
    g.add_argument("--off", action="store_true",
                   help="disable the sensor (alpha dead-reckoned again); the zero is kept")
    p.add_argument("--reversed", action="store_true",
                   help="with --zero or --set-zero: the sensor's angle grows as alpha "
                        "decreases (see above)")
    p.add_argument("--timeout", type=positive, default=15.0,
                   help="wait at most this long [s] for the robot, per step (default 15)")
