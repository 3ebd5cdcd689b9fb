"""Telemetry logger: serial port -> link.Reader -> CSV of the schema (docs/design.md), with a
status line on stderr. Used by `dwt log` and `dwt hil`.

However a run ends (its duration, Ctrl-C, the port vanishing, or a stop condition), the CSV
holds every good frame received, flushed, and `LogResult.reason` says why it ended."""
from __future__ import annotations

import errno
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, List, Optional, TextIO, Tuple, Type, Union

import numpy as np

from . import _native, model
from .csvlog import ALPHA_SENSOR_COLUMNS, COLUMNS, FIRMWARE_COLUMNS, CsvWriter
from .link import LinkCounters, Reader, Telemetry

if TYPE_CHECKING:
    import serial

LOG_COLUMNS = (*COLUMNS, *FIRMWARE_COLUMNS, *ALPHA_SENSOR_COLUMNS)

REASON_DURATION = "duration"      # --duration elapsed
REASON_INTERRUPTED = "interrupted"  # Ctrl-C
REASON_PORT_LOST = "port-lost"    # the port vanished mid-read (SerialException / OSError)
REASON_FINISHED = "finished"      # the stop condition said so (dwt hil)


class PortError(RuntimeError):
    """A serial port that cannot be opened (missing, busy, no permission)."""


def open_port(path: str, baud: int = 500000, timeout: float = 0.1) -> "serial.Serial":
    """Opens a serial port 8N1, exclusively (pyserial drops what it had queued). Raises
    PortError with a one-line message.

    The native binding is loaded first: built at its first use after a change of lib/
    (seconds), with the port open the robot's frames would queue meanwhile, and a
    command's first frames would then be seconds old (`dwt drive --script` ran its
    script's clock on them and ended, exit 0, before the robot had moved)."""
    import serial  # pyserial

    _native.lib()
    try:
        return serial.Serial(path, baudrate=baud, timeout=timeout, exclusive=True)
    except OverflowError:  # a baud rate beyond what termios takes
        raise PortError(f"cannot open serial port {path}: baud rate {baud} out of range") from None
    except (serial.SerialException, OSError, ValueError) as e:
        text = str(e)
        code = getattr(e, "errno", None)
        if code == errno.ENOENT or "No such file" in text:
            msg = "no such device"
        elif code in (errno.EAGAIN, errno.EBUSY) or "exclusively lock" in text:
            msg = "busy: another program has it open"
        elif code == errno.EACCES or "Permission denied" in text:
            msg = "permission denied (is the user in the dialout group?)"
        elif code == errno.ENOTTY or "Inappropriate ioctl" in text:
            msg = "not a serial device"
        elif code == errno.EISDIR or "Is a directory" in text:
            msg = "a directory, not a serial device"
        else:
            msg = text.splitlines()[0] if text else type(e).__name__
        raise PortError(f"cannot open serial port {path}: {msg}") from None


class RowMaker:
    """Telemetry -> a CSV row; v5/w5 through the library's H, the chassis pose through its
    chassis_pose (eq. 15)."""

    def __init__(self) -> None:
        self._h = model.output_matrix()

    def row(self, t: Telemetry) -> List[Union[int, float]]:
        thd = np.array([t.thd1, t.thd2])
        v5, w5 = self._h @ thd
        x6, y6, th6 = model.chassis_pose(t.x5, t.y5, t.th5, t.alpha)
        return [
            t.t, t.v5_ref, float(v5), t.w5_ref, float(w5), t.thd1_ref, t.thd1, t.thd2_ref,
            t.thd2, t.x5_ref, t.y5_ref, t.x5, t.y5, t.th5, t.alpha, float(x6), float(y6),
            float(th6), t.tau1, t.tau2,
            t.seq, t.step, t.state, t.mode, t.kind, t.faults, t.overruns, t.step_cycles,
            t.count1, t.count2, t.i1_mA / 1000.0, t.i2_mA / 1000.0, t.vtau1_mV / 1000.0,
            t.vtau2_mV / 1000.0, t.vemf1_mV / 1000.0, t.vemf2_mV / 1000.0, t.vf1_mV / 1000.0,
            t.vf2_mV / 1000.0, t.pwm1, t.pwm2, t.joy_buttons, t.joy_x, t.joy_y, t.usb_state,
            t.alpha_angle, t.alpha_status,
        ]


@dataclass
class LogResult:
    path: Path
    rows: int
    counters: LinkCounters
    reason: str
    elapsed: float
    error: Optional[str] = None   # the port error when reason == REASON_PORT_LOST

    def message(self) -> str:
        """How the log ended and what it holds; whether the run itself did what it should
        is for the caller to say (REASON_FINISHED only means the caller ended the log)."""
        c = self.counters
        why = {REASON_DURATION: "duration reached: ", REASON_INTERRUPTED: "interrupted: ",
               REASON_FINISHED: "",
               REASON_PORT_LOST: f"serial port lost ({self.error}): "}[self.reason]
        restarts = f", {c.restarts} robot restarts" if c.restarts else ""
        before = f", {c.before_rows} more before the first row" if c.before_rows else ""
        wrote = (f"wrote {self.rows} rows to {self.path}" if self.rows else
                 f"no rows: {self.path} not written (a file already there is left as it was)")
        diagnosis = c.diagnosis()
        return (f"{why}{wrote} ({c.good} frames, {c.dropped} dropped, {c.corrupt} corrupt"
                f"{restarts}{before}, {self.elapsed:.1f} s)" + (f"; {diagnosis}" if diagnosis else ""))


NO_FRAME_HINT = "is it the robot's port, the firmware flashed, the baud rate right?"


def no_frame(seconds: Optional[float], counters: LinkCounters, hint: str = NO_FRAME_HINT) -> str:
    """'no telemetry frame within S s (why)': what the counters tell (another schema
    version, bytes without frames) before the general hint."""
    within = f" within {seconds:g} s" if seconds is not None else ""
    return f"no telemetry frame{within} ({counters.diagnosis() or hint})"


class StatusLine:
    """One status line on a stream, refreshed at most every `interval` seconds; on a
    terminal it is rewritten in place, elsewhere one line per refresh."""

    def __init__(self, stream: Optional[TextIO], interval: float = 1.0) -> None:
        self.stream = stream
        self.interval = interval
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._last = time.monotonic()
        self._last_good = 0
        self._shown = False

    def update(self, c: LinkCounters, now: float, force: bool = False) -> None:
        if self.stream is None:
            return
        dt = now - self._last
        if dt < self.interval and not force:
            return
        fps = (c.good - self._last_good) / dt if dt > 0 else 0.0
        self._last, self._last_good = now, c.good
        text = (f"{c.good} frames, {fps:.1f} frames/s, dropped {c.dropped}, "
                f"corrupt {c.corrupt}")
        if c.restarts:
            text += f", robot restarts {c.restarts}"
        self._write("\r" + text + "\x1b[K" if self._tty else text + "\n")
        self._shown = True

    def end(self) -> None:
        if self.stream is not None and self._tty and self._shown:
            self._write("\n")

    def _write(self, text: str) -> None:
        # A status stream that goes away (a closed pipe) must not end the logging: the
        # status line is dropped, the data goes on.
        try:
            assert self.stream is not None
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):
            self.stream = None


class LogWriteError(OSError):
    """The CSV could not be written (disk full, ...): the rows written before are kept."""


class _StopOnSignal:
    """While active (in the main thread), SIGINT and SIGTERM only set `requested`: the
    logger ends after the frames it has in hand are written, so an interrupt cannot fall
    between a frame being counted and its row being written. A second signal raises
    KeyboardInterrupt at once (a read or command that blocks must not make the logger
    unstoppable). Elsewhere a no-op (Ctrl-C then arrives as KeyboardInterrupt, which the
    logger also handles)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self._old: dict = {}

    def _handler(self, signum: int, frame: object) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> "_StopOnSignal":
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._old[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            # None: a handler not set from Python; the default is the nearest we can restore
            signal.signal(sig, signal.SIG_DFL if old is None else old)


def _first_line(e: BaseException) -> str:
    text = str(e)
    return text.splitlines()[0] if text else type(e).__name__


class Logger:
    """Logs telemetry from `reader` into the CSV at `out` until the duration, Ctrl-C, a
    lost port or `until(telemetry)` returning True. `on_frame` sees every good frame first
    (it may send commands); `keep` decides which frames become rows (default: all).
    `on_poll`, if given, runs after every read, frames or not (at least every port
    timeout): it may send commands too, and ends the log (REASON_FINISHED) by returning
    True."""

    def __init__(self, reader: Reader, out: Union[str, Path], duration: Optional[float] = None,
                 status: Optional[TextIO] = sys.stderr,
                 until: Optional[Callable[[Telemetry], bool]] = None,
                 on_frame: Optional[Callable[[Telemetry], None]] = None,
                 keep: Optional[Callable[[Telemetry], bool]] = None,
                 status_interval: float = 1.0,
                 on_poll: Optional[Callable[[], bool]] = None) -> None:
        self.reader = reader
        self.out = Path(out)
        self.duration = duration
        self.status = StatusLine(status, status_interval)
        self.until = until
        self.on_frame = on_frame
        self.keep = keep
        self.on_poll = on_poll
        self.rows = RowMaker()

    def run(self) -> LogResult:
        """Logs until the run ends; raises LogWriteError if the CSV cannot be written."""
        import serial

        start = time.monotonic()
        error: Optional[str] = None
        try:
            # The signal guard first: a signal while the CSV is being created must not leave
            # it without its header.
            with _StopOnSignal() as stop, \
                    CsvWriter(self.out, LOG_COLUMNS, flush_every=20, lazy=True) as w:
                try:
                    reason, error = self._loop(w, stop, start, serial.SerialException)
                except KeyboardInterrupt:
                    reason = REASON_INTERRUPTED
                rows = w.rows
        except OSError as e:
            if isinstance(e, serial.SerialException):
                raise
            raise LogWriteError(f"cannot write {self.out}: {e.strerror or e}") from None
        self.status.update(self.reader.counters, time.monotonic(), force=True)
        self.status.end()
        return LogResult(self.out, rows, self.reader.counters, reason,
                         time.monotonic() - start, error)

    def _loop(self, w: CsvWriter, stop: _StopOnSignal, start: float,
              port_error: Type[BaseException]) -> Tuple[str, Optional[str]]:
        while True:
            if stop.requested:
                return REASON_INTERRUPTED, None
            now = time.monotonic()
            if self.duration is not None and now - start >= self.duration:
                return REASON_DURATION, None
            try:
                got = self.reader.poll()
            except (port_error, OSError) as e:
                return REASON_PORT_LOST, _first_line(e)
            reason, error = None, None
            for t in got:
                if self.on_frame is not None and error is None:
                    try:  # it may write a command to a port that just vanished
                        self.on_frame(t)
                    except (port_error, OSError) as e:
                        # the frames already read are still logged, then we end
                        reason, error = REASON_PORT_LOST, _first_line(e)
                if self.keep is None or self.keep(t):
                    if w.rows == 0:
                        self.reader.counters.set_aside()
                    w.write(self.rows.row(t))
                if error is None and self.until is not None and self.until(t):
                    reason = REASON_FINISHED
                    break
            if reason is None and self.on_poll is not None:
                try:
                    if self.on_poll():
                        reason = REASON_FINISHED
                except (port_error, OSError) as e:
                    reason, error = REASON_PORT_LOST, _first_line(e)
            self.status.update(self.reader.counters, time.monotonic())
            if reason is not None:
                return reason, error
