"""`dwt drive`: the robot driven from the PC with Manual (v5, w5) references, from the
keyboard, from a script of timed set-points or along a path of waypoints (dwt.path: the
host closes a pose loop on the firmware's pose estimate), and logged like `dwt log`.

The firmware stops the robot 200 ms after the last Manual it received
(kFaultCommandTimeout), so the set-point is re-sent every KEEPALIVE_S. Whatever ends the
session sends Stop: q, the script's end, Ctrl-C, SIGTERM, a lost port or an error. If the
PC itself dies, that time-out stops the robot. So does the PC once no good frame has come
for TELEMETRY_LOST_S while driving (the robot's TX line broken, a line so noisy that every
frame fails its CRC): it stops re-sending, since a script or path, whose clock runs on the
frames, would otherwise hold its last set-point for ever, and nothing shows the robot.

With --chassis the set-points are the chassis' (v6, w6). It reverses (v6 < 0) only while
the alpha sensor reads (`dwt alpha`): the firmware refuses a reversing Chassis otherwise
(BadReference), since a dead-reckoned alpha would diverge, and stops a reversing chassis
whose sensor stops reading (kFaultEncoder). So the keys stop at v6 = 0 unless the latest
frame shows the sensor reading, a script that reverses is refused on a robot whose sensor
does not read, and either refusal or stop by the firmware ends the drive."""
from __future__ import annotations

import argparse
import math
import os
import select
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, List, Optional, TextIO, Tuple

from . import link, logger, model
from .alpha import DIRECTION_HINT, WIRING_HINT
from .path import (END_GRACE_S, END_TOLERANCE_M, PathError, PathFollower, PathLimits,
                   WaypointPath, parse_waypoints)
from .runner import (BAD_FRAMES_REFUSED, REFUSED_OR_NOISE, RESTARTED, SessionDriver, not_set_up,
                     read_script, stop_and_close)

KEEPALIVE_S = 0.1           # Manual re-sent at least this often (the firmware waits 200 ms)
# A script's or a path's clock starts at the first frame that shows the robot running our
# Manual: frames that came before it are not the drive's (a simulator's pty keeps seconds
# of them while nobody reads it). None within this many seconds (wall time: stale frames
# come in a burst): the robot does not take it.
TAKE_S = 5.0
# Driving, no good frame for this long (wall time; 10 periods at 50 ms): the set-point is
# no longer sent, and the drive ends with Stop (exit 1). Until a frame has shown the robot
# running our Manual, TAKE_S instead: a set-up done on frames from before the port's open
# is followed by the reset's silence (a bootloader's 1.5 s), and then done again.
TELEMETRY_LOST_S = 0.5
V_STEP, W_STEP = 0.1, 0.5   # one key press [m/s], [rad/s]


def firmware_limits() -> Tuple[float, float]:
    """The largest |v5| and |w5| a Manual may carry (ControlLoop::manual refuses more): the
    wheel-rate limit at both wheels, r x 25 rad/s, and 2 v / l5 turning on the spot."""
    p = model.params()
    v = p.r * p.wheel_rate_limit
    return v, 2 * v / p.l5


@dataclass(frozen=True)
class Setpoint:
    v5: float = 0.0   # m/s, forward > 0
    w5: float = 0.0   # rad/s, left (counter-clockwise) > 0


FORWARD_ONLY = ("the chassis only goes forward (V6 >= 0) unless its alpha sensor reads: "
                "without it alpha is dead-reckoned, and reversing would make that estimate "
                "diverge (`dwt alpha --help` sets one up)")


class ScriptError(ValueError):
    """A drive script that cannot be run; the message names the line."""


@dataclass(frozen=True)
class Script:
    """Timed set-points, one line each: `T V5 W5` (s, m/s, rad/s) holds from robot time T
    until the next line; the last line is `T stop`, where the drive ends. Times start at
    0 or later (zero before the first line) and increase; '#' starts a comment."""
    times: Tuple[float, ...]
    points: Tuple[Setpoint, ...]
    end: float
    reverse_line: Optional[int] = None   # the first line with V5 < 0 (chassis: reversing)

    @classmethod
    def parse(cls, text: str, v_max: float, w_max: float,
              forward_only: bool = False) -> "Script":
        times: List[float] = []
        points: List[Setpoint] = []
        end: Optional[float] = None
        reverse_line: Optional[int] = None
        for n, raw in enumerate(text.splitlines(), 1):
            words = raw.split("#", 1)[0].split()
            if not words:
                continue
            if end is not None:
                raise ScriptError(f"line {n}: after the `stop` line")
            try:
                t = float(words[0])
                if words[1:] == ["stop"]:
                    values: Tuple[float, ...] = ()
                elif len(words) == 3:
                    values = (float(words[1]), float(words[2]))
                else:
                    raise ValueError
            except ValueError:
                raise ScriptError(f"line {n}: expected `T V5 W5` or `T stop`: {raw.strip()!r}") \
                    from None
            if not all(math.isfinite(x) for x in (t, *values)):
                raise ScriptError(f"line {n}: not a finite number: {raw.strip()!r}")
            if t < 0 or (times and t <= times[-1]):
                raise ScriptError(f"line {n}: times must start at 0 or later and increase")
            if not values:
                end = t
                continue
            v5, w5 = values
            if abs(v5) > v_max or abs(w5) > w_max:
                raise ScriptError(f"line {n}: |v5| <= {v_max:g} m/s and |w5| <= {w_max:g} "
                                  f"rad/s (--v-max, --w-max): {raw.strip()!r}")
            if v5 < 0 and reverse_line is None:
                if forward_only:
                    raise ScriptError(f"line {n}: {FORWARD_ONLY}: {raw.strip()!r}")
                reverse_line = n
            times.append(t)
            points.append(Setpoint(v5, w5))
        if end is None:
            raise ScriptError("no `T stop` line: a script must say when it ends")
        return cls(tuple(times), tuple(points), end, reverse_line)

    def at(self, t: float) -> Optional[Setpoint]:
        """The set-point at robot time t; None from the end on."""
        if t >= self.end:
            return None
        held = Setpoint()
        for ti, p in zip(self.times, self.points):
            if ti > t:
                break
            held = p
        return held


def path_summary(f: PathFollower) -> str:
    """The end of a path drive, by the pose estimate."""
    ex, ey = f.path.end
    where = f"{f.end_error():.3f} m from the last waypoint ({ex:g}, {ey:g}) by the pose estimate"
    late = f.elapsed - f.path.duration
    if f.arrived:
        return f"path done: {where}, {late:.2f} s after the path's {f.path.duration:.2f} s"
    return (f"dwt drive: warning: path ended {END_GRACE_S:g} s after its time without coming "
            f"within {END_TOLERANCE_M:g} m: {where}")


class Keys:
    """Bytes from a terminal in cbreak mode -> actions: arrow up / w faster, down / s
    slower (then backwards), left / a and right / d turn, space / x stop (both 0), q quit.
    Escape sequences may arrive split across reads."""
    LETTERS = {b"w": "up", b"s": "down", b"a": "left", b"d": "right", b" ": "zero",
               b"x": "zero", b"q": "quit"}
    ARROWS = {b"A": "up", b"B": "down", b"C": "right", b"D": "left"}

    def __init__(self) -> None:
        self._pending = b""

    def feed(self, data: bytes) -> List[str]:
        buf, out = self._pending + data, []
        i = 0
        while i < len(buf):
            if buf[i:i + 1] == b"\x1b":
                if len(buf) - i < 3 and buf[i + 1:i + 2] in (b"", b"[", b"O"):
                    break  # the rest of the sequence is still coming
                if buf[i + 1:i + 2] not in (b"[", b"O"):
                    i += 1  # a lone Esc: ignored
                    continue
                if buf[i + 2:i + 3] in self.ARROWS:
                    out.append(self.ARROWS[buf[i + 2:i + 3]])
                i += 3  # other sequences (function keys ...) are ignored
                continue
            action = self.LETTERS.get(buf[i:i + 1].lower())
            if action is not None:
                out.append(action)
            i += 1
        self._pending = buf[i:]
        return out


def apply_key(sp: Setpoint, action: str, v_max: float, w_max: float) -> Setpoint:
    """One key's effect, within the caps; values are rounded to the step's grid so that
    pressing up then down comes back to exactly 0."""
    def step(x: float, d: float, cap: float) -> float:
        return max(-cap, min(cap, round((x + d) / abs(d)) * abs(d)))
    if action == "up":
        return Setpoint(step(sp.v5, V_STEP, v_max), sp.w5)
    if action == "down":
        return Setpoint(step(sp.v5, -V_STEP, v_max), sp.w5)
    if action == "left":
        return Setpoint(sp.v5, step(sp.w5, W_STEP, w_max))
    if action == "right":
        return Setpoint(sp.v5, step(sp.w5, -W_STEP, w_max))
    if action == "zero":
        return Setpoint()
    return sp


@dataclass
class ManualDriver(SessionDriver):
    """After the session set-up: Manual(mode, rho, v5, w5) on every change of the set-point
    and at least every KEEPALIVE_S of wall time, until the source says quit (phase
    "done"). The set-point comes from `keys` (a function returning the terminal's new
    bytes), from `script` (at the robot time since driving began) or from `path` (the pose
    loop, on every frame's pose estimate at that robot time)."""
    mode: int = 0
    rho: float = 10.0
    v_max: float = 0.5
    w_max: float = 2.5
    chassis: bool = False  # set-points are the chassis' (v6, w6): chassis velocity control
    script: Optional[Script] = None
    path: Optional[PathFollower] = None
    keys: Optional[Callable[[], bytes]] = None
    notify: Callable[[str], None] = lambda text: None   # a notice for the user, once each
    boot_timeout: float = 15.0
    clock: Callable[[], float] = time.monotonic
    setpoint: Setpoint = Setpoint()
    last: Optional[link.Telemetry] = None
    acked_phases: Tuple[str, ...] = ("config", "driving")
    _decoder: Keys = field(default_factory=Keys)
    _sent: Optional[Setpoint] = None
    _sent_at: float = -math.inf
    _step0: int = 0               # the step of the first frame running our Manual
    _driving_since: float = 0.0  # clock() when the set-up was done
    _began: Optional[float] = None
    _frame_at: float = 0.0        # clock() at the last good frame
    _moved: bool = False  # a frame has shown our Manual running
    _rejects: Optional[int] = None  # rx_rejects as driving began
    _told_forward: bool = False     # the keys were held at v6 = 0, and the user told why
    alpha_lost: bool = False        # the firmware stopped a reversing chassis: no alpha
    alpha_refused: bool = False     # ... because it refused the sensor (link.ALPHA_REFUSED)

    def began(self) -> bool:
        # Driving, but no frame has shown our Manual running: nothing is logged and the
        # script's clock has not started; a robot that restarted is set up again.
        return self.phase not in ("boot", "config") and (self.phase != "driving" or
                                                         self._moved)

    def may_reverse(self) -> bool:
        """The chassis may reverse: the latest frame shows the alpha sensor reading (the
        firmware's own rule is a reading within the last 0.25 s)."""
        return self.last is not None and self.last.alpha_status == link.ALPHA_OK

    def reversing(self) -> bool:
        """The set-point last sent reverses the chassis."""
        return self.chassis and self._sent is not None and self._sent.v5 < 0

    def _sensor_state(self) -> str:
        return "no frame yet" if self.last is None else \
            link.alpha_status_name(self.last.alpha_status)

    def on_frame(self, t: link.Telemetry) -> None:
        self.last = t
        self._frame_at = self.clock()
        if self.setup(t):
            self.enter("driving")
            self._driving_since = self.clock()
            self._rejects = t.rx_rejects
            if (self.chassis and self.script is not None and
                    self.script.reverse_line is not None and not self.may_reverse()):
                self.phase = "no-reverse"   # before anything moved
        if self.phase == "driving":
            if t.state in link.MANUAL_STATES and not self._moved:
                self._moved = True
                self._step0 = t.step  # the script's or path's time 0
            elif self._moved and t.faults & link.FAULT_COMMAND_TIMEOUT:
                # A Manual came too late (this PC stalled for over 200 ms): the robot
                # stopped. Sending set-points again would set it going by itself, with
                # nobody having asked; the session ends instead.
                self.phase = "timed-out"
            if (self.reversing() and self._rejects is not None and
                    t.rx_rejects != self._rejects and
                    t.last_status == link.STATUS_BAD_REFERENCE):
                self.phase = "reverse-refused"   # the firmware saw no alpha reading
            self.note_faults(t)
            if self.stopped_by:  # the firmware stopped it on a fault: the same, with why
                self.alpha_lost = bool(self.stopped_by & link.FAULT_ENCODER and
                                       self.reversing() and t.alpha_status != link.ALPHA_OK)
                self.alpha_refused = self.alpha_lost and t.alpha_status == link.ALPHA_REFUSED
                self.phase = "faulted"
        if self.phase == "driving" and (self.script is not None or self.path is not None):
            if not self._moved and self.clock() - self._driving_since > TAKE_S:
                self.phase = "not-taken"
                return
            # The clock starts with the robot running our Manual (its first line till then).
            elapsed = (t.step - self._step0) * t.period_us * 1e-6 if self._moved else 0.0
            if self.script is not None:
                sp = self.script.at(elapsed)
            else:
                assert self.path is not None
                vw = self.path.step(elapsed, t.x5, t.y5, t.th5)
                sp = None if vw is None else Setpoint(*vw)
            if sp is None:
                self.phase = "done"
            else:
                self.setpoint = sp

    def on_poll(self) -> bool:
        now = self.clock()
        if self._began is None:
            self._began = now
        if self.keys is not None:
            for action in self._decoder.feed(self.keys()):
                if action == "quit":
                    self.phase = "done"
                elif self.phase == "driving":  # keys typed before would start it moving
                    self.setpoint = self._forward_unless_sensed(
                        apply_key(self.setpoint, action, self.v_max, self.w_max))
        if self.phase in ("boot", "config") and now - self._began > self.boot_timeout:
            self.phase = "no-robot"
        if self.phase == "driving" and now - self._frame_at > self.lost_after():
            self.phase = "no-telemetry"
        if self.phase == "driving" and (self.setpoint != self._sent or
                                        now - self._sent_at >= KEEPALIVE_S):
            sp = self.setpoint
            command = link.chassis_command if self.chassis else link.manual_command
            self.send(command(self.mode, self.rho, sp.v5, sp.w5), "manual")
            self._sent, self._sent_at = sp, now
        return self.phase in ("done", "refused", "no-robot", "restarted", "timed-out",
                              "faulted", "no-reverse", "reverse-refused", "not-taken",
                              "no-telemetry")

    def lost_after(self) -> float:
        """The seconds without a good frame that end the drive (TELEMETRY_LOST_S)."""
        return TELEMETRY_LOST_S if self._moved else TAKE_S

    def _forward_unless_sensed(self, sp: Setpoint) -> Setpoint:
        """A key's set-point; for the chassis, v6 held at 0 instead of reversing while the
        alpha sensor does not read (the user told why, once)."""
        if not self.chassis or sp.v5 >= 0 or self.may_reverse():
            return sp
        if not self._told_forward:
            self._told_forward = True
            self.notify(f"dwt drive: v6 stays at 0: the chassis reverses only while its alpha "
                        f"sensor reads (it is {self._sensor_state()}); `dwt alpha --help`")
        return Setpoint(0.0, sp.w5)

    def keep(self, t: link.Telemetry) -> bool:
        # From the first frame that shows our Manual running (older ones are not the
        # drive's). The frame that ended the drive on a fault, a time-out or a refusal is
        # kept: the log then shows why (dwt plot marks a stop on a fault).
        return (self.phase == "driving" and self._moved) or \
            self.phase in ("done", "faulted", "timed-out", "reverse-refused")

    def until(self, t: link.Telemetry) -> bool:
        return self.phase in ("done", "refused", "restarted", "timed-out", "faulted",
                              "no-reverse", "reverse-refused", "not-taken")


class DriveStatus:
    """The set-point against the measured (v5, w5), the state and faults: one line,
    rewritten in place on a terminal, else a line a second."""

    def __init__(self, stream: Optional[TextIO]) -> None:
        self.stream = stream
        self.tty = bool(stream is not None and stream.isatty())
        self._h = model.output_matrix()
        self._last = 0.0

    def show(self, drv: ManualDriver, counters: link.LinkCounters, now: float) -> None:
        if self.stream is None or now - self._last < (0.2 if self.tty else 1.0):
            return
        self._last = now
        t, sp = drv.last, drv.setpoint
        if t is None:
            text = "waiting for the robot's telemetry ..."
        else:
            if drv.chassis:  # the chassis' own twist, from the carrier's and alpha
                v, w = model.chassis_twist(t.alpha, (t.thd1, t.thd2))
            else:
                v, w = self._h @ [t.thd1, t.thd2]
            name = "6" if drv.chassis else "5"
            state = link.state_name(t.state)
            faults = ",".join(link.fault_names(t.faults)) or "none"
            text = (f"v{name} {sp.v5:+.2f} m/s (robot {v:+.2f})  w{name} {sp.w5:+.2f} rad/s "
                    f"(robot {w:+.2f})  {state}  faults {faults}  frames {counters.good}, dropped "
                    f"{counters.dropped}, corrupt {counters.corrupt}")
            if drv.path is not None:
                text = f"{drv.path.progress()}  {text}"
        try:
            self.stream.write("\r" + text + "\x1b[K" if self.tty else text + "\n")
            self.stream.flush()
        except (OSError, ValueError):
            self.stream = None

    def note(self, text: str) -> None:
        """A line of its own, under the status line (which a terminal then rewrites)."""
        if self.stream is None:
            return
        try:
            self.stream.write(("\r\x1b[K" if self.tty else "") + text + "\n")
            self.stream.flush()
        except (OSError, ValueError):
            self.stream = None

    def end(self) -> None:
        if self.stream is not None and self.tty:
            try:
                self.stream.write("\n")
            except (OSError, ValueError):
                pass


HELP_KEYS = ("keys: up/w faster, down/s slower or back, left/a right/d turn, space/x stop, "
             "q quit")


class Terminal:
    """stdin in cbreak mode (keys one at a time, no echo; Ctrl-C still a signal) while in
    use, restored on exit; `read()` returns the bytes typed since the last call."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self._saved: Optional[list] = None

    def __enter__(self) -> "Terminal":
        import termios
        import tty
        self._saved = termios.tcgetattr(self.fd)
        tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc: object) -> None:
        import termios
        if self._saved is not None:
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def read(self) -> bytes:
        data = b""
        while select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:   # end of input: as if q
                return data + b"q"
            data += chunk
        return data


def load_path(args: argparse.Namespace) -> PathFollower:
    """The follower for --path FILE and the --path-* limits; ValueError (PathError) with a
    one-line reason, naming the line of a bad waypoint."""
    text = read_script(Path(args.path))
    try:
        waypoints = parse_waypoints(text)
        limits = PathLimits(args.path_speed, args.path_accel, args.path_turn_rate,
                            args.path_turn_accel)
        return PathFollower(WaypointPath(waypoints, limits), args.v_max, args.w_max)
    except PathError as e:
        raise PathError(f"{args.path}: {e}") from None


def run_cli(args: argparse.Namespace) -> int:
    script, follower = None, None
    if args.path is not None:
        try:
            follower = load_path(args)
        except ValueError as e:
            print(f"dwt drive: error: {e}", file=sys.stderr)
            return 2
    elif args.script is not None:
        try:
            text = read_script(Path(args.script))
        except ValueError as e:
            print(f"dwt drive: error: {e}", file=sys.stderr)
            return 2
        try:
            script = Script.parse(text, args.v_max, args.w_max)
        except ScriptError as e:
            print(f"dwt drive: error: {args.script}: {e}", file=sys.stderr)
            return 2
    elif not sys.stdin.isatty():
        print("dwt drive: error: the keyboard needs a terminal on stdin (or give --script or "
              "--path)",
              file=sys.stderr)
        return 2
    port = logger.open_port(args.port, args.baud)
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    drv = ManualDriver(reader, args.period_ms, mode=model.CONTROLLERS[args.controller],
                       rho=args.rho, v_max=args.v_max, w_max=args.w_max, script=script,
                       path=follower, chassis=args.chassis,
                       boot_timeout=args.timeout)
    status = DriveStatus(sys.stderr)
    drv.notify = status.note

    def on_poll() -> bool:
        done = drv.on_poll()
        status.show(drv, reader.counters, time.monotonic())
        return done

    log = logger.Logger(reader, args.out, status=None, on_frame=drv.on_frame, keep=drv.keep,
                        until=drv.until, on_poll=on_poll)
    try:
        if script is None and follower is None:
            print(HELP_KEYS, file=sys.stderr)
            with Terminal(sys.stdin.fileno()) as term:
                drv.keys = term.read
                res = log.run()
        else:
            res = log.run()
    finally:
        stop_and_close(reader, port)
        status.end()
    print(res.message(), file=sys.stderr)
    if follower is not None and drv.phase == "done":
        print(path_summary(follower), file=sys.stderr)
    if res.reason == logger.REASON_INTERRUPTED:
        return 130
    if drv.phase == "no-robot":
        print(f"dwt drive: error: {not_set_up(drv, res.counters, args.timeout)}",
              file=sys.stderr)
        return 1
    if drv.phase == "refused":
        print(f"dwt drive: error: the firmware refused the commands (kFaultBadFrame in "
              f"{BAD_FRAMES_REFUSED} frames: {REFUSED_OR_NOISE})", file=sys.stderr)
        return 1
    if drv.phase == "restarted":
        print(f"dwt drive: error: {RESTARTED}", file=sys.stderr)
        return 1
    if drv.phase == "no-telemetry":
        print(f"dwt drive: error: no good telemetry frame for {drv.lost_after():g} s while "
              f"driving ({res.counters.corrupt} corrupt so far): the robot's TX line broken, or "
              "noise on the line; set-points no longer sent and Stop sent, so the robot stops "
              "on its 200 ms command time-out at the latest", file=sys.stderr)
        return 1
    if drv.phase == "timed-out":
        print("dwt drive: error: the robot stopped on its command time-out (a Manual came "
              "more than 200 ms after the last: did this PC stall?); not resumed: start "
              "dwt drive again", file=sys.stderr)
        return 1
    if drv.phase == "no-reverse":
        assert script is not None
        print(f"dwt drive: error: {args.script}: line {script.reverse_line}: "
              f"{FORWARD_ONLY}; its alpha sensor: {drv._sensor_state()}; nothing was driven",
              file=sys.stderr)
        return 2
    if drv.phase == "not-taken":
        last = drv.last
        why = (f"its last refusal: {link.status_name(last.last_status)}"
               if last is not None and last.last_status else "no refusal shown")
        print(f"dwt drive: error: the robot did not take the Manual set-point within "
              f"{TAKE_S:g} s (state {link.state_name(last.state) if last else '?'}, "
              f"{why}); nothing of the script or path was driven", file=sys.stderr)
        return 1
    if drv.phase == "reverse-refused":
        print(f"dwt drive: error: the firmware refused to reverse the chassis (dwt::Status "
              f"BadReference): its alpha sensor did not read within the last 0.25 s (now: "
              f"{drv._sensor_state()}); `dwt check` or `dwt alpha` tells why", file=sys.stderr)
        return 1
    if drv.phase == "faulted":
        reasons = link.stop_reasons(drv.stopped_by & ~link.FAULT_ENCODER
                                    if drv.alpha_lost else drv.stopped_by)
        if drv.alpha_refused:
            reasons.insert(0, "it refused the alpha sensor while the chassis reversed: its "
                           f"readings disagreed with the wheels; {DIRECTION_HINT}")
        elif drv.alpha_lost:
            reasons.insert(0, "the alpha sensor stopped reading for 0.25 s while the chassis "
                           f"reversed (now: {drv._sensor_state()}): {WIRING_HINT}")
        for why in reasons:
            print(f"dwt drive: error: the firmware stopped the robot: {why}", file=sys.stderr)
        return 1
    return 1 if res.reason == logger.REASON_PORT_LOST else 0
