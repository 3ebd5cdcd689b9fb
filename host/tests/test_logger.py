"""`dwt log` against a real pseudo-terminal, and the Logger with an in-memory port."""
from __future__ import annotations

import fcntl
import math
import os
import subprocess
import sys
import time
import tty
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, List

import pytest

from conftest import HOST
from procwait import has_open
from dwt import csvlog, link, logger
from test_link import sample


def frame(seq: int, **kw: object) -> bytes:
    return link.encode_frame(sample(seq=seq, t=0.05 * seq, **kw).pack())


def start_log(slave: str, out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(HOST))
    return subprocess.Popen([sys.executable, "-m", "dwt", "log", "--port", slave, "--out",
                             str(out), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


class PtyLog:
    """`dwt log` reading the slave side of a pseudo-terminal whose master the test holds."""

    def __init__(self, out: Path, *extra: str) -> None:
        self.master, self.slave_fd = os.openpty()
        tty.setraw(self.slave_fd)  # no echo / CR translation before pyserial takes over
        self.slave = os.ttyname(self.slave_fd)
        self.proc = start_log(self.slave, out, *extra)

    def vanish(self) -> None:
        """The port disappears: both ends of the pty closed."""
        for fd in (self.slave_fd, self.master):
            os.close(fd)
        self.master = self.slave_fd = -1


@contextmanager
def pty_log(out: Path, *extra: str) -> Iterator[PtyLog]:
    """A PtyLog that is always cleaned up: the logger killed if still running (a failed or
    timed-out test), the pty ends closed unless the test closed them already."""
    log = PtyLog(out, *extra)
    try:
        yield log
    finally:
        if log.proc.poll() is None:
            log.proc.kill()
            log.proc.wait()
        for fd in (log.slave_fd, log.master):
            if fd >= 0:
                os.close(fd)


def unread(slave_fd: int) -> int:
    """Bytes written to the master that nobody has read from the slave yet. The select
    first: a pty hands what is written to its master over to the slave's queue
    asynchronously (a kernel work item), and FIONREAD alone reads 0 for bytes still on
    their way; a poll of the slave waits for that hand-over."""
    import select
    import termios
    if not select.select([slave_fd], [], [], 0)[0]:
        return 0
    buf = bytearray(4)
    fcntl.ioctl(slave_fd, termios.FIONREAD, buf)
    return int.from_bytes(buf, sys.byteorder)


def wait_for(log: PtyLog, timeout: float = 20.0) -> None:
    """Until the logger listens: it has the port open (its CSV only appears with the first
    frame), and pyserial's open has dropped what was queued before. That drop comes after
    the open(2) that has_open sees; frames written in between were lost (a loaded machine:
    the schema test saw no frame, the Ctrl-C test 0 rows). So an idle 0x00 (not a frame,
    not counted) goes first: once it is gone, the drop is past (it took the 0x00) or the
    logger is reading (it read it)."""
    end = time.monotonic() + timeout
    while not has_open(log.proc.pid, log.slave):
        assert log.proc.poll() is None, log.proc.communicate()
        assert time.monotonic() < end, "logger did not start"
        time.sleep(0.02)
    os.write(log.master, b"\x00")
    while unread(log.slave_fd):
        assert log.proc.poll() is None, log.proc.communicate()
        assert time.monotonic() < end, "logger did not open the port"
        time.sleep(0.02)


def wait_drained(slave_fd: int, timeout: float = 20.0) -> None:
    """Until the logger has read everything written to the master: every frame in it is
    then a row, whatever comes next (a signal, the port vanishing)."""
    end = time.monotonic() + timeout
    while unread(slave_fd):
        assert time.monotonic() < end, "the logger did not read its input"
        time.sleep(0.02)


def test_lost_port_leaves_complete_csv(tmp_path: Path) -> None:
    out = tmp_path / "log.csv"
    with pty_log(out) as log:
        proc = log.proc
        wait_for(log)
        bad = bytearray(frame(3))
        bad[20] ^= 0x10
        stream = b"\x00" + frame(0) + frame(1) + frame(2) + bytes(bad) + frame(4) + frame(6)
        for i in range(0, len(stream), 50):
            os.write(log.master, stream[i:i + 50])
            time.sleep(0.005)
        wait_drained(log.slave_fd)
        log.vanish()
        stdout, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 1, stderr          # documented: lost port -> exit 1
    assert "serial port lost" in stderr and "Traceback" not in stderr
    assert "5 frames, 2 dropped, 1 corrupt" in stderr
    assert "frames/s" in stderr                  # the status line
    run = csvlog.read_run(out)
    assert run.columns == list(logger.LOG_COLUMNS)
    assert list(run["seq"]) == [0, 1, 2, 4, 6]
    # columns computed from telemetry: v5 = r/2 (thd1 + thd2), w5 = r/l5 (thd2 - thd1)
    assert run["v5_mps"][0] == pytest.approx(0.02 * (9.5 + 14.5), rel=1e-6)
    assert run["w5_radps"][0] == pytest.approx(0.2 * (14.5 - 9.5), rel=1e-6)
    th6 = 2.0 - 0.25
    assert run["th6_rad"][0] == pytest.approx(th6, rel=1e-6)
    assert run["x6_m"][0] == pytest.approx(-0.11 - 0.172 * math.cos(th6), rel=1e-5)
    assert run["i1_A"][0] == pytest.approx(0.150) and run["vemf1_V"][0] == pytest.approx(8.0)
    assert run["joy_x"][0] == -127 and run["pwm2"][0] == -255


def test_duration_ends_with_exit_0(tmp_path: Path) -> None:
    out = tmp_path / "d.csv"
    with pty_log(out, "--duration", "1.5") as log:
        proc = log.proc
        wait_for(log)
        os.write(log.master, b"\x00" + b"".join(frame(s) for s in range(10)))
        stdout, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 0, stderr
    assert "duration reached" in stderr
    assert len(csvlog.read_run(out).data) == 10


def test_missing_and_busy_port_are_one_line_errors(tmp_path: Path) -> None:
    from conftest import run_dwt
    r = run_dwt(["log", "--port", "/dev/does-not-exist", "--out", str(tmp_path / "x.csv")])
    assert r.returncode == 1
    assert r.stderr.strip().count("\n") == 0 and "cannot open serial port" in r.stderr
    assert "no such device" in r.stderr
    master, slave_fd = os.openpty()
    try:
        fcntl.flock(slave_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)   # what pyserial's exclusive does
        r = run_dwt(["log", "--port", os.ttyname(slave_fd), "--out", str(tmp_path / "y.csv")])
        assert r.returncode == 1 and "cannot open serial port" in r.stderr
        assert "busy" in r.stderr and "Traceback" not in r.stderr
    finally:
        os.close(slave_fd)
        os.close(master)


class FakePort:
    """read() hands out pre-cut chunks, then raises like a vanished serial port."""

    def __init__(self, chunks: List[bytes], error: Exception) -> None:
        self.chunks = chunks
        self.error = error
        self.written = bytearray()

    def read(self, n: int = 1) -> bytes:
        if not self.chunks:
            raise self.error
        return self.chunks.pop(0)

    def write(self, b: bytes) -> int:
        self.written += b
        return len(b)


def test_logger_until_keep_and_commands(tmp_path: Path) -> None:
    data = b"\x00" + b"".join(frame(s, state=0 if s < 3 else 1) for s in range(8))
    port = FakePort([data[i:i + 33] for i in range(0, len(data), 33)], OSError(5, "EIO"))
    r = link.Reader(port)
    seen: List[int] = []
    lg = logger.Logger(r, tmp_path / "u.csv", status=None, on_frame=lambda t: seen.append(t.seq),
                       keep=lambda t: t.state == 1, until=lambda t: t.seq == 6)
    res = lg.run()
    assert res.reason == logger.REASON_FINISHED
    assert seen == list(range(7))
    assert list(csvlog.read_run(tmp_path / "u.csv")["seq"]) == [3, 4, 5, 6]
    r.write_command(link.stop_command())
    assert link.StreamDecoder().feed(b"\x00" + bytes(port.written)) == []  # a non-telemetry frame
    assert bytes(port.written) == b"\x00" + link.encode_frame(b"\x12")  # resync first


def test_losses_before_a_sessions_first_row_are_not_the_logs(tmp_path: Path) -> None:
    """What a port kept from before it was opened comes first (the simulated robot's last
    2 KiB of frames, here seq 1000..1016, the first cut off), then the gap of the frames
    nobody heard, then those of now (seq 2001 on); the session keeps rows from its run on
    (state 1 from seq 2003). A clean `dwt run` on the simulator said "597 dropped". The
    gap is told apart; a frame lost inside the run (seq 2006) is still a drop."""
    old = b"".join(frame(s, state=0) for s in range(1000, 1017))
    live = b"".join(frame(s, state=0 if s < 2003 else 1) for s in range(2001, 2011) if s != 2006)
    data = old[len(frame(1000)) // 2:] + live
    port = FakePort([data[i:i + 64] for i in range(0, len(data), 64)], OSError(5, "EIO"))
    lg = logger.Logger(link.Reader(port), tmp_path / "r.csv", status=None,
                       keep=lambda t: t.state == 1, until=lambda t: t.seq == 2010)
    res = lg.run()
    assert res.reason == logger.REASON_FINISHED and res.rows == 7   # 2003..2010 but 2006
    gap = 2001 - 1016 - 1
    assert (res.counters.dropped, res.counters.corrupt, res.counters.before_rows) == (1, 0, gap)
    assert f"1 dropped, 0 corrupt, {gap} more before the first row" in res.message()


class DeadWritePort(FakePort):
    """Reads still return what was buffered, but writing fails: the port just vanished."""

    def write(self, b: bytes) -> int:
        raise OSError(5, "Input/output error")


def test_command_to_a_vanished_port_ends_the_log_as_port_lost(tmp_path: Path) -> None:
    data = b"\x00" + b"".join(frame(s) for s in range(5))
    port = DeadWritePort([data], OSError(5, "EIO"))
    r = link.Reader(port)
    res = logger.Logger(r, tmp_path / "w.csv", status=None,
                        on_frame=lambda t: r.write_command(link.stop_command())).run()
    assert res.reason == logger.REASON_PORT_LOST and "Input/output error" in (res.error or "")
    # every frame already read is still a row
    assert list(csvlog.read_run(tmp_path / "w.csv")["seq"]) == [0, 1, 2, 3, 4]


def test_logger_keyboard_interrupt_keeps_rows(tmp_path: Path) -> None:
    data = b"\x00" + b"".join(frame(s) for s in range(4))
    port = FakePort([data], KeyboardInterrupt())
    res = logger.Logger(link.Reader(port), tmp_path / "k.csv", status=None).run()
    assert res.reason == logger.REASON_INTERRUPTED and res.rows == 4
    assert len(csvlog.read_run(tmp_path / "k.csv").data) == 4


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_ctrl_c_leaves_complete_csv_and_exit_0(tmp_path: Path, sig: str) -> None:
    import signal
    out = tmp_path / "c.csv"
    with pty_log(out) as log:
        proc = log.proc
        wait_for(log)
        os.write(log.master, b"\x00" + b"".join(frame(s) for s in range(5)))
        wait_drained(log.slave_fd)
        proc.send_signal(getattr(signal, sig))
        stdout, stderr = proc.communicate(timeout=20)
    assert proc.returncode == 0, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    assert list(csvlog.read_run(out)["seq"]) == [0, 1, 2, 3, 4]


class BatchPort(FakePort):
    """One read returns the whole batch; later reads return nothing (a quiet port)."""

    def read(self, n: int = 1) -> bytes:
        return self.chunks.pop(0) if self.chunks else b""


def test_sigint_in_the_middle_of_a_batch_keeps_every_row_of_the_batch(tmp_path: Path) -> None:
    import signal
    n = 10
    port = BatchPort([b"\x00" + b"".join(frame(s) for s in range(n))], OSError(5, "EIO"))
    seen: List[int] = []

    def on_frame(t: link.Telemetry) -> None:
        seen.append(t.seq)
        if len(seen) == 5:
            os.kill(os.getpid(), signal.SIGINT)

    before = signal.getsignal(signal.SIGINT)
    res = logger.Logger(link.Reader(port), tmp_path / "i.csv", status=None,
                        on_frame=on_frame, duration=20).run()
    assert signal.getsignal(signal.SIGINT) is before        # the handler is restored
    assert res.reason == logger.REASON_INTERRUPTED
    assert res.rows == n and res.counters.good == n
    assert list(csvlog.read_run(tmp_path / "i.csv")["seq"]) == list(range(n))


def test_a_second_sigint_stops_a_logger_whose_read_blocks(tmp_path: Path) -> None:
    import signal

    class BlockingPort:
        def __init__(self) -> None:
            self.reads = 0

        def read(self, n: int = 1) -> bytes:
            self.reads += 1
            if self.reads == 1:
                return b"\x00" + frame(0)
            os.kill(os.getpid(), signal.SIGINT)   # Ctrl-C: the read goes on blocking
            os.kill(os.getpid(), signal.SIGINT)   # Ctrl-C again: now it must end
            time.sleep(0.001)
            raise AssertionError("a second SIGINT did not interrupt the logger")

    res = logger.Logger(link.Reader(BlockingPort()), tmp_path / "b.csv", status=None).run()
    assert res.reason == logger.REASON_INTERRUPTED and res.rows == 1


class BrokenStream:
    """A status stream whose reader went away (stderr piped into a process that exited)."""

    def __init__(self) -> None:
        self.writes = 0

    def isatty(self) -> bool:
        return False

    def write(self, s: str) -> int:
        self.writes += 1
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


def test_a_closed_status_stream_does_not_end_the_logging(tmp_path: Path) -> None:
    data = b"\x00" + b"".join(frame(s) for s in range(6))
    port = FakePort([data[i:i + 40] for i in range(0, len(data), 40)], OSError(5, "EIO"))
    stream = BrokenStream()
    res = logger.Logger(link.Reader(port), tmp_path / "s.csv", status=stream,  # type: ignore[arg-type]
                        status_interval=0.0).run()
    assert res.reason == logger.REASON_PORT_LOST        # the port's end, not the stream's
    assert res.rows == 6
    assert list(csvlog.read_run(tmp_path / "s.csv")["seq"]) == list(range(6))
    assert stream.writes == 1                           # given up after the first failure


def test_a_csv_write_error_names_the_file(tmp_path: Path) -> None:
    # /dev/full: every write fails with ENOSPC, like a full disk
    data = b"\x00" + b"".join(frame(s) for s in range(30))
    port = FakePort([data], OSError(5, "EIO"))
    lg = logger.Logger(link.Reader(port), "/dev/full", status=None)
    with pytest.raises(logger.LogWriteError) as e:
        lg.run()
    assert "/dev/full" in str(e.value) and "No space left on device" in str(e.value)


def test_a_huge_baud_rate_is_a_port_error(tmp_path: Path) -> None:
    from conftest import run_dwt
    master, slave_fd = os.openpty()
    try:
        with pytest.raises(logger.PortError, match="baud rate 4000000000 out of range"):
            logger.open_port(os.ttyname(slave_fd), 4000000000)
        # The CLI refuses it before opening anything: a usage error.
        r = run_dwt(["log", "--port", os.ttyname(slave_fd), "--out", str(tmp_path / "b.csv"),
                     "--baud", "4000000000"])
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert "argument --baud: must be in [50, 4000000]" in r.stderr
    finally:
        os.close(slave_fd)
        os.close(master)


def test_a_port_opens_without_what_it_had_queued(monkeypatch: pytest.MonkeyPatch) -> None:
    """Frames the robot sent before the command opened its port are not the command's
    (pyserial's open drops them), and none may queue while the native binding is built
    (after a change of lib/: seconds): open_port loads it before it opens the port."""
    from dwt import _native
    master, slave_fd = os.openpty()
    tty.setraw(slave_fd)
    order: List[str] = []
    real_lib = _native.lib
    monkeypatch.setattr(_native, "lib", lambda: (order.append("binding"), real_lib())[1])
    import serial
    real_serial = serial.Serial

    def opened(*args, **kwargs):  # type: ignore[no-untyped-def]
        order.append("port")
        return real_serial(*args, **kwargs)

    monkeypatch.setattr(serial, "Serial", opened)
    try:
        old = b"\x00" + b"".join(frame(s) for s in range(5))
        os.write(master, old)
        time.sleep(0.05)
        port = logger.open_port(os.ttyname(slave_fd))
        try:
            assert order == ["binding", "port"]
            assert port.in_waiting == 0
            os.write(master, b"\x00" + frame(7))  # what comes after is read, all of it
            time.sleep(0.05)
            assert [t.seq for t in link.Reader(port).poll()] == [7]
        finally:
            port.close()
    finally:
        os.close(slave_fd)
        os.close(master)


def test_robot_restarts_show_only_when_there_are_some() -> None:
    import io
    for restarts, shown in ((0, False), (2, True)):
        c = link.LinkCounters(good=50, dropped=1, restarts=restarts)
        buf = io.StringIO()
        logger.StatusLine(buf).update(c, time.monotonic(), force=True)
        msg = logger.LogResult(Path("x.csv"), 50, c, logger.REASON_DURATION, 1.0).message()
        assert ("robot restarts 2" in buf.getvalue()) is shown
        assert ("2 robot restarts" in msg) is shown
        assert shown or "restart" not in buf.getvalue() + msg


def test_a_silent_port_leaves_an_earlier_log_as_it_was(tmp_path: Path) -> None:
    # No frame in the whole --duration: exit 1, and the file already at --out (an earlier
    # run's log) is not replaced by an empty one.
    out = tmp_path / "earlier.csv"
    out.write_text("an earlier log\n")
    with pty_log(out, "--duration", "1.0") as log:
        wait_for(log)
        os.write(log.master, b"\x00\x13\x37")  # bytes, but no frame
        stdout, stderr = log.proc.communicate(timeout=20)
    assert log.proc.returncode == 1, stderr
    assert "no telemetry frame" in stderr and "not written" in stderr
    assert out.read_text() == "an earlier log\n"


def test_frames_of_another_schema_version_are_named(tmp_path: Path) -> None:
    # Sound frames (COBS and CRC good) of schema version 1, as the firmware before the
    # joint's friction record sent: the host says the firmware and the host do not match,
    # not "is it the robot's port?".
    out = tmp_path / "v.csv"
    with pty_log(out, "--duration", "1.0") as log:
        wait_for(log)
        os.write(log.master, b"\x00" + b"".join(frame(s, version=1) for s in range(6)))
        stdout, stderr = log.proc.communicate(timeout=20)
    assert log.proc.returncode == 1, stderr
    assert f"frames of telemetry schema 1, this host reads schema {link.SCHEMA_VERSION}" \
        in stderr, stderr
    assert not out.exists()


def test_bytes_without_frames_are_named() -> None:
    c = link.LinkCounters(bytes=500)
    assert "500 bytes received but no frame" in logger.no_frame(2.0, c)
    assert logger.no_frame(2.0, link.LinkCounters()).endswith("the baud rate right?)")
