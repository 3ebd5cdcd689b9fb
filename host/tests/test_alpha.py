"""`dwt alpha` against an in-process robot (FakeRobot): showing, zeroing (the circular mean
across the wrap), setting, switching off, the restore when the sensor does not answer,
refusals and exit codes. The robot's side is written here from docs/protocol.md (the
pages' nibble order, the alpha_sensor field, alpha_of_reading), independently of link.py."""
from __future__ import annotations

import math
import struct
from typing import Callable, List, Optional, Sequence

import pytest

from conftest import run_dwt
from dwt import alpha, cli, link, logger
from test_link import sample

TURN = 16384
FRICTION = struct.pack("<6f", 0.002, 2e-6, 0.002, 2e-6, 0.005, 0.02)


def alpha_of(angle: int, zero: int, reversed: bool) -> float:
    """alpha_sensor.h's alpha_of_reading, from its comment: the counts ahead of zero
    (behind it when reversed), 0..8191 ahead and 8192..16383 behind, scaled to [-pi, pi)."""
    d = (angle - zero) % TURN
    if reversed:
        d = (TURN - d) % TURN
    return (d - TURN if d >= TURN // 2 else d) * 2 * math.pi / TURN


class FakeRobot:
    """A robot behind a port, one telemetry frame per control step, four steps per read().
    Its sensor reads angles(step) when enabled ("ok"), or fails every reading ("silent");
    `state` is its loop state. AlphaSensor commands are taken at the next step, only while
    idle and in range (else refused: BadSensor, rx_rejects + 1); `refuse` refuses them all,
    `quietly` without a status (as the firmware's frame check does: rx_rejects only).
    status_page pages the friction record then [zero u16, flags, 0], nibble seq % 64."""

    def __init__(self, angles: Callable[[int], int] = lambda step: 5000, sensor: str = "ok",
                 zero: int = 0, flags: int = 0, state: int = link.STATE_IDLE,
                 refuse: bool = False, quietly: bool = False, start_seq: int = 65500) -> None:
        self.angles, self.sensor, self.state, self.refuse = angles, sensor, state, refuse
        self.quietly = quietly
        self.zero, self.flags = zero, flags
        self.seq, self.step = start_seq, 10_000
        self.rx_rejects, self.last_status, self.bad_frame = 0, 0, False
        self.alpha = 0.3            # the loop's alpha: the sensor's while it reads
        self.received: List[bytes] = []
        self.staged: Optional[bytes] = None
        self.closed = False
        self.in_waiting = 4096

    def _page(self) -> int:
        raw = FRICTION + struct.pack("<HBB", self.zero, self.flags, 0) + bytes(4)
        k = self.seq % 64
        return ((raw[k // 2] >> (4 * (k % 2))) & 0xF) << 4 | self.last_status

    def _apply(self) -> None:
        p, self.staged = self.staged, None
        if p is None:
            return
        _, flags, zero = struct.unpack("<BBH", p)
        if self.refuse or self.state != link.STATE_IDLE or flags & ~3 or zero >= TURN:
            self.rx_rejects = (self.rx_rejects + 1) & 0xFF
            self.bad_frame = True
            if not self.quietly:
                self.last_status = 13   # dwt::Status BadSensor
            return
        self.zero, self.flags = zero, flags

    def _frame(self) -> bytes:
        self._apply()
        sensor = 0
        if self.flags & 1:
            if self.sensor == "ok":
                angle = self.angles(self.step) % TURN
                sensor = (1 << 14) | angle
                self.alpha = alpha_of(angle, self.zero, bool(self.flags & 2))
            else:
                sensor = 2 << 14
        t = sample(seq=self.seq, step=self.step, state=self.state, rx_rejects=self.rx_rejects,
                   faults=2 if self.bad_frame else 0, period_us=50000, alpha=self.alpha,
                   status_page=self._page(), alpha_sensor=sensor)
        self.bad_frame = False
        self.seq, self.step = (self.seq + 1) & 0xFFFF, self.step + 1
        return link.encode_frame(t.pack())

    def read(self, size: int = 1) -> bytes:
        return b"".join(self._frame() for _ in range(4))

    def write(self, data: bytes) -> int:
        for chunk in data.split(b"\x00"):
            if chunk:
                p = link.decode_frame(chunk)
                assert p[0] == 0x16 and len(p) == 4, p
                self.received.append(p)
                self.staged = p
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.closed = True

    def sent(self) -> List[tuple]:
        """(flags, zero) of the AlphaSensor commands received, a repeat (sent again while
        the pages did not show it yet) counted once."""
        out: List[tuple] = []
        for p in self.received:
            c = struct.unpack("<BBH", p)[1:]
            if not out or out[-1] != c:
                out.append(c)
        return out


def dwt_alpha(monkeypatch: pytest.MonkeyPatch, robot: FakeRobot, *args: str) -> int:
    monkeypatch.setattr(logger, "open_port", lambda path, baud=500000: robot)
    return cli.main(["alpha", "--port", "/dev/ttyFAKE", "--timeout", "5", *args])


def cycling(values: Sequence[int]) -> Callable[[int], int]:
    return lambda step: values[step % len(values)]


# ---- the circular mean --------------------------------------------------------------------

@pytest.mark.parametrize("values, want", [
    # offsets -1 -1 0 1 2 -2 0 1 -1 0 from 0: mean -0.1 -> 0 (an arithmetic mean: 6553)
    ([16383, 16383, 0, 1, 2, 16382, 0, 1, 16383, 0], {0}),
    # offsets -6..1, -4, -3: mean -2.7 -> -3 -> 16381
    ([16378, 16379, 16380, 16381, 16382, 16383, 0, 1, 16380, 16381], {16381}),
    # 16380..16383 and 0..5: offsets -4..5, mean +0.5: either neighbour
    ([16380, 16381, 16382, 16383, 0, 1, 2, 3, 4, 5], {0, 1}),
    ([8190, 8194], {8192}),                  # half a turn away from the wrap
    ([1000] * 3, {1000}),
])
def test_the_circular_mean_across_the_wrap(values: List[int], want: set) -> None:
    assert alpha.circular_mean(values) in want


# ---- showing ------------------------------------------------------------------------------

def test_show_a_sensor_that_reads(monkeypatch: pytest.MonkeyPatch,
                                  capsys: pytest.CaptureFixture) -> None:
    robot = FakeRobot(angles=lambda step: 1300, zero=1000, flags=3)
    assert dwt_alpha(monkeypatch, robot) == 0
    out = capsys.readouterr().out
    # reversed: 300 counts behind the zero is alpha = -300 x 360 / 16384 = -6.59 deg
    assert f"reading: angle 1300 of 16384, alpha {-300 * 360 / TURN:+.2f} deg" in out, out
    assert "stored: enabled, zero 1000, reversed" in out, out
    assert robot.received == [] and robot.closed


def test_show_an_off_sensor_and_a_failing_one(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture) -> None:
    assert dwt_alpha(monkeypatch, FakeRobot(zero=77, flags=2)) == 0
    out = capsys.readouterr().out
    assert "alpha sensor: off" in out and "stored: disabled, zero 77, reversed" in out, out
    assert dwt_alpha(monkeypatch, FakeRobot(sensor="silent", flags=1)) == 1
    got = capsys.readouterr()
    assert "alpha sensor: error" in got.out, got.out
    assert "GPX trace to D8 is cut" in got.err, got.err


# ---- zeroing ------------------------------------------------------------------------------

@pytest.mark.parametrize("values, want", [
    ([16383, 16383, 0, 1, 2, 16382, 0, 1, 16383, 0], 0),
    ([16378, 16379, 16380, 16381, 16382, 16383, 0, 1, 16380, 16381], 16381),
    ([4090, 4091, 4092, 4093, 4094, 4096, 4097, 4098, 4099, 4100], 4095),
])
@pytest.mark.parametrize("reversed", [False, True])
def test_zero_enables_an_off_sensor_and_stores_the_mean(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture,
        values: List[int], want: int, reversed: bool) -> None:
    robot = FakeRobot(angles=cycling(values), zero=9000, flags=0)
    args = ["--zero", "--reversed"] if reversed else ["--zero"]
    assert dwt_alpha(monkeypatch, robot, *args) == 0, capsys.readouterr().err
    flags = 1 | (2 if reversed else 0)
    # first enabled at zero 0 (it was off), then the mean (the same command, if it is 0)
    assert robot.sent() == [(flags, 0)] + ([(flags, want)] if want else [])
    assert (robot.zero, robot.flags) == (want, flags)
    out = capsys.readouterr().out
    assert out.startswith(f"set: enabled, zero {want}, "
                          f"{'reversed' if reversed else 'not reversed'}"), out


def test_zero_of_a_sensor_that_reads_changes_only_the_zero(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    robot = FakeRobot(angles=lambda step: 12000 + step % 3, zero=500, flags=1)  # 12000..12002
    assert dwt_alpha(monkeypatch, robot, "--zero") == 0, capsys.readouterr().err
    assert robot.sent() == [(1, 12001)]


def test_a_silent_sensor_is_switched_off_again(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture) -> None:
    """Enabled, it fails every reading: after SENSOR_WAIT_S (3 s of robot time, 60 frames
    at 50 ms) the robot gets its old configuration back, and the user the wiring hint."""
    robot = FakeRobot(sensor="silent", zero=1234, flags=2)
    assert dwt_alpha(monkeypatch, robot, "--zero") == 1
    err = capsys.readouterr().err
    assert "the alpha sensor does not answer" in err and "D8" in err and "GPX" in err, err
    assert "the robot keeps what it had (disabled, zero 1234, reversed)" in err, err
    assert robot.sent() == [(1, 0), (2, 1234)]
    assert (robot.zero, robot.flags) == (1234, 2)
    robot = FakeRobot(sensor="silent")
    assert dwt_alpha(monkeypatch, robot, "--set-zero", "42") == 1
    assert robot.sent() == [(1, 42), (0, 0)] and (robot.zero, robot.flags) == (0, 0)


class InterruptedOnce(FakeRobot):
    """Ctrl-C (or SIGTERM, which the CLI turns into the same KeyboardInterrupt) arrives
    while the session waits on the robot, `after` reads after the first AlphaSensor
    command; the robot itself goes on answering."""

    def __init__(self, after: int, **kw: object) -> None:
        super().__init__(**kw)  # type: ignore[arg-type]
        self.after, self.reads_since, self.interrupted = after, 0, False

    def read(self, size: int = 1) -> bytes:
        if self.received and not self.interrupted:
            self.reads_since += 1
            if self.reads_since > self.after:
                self.interrupted = True
                raise KeyboardInterrupt
        return super().read(size)


@pytest.mark.parametrize("after", [1, 10])
def test_an_interrupted_zero_gives_the_robot_its_old_configuration_back(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture, after: int) -> None:
    """The help and README: a sensor that does not answer is switched off again, the robot
    keeps what it had. Interrupted after the enabling command (the sensor silent, as on a
    robot without one), it must not be left enabled in the EEPROM: the old record is set
    again before the exit 130 of an interrupted command."""
    robot = InterruptedOnce(after, sensor="silent", zero=1234, flags=2)
    assert dwt_alpha(monkeypatch, robot, "--zero") == 130
    assert robot.interrupted
    assert robot.sent() == [(1, 0), (2, 1234)], robot.sent()
    assert (robot.zero, robot.flags) == (1234, 2)
    assert "interrupted" in capsys.readouterr().err


def test_a_chassis_that_moves_while_zeroing_is_not_taken(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    robot = FakeRobot(angles=lambda step: 3000 + 7 * (step % 10), zero=10, flags=1)  # 63 counts
    assert dwt_alpha(monkeypatch, robot, "--zero") == 1
    assert "hold the chassis still" in capsys.readouterr().err
    assert robot.sent() == [] and (robot.zero, robot.flags) == (10, 1)


# ---- setting, switching off ---------------------------------------------------------------

def test_set_zero_and_off(monkeypatch: pytest.MonkeyPatch,
                          capsys: pytest.CaptureFixture) -> None:
    robot = FakeRobot(angles=lambda step: 700)
    assert dwt_alpha(monkeypatch, robot, "--set-zero", "16383", "--reversed") == 0
    assert (robot.zero, robot.flags) == (16383, 3)
    assert "set: enabled, zero 16383, reversed; the sensor: reading: angle 700" in \
        capsys.readouterr().out
    assert dwt_alpha(monkeypatch, robot, "--off") == 0
    assert (robot.zero, robot.flags) == (16383, 2)   # the zero and direction kept
    assert "set: disabled, zero 16383, reversed; the sensor: off" in capsys.readouterr().out


# ---- refusals, errors ---------------------------------------------------------------------

def test_a_running_robot_is_refused_before_anything_is_sent(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    robot = FakeRobot(state=link.STATE_TRAJECTORY)
    assert dwt_alpha(monkeypatch, robot, "--zero") == 1
    assert "the robot is running (trajectory): stop it first" in capsys.readouterr().err
    assert robot.received == []


def test_a_refusal_by_the_robot_is_named(monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture) -> None:
    robot = FakeRobot(refuse=True, zero=5, flags=1)
    assert dwt_alpha(monkeypatch, robot, "--set-zero", "100") == 1
    err = capsys.readouterr().err
    assert "refused the alpha sensor's configuration (dwt::Status BadSensor" in err, err
    assert (robot.zero, robot.flags) == (5, 1)


def test_refusals_without_a_status_end_it_too(monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture) -> None:
    robot = FakeRobot(refuse=True, quietly=True, zero=5, flags=1)
    assert dwt_alpha(monkeypatch, robot, "--set-zero", "100") == 1
    err = capsys.readouterr().err
    assert "refused 3 AlphaSensor commands (kFaultBadFrame)" in err, err
    assert (robot.zero, robot.flags) == (5, 1) and robot.last_status == 0


class SilentPort(FakeRobot):
    def read(self, size: int = 1) -> bytes:
        return b""


def test_a_robot_that_does_not_answer(monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setattr(logger, "open_port", lambda path, baud=500000: SilentPort())
    assert cli.main(["alpha", "--port", "/dev/ttyFAKE", "--timeout", "0.3", "--zero"]) == 1
    assert "no telemetry frame within 0.3 s" in capsys.readouterr().err


@pytest.mark.parametrize("args, why", [
    (["--set-zero", "16384"], "must be in [0, 16383]"),
    (["--set-zero", "-1"], "must be in [0, 16383]"),
    (["--set-zero", "1.5"], "not an integer"),
    (["--zero", "--off"], "not allowed with"),
    (["--zero", "--set-zero", "3"], "not allowed with"),
    (["--reversed"], "--reversed goes with --zero or --set-zero"),
    (["--off", "--reversed"], "--reversed goes with --zero or --set-zero"),
    (["--timeout", "0"], "--timeout"),
])
def test_bad_arguments_exit_2_before_the_port_is_opened(tmp_path: object, args: List[str],
                                                        why: str) -> None:
    r = run_dwt(["alpha", "--port", "/nonexistent/ttyNONE", *args])
    assert r.returncode == 2 and why in r.stderr, r.stderr


def test_the_help_explains_the_wiring_and_reversed() -> None:
    r = run_dwt(["alpha", "--help"])
    text = " ".join(r.stdout.split())
    assert r.returncode == 0
    assert "its CSn goes to D8" in text and "GPX trace to D8 is cut" in text
    assert "reversed: the sensor's angle grows as alpha decreases" in text
