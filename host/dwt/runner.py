"""A reference input commanded over a serial link and logged: what `dwt run` (the real
robot on its USB serial port) and `dwt hil` (the simulated robot on its pty) share.

Sequence: wait for the first telemetry frame (the firmware is up; opening an Uno's port
resets it, and its bootloader is silent) -> Config(period) until the telemetry shows that
period -> Start(kind, mode, rho) until the state is Trajectory -> log until the state is
Idle again plus 1 s of robot time -> Stop. Stop is also sent however the run ends early
(Ctrl-C, SIGTERM, the time-out, an error), so an aborted run never leaves the robot
driving its reference input."""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, List, Optional, Tuple

from . import link, logger, model

if TYPE_CHECKING:
    import serial

RESEND_FRAMES = 20      # re-send a command not acknowledged within this many frames
LINGER_S = 1.0          # robot time logged after the run went back to Idle
BAD_FRAMES_REFUSED = 3  # frames flagged kFaultBadFrame while a command is awaited: refused
# kFaultBadFrame says that the firmware threw a frame away, which noise on the line does as
# well as a command it refuses.
REFUSED_OR_NOISE = ("a refusal, or noise on the serial line garbling what was sent; "
                    "`dwt check` tells the link's state")
RESTARTED = ("the robot restarted (its step count went back: a watchdog or power reset); "
             "the log ends there")


@dataclass
class SessionDriver:
    """How every host session with the firmware begins, from the telemetry it sees
    (Logger.on_frame): at the first frame, Stop the robot if it is driving; then Config
    (the period) until the telemetry shows that period. `setup()` returns True at the frame
    where that is done (phase "ready"); subclasses go on from there. Three refusals
    (kFaultBadFrame) while a command of theirs is awaited (`acked_phases`) end the session
    (phase "refused"), and so does a robot that restarts once the session's own part has
    begun (`began`; its step count goes back: a watchdog or power reset; phase
    "restarted"): a session must not carry on, or call a run finished, on a robot that
    came back Idle by itself. A restart before that only means configuring it again: the
    set-up may have gone through on frames from before the reset that opening the port
    made (a USB-serial chip hands over what it held; they show Idle at the period asked
    for), and the robot only shows its reset after the bootloader's silence."""
    reader: link.Reader
    period_ms: int
    phase: str = "boot"
    frames_in_phase: int = 0
    refusals: int = 0
    log: List[str] = field(default_factory=list)
    acked_phases: Tuple[str, ...] = ("config",)
    last_step: Optional[int] = None
    last_state: Optional[int] = None  # of the last frame seen (for errors)
    stopped_by: int = 0   # link.STOP_FAULTS bits seen while the run was on
    _fault_base: Optional[int] = None  # of those, the ones an earlier run latched
    _prev_state: Optional[int] = None  # of the last frame note_faults() saw

    def send(self, payload: bytes, what: str) -> None:
        self.reader.write_command(payload)
        self.log.append(what)

    # What the Logger calls (on_frame, keep, until); subclasses say what a session does.
    def on_frame(self, t: link.Telemetry) -> None:
        self.setup(t)

    def keep(self, t: link.Telemetry) -> bool:
        return False

    def until(self, t: link.Telemetry) -> bool:
        return self.phase in ("refused", "restarted")

    def note_faults(self, t: link.Telemetry, fresh: bool = False) -> None:
        """Called by subclasses for the frames of the run itself. fresh: the run began with
        a Start, which clears the latched bits, so every bit counts; otherwise the bits set
        in the first frame seen are an earlier run's, and count only once they have been
        cleared (by a start) and come back."""
        stop = link.stop_faults(t.faults, t.state, self._prev_state)
        self._prev_state = t.state
        if self._fault_base is None:
            self._fault_base = 0 if fresh else stop
        self._fault_base &= stop
        self.stopped_by |= stop & ~self._fault_base

    def began(self) -> bool:
        """The session's own part has begun, so that a restart ends it: here, once the
        robot is configured. Subclasses whose part begins with a command of their own say
        so from the first frame that shows the robot has taken it."""
        return self.phase not in ("boot", "config")

    def enter(self, phase: str) -> None:
        self.phase, self.frames_in_phase = phase, 0

    def setup(self, t: link.Telemetry) -> bool:
        self.frames_in_phase += 1
        restarted = self.last_step is not None and t.step < self.last_step
        self.last_step, self.last_state = t.step, t.state
        if restarted:
            if self.began():
                self.phase = "restarted"
                return False
            self.enter("boot")  # before the session's part: configure it again
        if self.phase in ("refused", "restarted"):
            return False
        if self.phase in self.acked_phases and t.faults & link.FAULT_BAD_FRAME:
            self.refusals += 1
            if self.refusals >= BAD_FRAMES_REFUSED:
                self.phase = "refused"
                return False
        if self.phase == "boot":
            # Stop first in any case: the firmware refuses motion (NotArmed) from every boot
            # on, and after a command time-out, until it has had one.
            self.send(link.stop_command(), "stop")
            if t.state != link.STATE_IDLE:
                return False
            self.send(link.config_command(self.period_ms), "config")
            self.enter("config")
        elif self.phase == "config":
            if t.period_us == self.period_ms * 1000 and t.state == link.STATE_IDLE:
                self.enter("ready")
                return True
            if self.frames_in_phase >= RESEND_FRAMES:
                self.send(link.config_command(self.period_ms), "config")
                self.frames_in_phase = 0
        return False


@dataclass
class RunDriver(SessionDriver):
    """A reference input: Start (re-sent until the state is Trajectory), then says when to
    keep a frame (the run has started) and when to stop (Idle again + LINGER_S)."""
    kind: int = 0
    mode: int = 0
    rho: float = 0.0
    end_step: Optional[int] = None
    acked_phases: Tuple[str, ...] = ("config", "start")

    def on_frame(self, t: link.Telemetry) -> None:
        if self.setup(t):
            self.send(link.start_command(self.kind, self.mode, self.rho), "start")
            self.enter("start")
        elif self.phase == "start":
            if t.state == link.STATE_TRAJECTORY:
                self.enter("running")
            elif self.frames_in_phase >= RESEND_FRAMES:
                self.send(link.start_command(self.kind, self.mode, self.rho), "start")
                self.frames_in_phase = 0
        elif self.phase == "running":
            self.note_faults(t, fresh=True)
            if t.state == link.STATE_IDLE:
                self.phase, self.end_step = "linger", t.step

    def began(self) -> bool:
        # A Start not yet seen taken (no Trajectory frame): nothing has run, nothing is
        # logged; the robot that restarted takes the set-up and the Start again.
        return self.phase not in ("boot", "config", "start")

    def keep(self, t: link.Telemetry) -> bool:
        return self.phase in ("running", "linger")

    def until(self, t: link.Telemetry) -> bool:
        if self.phase in ("refused", "restarted"):
            return True
        if self.phase != "linger" or self.end_step is None:
            return False
        return (t.step - self.end_step) * self.period_ms / 1000.0 >= LINGER_S


@dataclass
class ObserveDriver(SessionDriver):
    """A run that someone else drives (the simulated joystick): after the set-up, keep every
    frame for `seconds` of robot time, sending nothing."""
    seconds: float = 5.0
    start_step: Optional[int] = None

    def on_frame(self, t: link.Telemetry) -> None:
        if self.setup(t):
            self.enter("observing")
            self.start_step = t.step
        elif self.phase == "observing":
            self.note_faults(t)

    def keep(self, t: link.Telemetry) -> bool:
        return self.phase == "observing"

    def until(self, t: link.Telemetry) -> bool:
        if self.phase in ("refused", "restarted"):
            return True
        return (self.start_step is not None and
                (t.step - self.start_step) * self.period_ms / 1000.0 >= self.seconds)


def rho_of(args: argparse.Namespace) -> float:
    from . import model
    return model.paper_rho(args.trajectory) if args.rho is None else args.rho


def timeout_of(args: argparse.Namespace, observe: Optional[float] = None) -> float:
    """--timeout, else 3 x the run's length + 30 s (boot, Config, Start, Hold): the input's
    duration, or the `observe` seconds of a run someone else drives."""
    length = model.trajectory_duration(args.trajectory) if observe is None else observe
    return args.timeout or (3 * length + 30)


def run_on_port(port_path: str, args: argparse.Namespace, baud: int = 500000,
                observe: Optional[float] = None) -> "Outcome":
    """Opens the port (PortError if it cannot), runs the input of `args` on whatever answers
    there (or, with `observe`, only logs that many seconds of robot time), and closes it;
    Stop is sent on the way out whatever happened."""
    port = logger.open_port(port_path, baud)
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    drv: SessionDriver
    if observe is not None:
        drv = ObserveDriver(reader, args.period_ms, seconds=observe)
    else:
        drv = RunDriver(reader, args.period_ms, kind=model.TRAJECTORIES[args.trajectory],
                        mode=model.CONTROLLERS[args.controller], rho=rho_of(args))
    timeout = timeout_of(args, observe)
    try:
        res = logger.Logger(reader, args.out, duration=timeout, on_frame=drv.on_frame,
                            keep=drv.keep, until=drv.until).run()
    finally:
        stop_and_close(reader, port)
    return Outcome(res, drv, timeout)


def read_script(path: Path) -> str:
    """A script's text (UTF-8); ValueError with a one-line reason if it cannot be read or
    is not text (drive's set-points, hil's joystick script)."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a text file ({e.reason} at byte {e.start})") from None
    except OSError as e:
        raise ValueError(f"cannot read {path}: {e.strerror or e}") from None


STOP_RESEND_S = 0.1    # the Stop at a session's end is sent again this often
STOP_CONFIRM_S = 0.5   # ... until a frame shows Idle, for at most this long


def stop_and_close(reader: link.Reader, port: "serial.Serial") -> None:
    """The end of every session: Stop until a frame shows Idle (a Stop sent once can be
    lost without a trace, e.g. to the firmware's full receive ring), then the port closed;
    none of it may fail the exit (the port may be gone)."""
    end = time.monotonic() + STOP_CONFIRM_S
    try:
        while True:
            reader.write_command(link.stop_command())
            resend = min(time.monotonic() + STOP_RESEND_S, end)
            while time.monotonic() < resend:
                if any(t.state == link.STATE_IDLE for t in reader.poll()):
                    return
            if time.monotonic() >= end:
                return
    except Exception:  # the port is gone: nothing can be sent to it any more
        pass
    finally:
        try:
            port.close()
        except Exception:
            pass


def not_set_up(drv: SessionDriver, counters: link.LinkCounters, timeout: float,
               hint: str = logger.NO_FRAME_HINT, where: str = "") -> str:
    """Why a session's set-up (Stop until Idle, Config until its period) did not end within
    `timeout`: no frame at all, or frames of a robot that did not stop or did not take the
    period (frames came: "no telemetry frame" would send the user to the wrong place)."""
    if counters.good == 0 or drv.last_state is None:
        return logger.no_frame(timeout, counters, hint + where)
    if drv.last_state != link.STATE_IDLE:
        return (f"the robot did not stop: none of its {counters.good} frames within "
                f"{timeout:g} s showed Idle (the last: {link.state_name(drv.last_state)}), "
                f"Stop sent {drv.log.count('stop')} times{where}")
    return (f"the robot did not take the {drv.period_ms} ms period: none of its "
            f"{counters.good} frames within {timeout:g} s showed it, Config sent "
            f"{drv.log.count('config')} times{where}")


@dataclass
class Outcome:
    log: logger.LogResult
    driver: SessionDriver
    timeout: float  # [s] the session was given


def report(tool: str, args: argparse.Namespace, o: Outcome, where: str,
           hint: str = logger.NO_FRAME_HINT) -> int:
    """Prints how the run ended, writes the figure and the summary line of `dwt sim`; the
    exit code: 0 finished, 1 refused / not finished, 130 interrupted. hint: what to check
    when no frame came at all."""
    code = _ended_early(tool, o, where, hint)
    if code is None:
        return _finished(tool, args, o)
    if args.plot is not None and o.log.rows:   # say so, rather than leave it out unsaid
        print(f"dwt {tool}: no figure drawn, the run did not finish; `dwt plot {args.out} "
              f"--out {args.plot}` draws the {o.log.rows} rows logged", file=sys.stderr)
    return code


def _ended_early(tool: str, o: Outcome, where: str, hint: str) -> Optional[int]:
    """report()'s exit code for a run that did not finish, else None."""
    res, drv = o.log, o.driver
    print(res.message(), file=sys.stderr)
    if res.reason == logger.REASON_INTERRUPTED:
        return 130  # like any interrupted command; the CSV holds what was logged
    if drv.phase == "refused":
        print(f"dwt {tool}: error: the firmware refused {drv.log[-1] if drv.log else 'a command'} "
              f"(kFaultBadFrame in {BAD_FRAMES_REFUSED} frames: {REFUSED_OR_NOISE})",
              file=sys.stderr)
        return 1
    if drv.phase == "restarted":
        print(f"dwt {tool}: error: {RESTARTED}", file=sys.stderr)
        return 1
    if res.reason == logger.REASON_DURATION and drv.phase == "boot":
        print(f"dwt {tool}: error: {not_set_up(drv, res.counters, o.timeout, hint, where)}",
              file=sys.stderr)
        return 1
    if res.reason != logger.REASON_FINISHED:
        print(f"dwt {tool}: error: the run did not finish (phase {drv.phase}{where}, commands "
              f"sent: {' '.join(drv.log) or 'none'})", file=sys.stderr)
        return 1
    if res.rows == 0:  # finished, but no frame of the run was kept: nothing to summarize
        print(f"dwt {tool}: error: the run ended without a frame of it logged", file=sys.stderr)
        return 1
    return None


def _finished(tool: str, args: argparse.Namespace, o: Outcome) -> int:
    """report() for a run that finished: the figure, the summary line, the firmware's stops."""
    from .csvlog import read_run
    from .sim import summarize

    drv = o.driver
    run = read_run(args.out)
    if args.trajectory is None:  # an observed (joystick) run
        what = f"joystick {Path(args.joystick_script).stem}"
    else:
        what = f"{args.trajectory} {args.controller}"
    detail = (f" rho={rho_of(args):g}" if args.trajectory else "") + f" {args.period_ms} ms"
    label = f"{what} {tool}{detail}"
    if args.plot is not None:
        from . import plot
        plot.plot_run(run, args.plot, title=f"{tool}: {what}{detail}")
        print(f"figure: {args.plot}", file=sys.stderr)
    s = summarize(run["t_s"], run["tau1_Nm"], run["tau2_Nm"], run["x5_m"], run["y5_m"],
                  run["x5_ref_m"], run["y5_ref_m"])
    print(s.line(label))
    for why in link.stop_reasons(drv.stopped_by):
        print(f"dwt {tool}: error: the firmware stopped the run: {why}", file=sys.stderr)
    return 1 if drv.stopped_by else 0


def run_cli(args: argparse.Namespace) -> int:
    """`dwt run`: the input on the robot at --port."""
    return report("run", args, run_on_port(args.port, args, args.baud), "")
