"""`dwt check`: its decisions on synthetic telemetry, its refusals, and a check against
the stand-in robot (fake_robot_sim.py), whose wheels never turn; the checks on the
firmware in simavr, wiring faults included, are in tests_hil/test_check.py."""
from __future__ import annotations

import os
import pty
import subprocess
from pathlib import Path

import pytest

from conftest import StandIn, run_dwt
from dwt import link
from test_link import sample
from dwt.check import FAIL, MIN_COUNTS, MIN_CURRENT_A, PASS, WARN, against_drive, current_item


def frame(step: int, pwm1: int, count1: int, state: int = link.STATE_MANUAL) -> link.Telemetry:
    fields = {name: 0 for name in link.Telemetry.__dataclass_fields__}
    fields.update(type=1, version=link.SCHEMA_VERSION, step=step, period_us=50000, state=state, t=0.0,
                  pwm1=pwm1, count1=count1)
    return link.Telemetry(**fields)


@pytest.mark.parametrize("pwm, counts, against", [
    (+20, -MIN_COUNTS, True),        # driven forward, counted backwards
    (-20, +MIN_COUNTS, True),
    (+20, +3 * MIN_COUNTS, False),   # agrees
    (+20, -(MIN_COUNTS - 1), False),  # too few counts to tell (backlash, noise)
    (0, -3 * MIN_COUNTS, False),     # not driven
])
def test_against_drive(pwm: int, counts: int, against: bool) -> None:
    frames = [frame(0, pwm, 100), frame(1, pwm, 100 + counts // 2), frame(2, pwm, 100 + counts)]
    assert against_drive(frames, 1) is against
    # Frames outside the Manual state do not count.
    idle = [frame(k, pwm, 100 + k * counts, link.STATE_IDLE) for k in range(3)]
    assert against_drive(idle, 1) is False


def test_the_motion_test_needs_consent(tmp_path: Path) -> None:
    r = run_dwt(["check", "--port", "/dev/null"], cwd=tmp_path, stdin=subprocess.DEVNULL)
    assert r.returncode == 2 and "--yes" in r.stderr and "Traceback" not in r.stderr


def test_a_silent_port_fails_the_link_check(tmp_path: Path) -> None:
    master, slave = pty.openpty()
    try:
        r = run_dwt(["check", "--port", os.ttyname(slave), "--no-motion", "--timeout", "1"],
                    cwd=tmp_path)
    finally:
        os.close(master)
        os.close(slave)
    assert r.returncode == 1, r.stdout + r.stderr
    assert r.stdout.startswith("FAIL  link: no telemetry frame within 1 s")


@pytest.mark.parametrize("robot", [1.0], indirect=True)
def test_the_stand_in_robot_passes_at_rest_and_fails_in_motion(robot: StandIn,
                                                               tmp_path: Path) -> None:
    """Its link and status are fine; its wheels never turn, which the motion test must
    report on both motors, and it draws no current, which (on both motors alike) can only
    be a warning."""
    r = run_dwt(["check", "--port", str(robot.link), "--no-motion"], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "PASS  link" in r.stdout and "INFO  motion: not tested" in r.stdout
    r = run_dwt(["check", "--port", str(robot.link), "--yes"], cwd=tmp_path)
    assert r.returncode == 1
    decided = [ln.split(":")[0] for ln in r.stdout.splitlines()
               if ln.startswith(("FAIL", "WARN"))]
    assert decided == ["FAIL  motor 1", "WARN  current 1", "FAIL  motor 2", "WARN  current 2"]
    assert "encoder 1 counted +0" in r.stdout
    assert robot.last_command() == "stop"


@pytest.mark.parametrize("amps, other, status", [
    (2 * MIN_CURRENT_A, 0.0, PASS),
    (0.0, 2 * MIN_CURRENT_A, FAIL),     # the other motor, driven alike, reads current
    (0.0, 0.0, WARN),                   # neither: unwired both, or too little duty to read
    (MIN_CURRENT_A / 2, MIN_CURRENT_A / 2, WARN),
])
def test_current_sense_judged_against_the_other_motor(amps: float, other: float,
                                                      status: str) -> None:
    assert current_item(1, amps, other).status == status


class FramesReader:
    """A Reader whose poll() hands out prepared frames, a few at a time."""

    def __init__(self, frames: list) -> None:
        self.frames = frames
        self.counters = link.LinkCounters()

    def poll(self) -> list:
        out, self.frames = self.frames[:8], self.frames[8:]
        return out


def test_the_friction_compensation_is_reported() -> None:
    from dwt.check import INFO, check_friction
    from test_friction import RECORD, pages_of
    item = check_friction(FramesReader(pages_of(RECORD, 3, 200)), timeout=2)  # type: ignore
    assert item.status == INFO and "motor 2 c = 0.0032 N m" in item.text, item.text
    assert "the joint c = 0.006 N m, b = 0.025 N m s/rad" in item.text, item.text
    none = check_friction(FramesReader(pages_of(link.FrictionRecord(0, 0, 0, 0), 0, 140)),
                          timeout=2)  # type: ignore
    assert none.status == INFO and "no compensation" in none.text
    short = check_friction(FramesReader(pages_of(RECORD, 0, 100)), timeout=0.5)  # type: ignore
    assert short.status == WARN and "no complete friction record" in short.text


def sensor_frames(statuses: "list[int]", angle: int = 2048, alpha: float = 0.5) -> list:
    """Frames at rest whose alpha sensor had these statuses (docs/protocol.md: status in bits
    14-15 of alpha_sensor, the angle in bits 0-13 while it reads)."""
    out = []
    for k, s in enumerate(statuses):
        f = frame(k, 0, 0, link.STATE_IDLE)
        out.append(link.Telemetry(**{**f.__dict__, "alpha": alpha,
                                     "alpha_sensor": (s << 14) | (angle if s == 1 else 0)}))
    return out


def test_the_alpha_sensor_is_reported() -> None:
    from dwt.check import INFO, check_alpha
    off = check_alpha(sensor_frames([0] * 20))
    assert off.status == INFO and off.text.startswith("off"), off.text
    ok = check_alpha(sensor_frames([1] * 20, alpha=0.5))
    assert ok.status == PASS and ok.text == "reading (alpha = +28.65 deg, angle 2048)", ok.text
    flaky = check_alpha(sensor_frames([2, 1] * 10))   # reads in the latest frame
    assert flaky.status == WARN and "10 of 20 readings failed" in flaky.text, flaky.text
    bad = check_alpha(sensor_frames([1] * 5 + [2] * 15))
    assert bad.status == FAIL and "15 of 20 readings failed" in bad.text
    assert "GPX trace to D8 is cut" in bad.text and "`dwt alpha --off`" in bad.text
    # a sensor whose readings just went off again after failing is no pass either
    assert check_alpha(sensor_frames([2, 2, 0])).status == FAIL


@pytest.mark.parametrize("robot", [1.0], indirect=True)
def test_the_stand_in_robot_has_no_alpha_sensor(robot: StandIn, tmp_path: Path) -> None:
    r = run_dwt(["check", "--port", str(robot.link), "--no-motion"], cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "INFO  alpha sensor: off: alpha is dead-reckoned" in r.stdout, r.stdout


class StaleThenLive:
    """A port as the simulated robot's pty (sim/README.md) or a USB-serial chip's buffer
    gives it to a host that opens it after the robot has run alone for a while: what was
    kept of the old frames at once (the first of them cut off at its start), then, after
    the gap of the frames nobody heard, the frames of now, one per 50 ms of wall time."""

    PERIOD = 0.05

    def __init__(self, old_frames: int = 17, live_seq: int = 2000,
                 live_from: float = 0.05) -> None:
        import time
        self.clock = time.monotonic
        self.t0 = self.clock()
        old = [link.encode_frame(sample(seq=s, step=s, state=link.STATE_IDLE, faults=0,
                                        period_us=50000).pack())
               for s in range(1000, 1000 + old_frames)]
        # 1 KiB in the pty's kernel buffer at once, the 1 KiB the simulator kept 20 ms on
        self.buf = old[0][len(old[0]) // 2:] + b"".join(old[1:8])
        self.later: bytes = b"".join(old[8:])
        self.live, self.live_seq, self.live_from = 0, live_seq, live_from

    def _due(self) -> None:
        if self.later and self.clock() - self.t0 >= 0.02:
            self.buf, self.later = self.buf + self.later, b""
        while self.clock() - self.t0 >= self.live_from + self.live * self.PERIOD:
            s = self.live_seq + self.live
            self.buf += link.encode_frame(sample(seq=s, step=s, state=link.STATE_IDLE,
                                                 faults=0, period_us=50000).pack())
            self.live += 1

    @property
    def in_waiting(self) -> int:
        self._due()
        return len(self.buf)

    def read(self, n: int = 1) -> bytes:
        import time
        self._due()
        if not self.buf:
            time.sleep(0.005)
            return b""
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def write(self, data: bytes) -> int:
        return len(data)


def test_frames_kept_from_before_the_port_opened_are_not_counted_as_link_losses(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """README: start the simulated robot, then point `dwt check` at its pty. The old frames
    it gets first, and the gap after them, are not the link's doing: a link that loses
    nothing from the open on passes (it failed with "19 frames in 1 s at 50 ms, 49 dropped,
    1 corrupt" on every run started more than about a second after the simulator)."""
    import io
    from dwt import check
    from dwt.check import INFO, Item
    monkeypatch.setattr(check, "check_friction", lambda reader: Item(INFO, "friction", "-"))
    port = StaleThenLive()
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    items = check.run_checks(reader, motion=False, out=io.StringIO(), boot_timeout=2)
    first = items[0]
    assert first.name == "link" and first.status == PASS, first.text
    assert "0 dropped, 0 corrupt" in first.text, first.text


def test_a_robot_that_the_open_reset_is_waited_for(monkeypatch: pytest.MonkeyPatch) -> None:
    """A real Uno resets when its port opens (README); its USB-serial chip may still hand
    over a few frames from before (`dwt-robot-sim --reset-on-open --open-stale-bytes 600`),
    then the bootloader is silent for 1.5 s (Optiboot, sim/README.md) and the firmware
    starts over at seq 0. The first frame is then an old one: `dwt check` must wait for
    the firmware instead of failing with "the telemetry stopped after the first frame"."""
    import io
    from dwt import check
    from dwt.check import INFO, Item
    monkeypatch.setattr(check, "check_friction", lambda reader: Item(INFO, "friction", "-"))
    port = StaleThenLive(old_frames=5, live_seq=0, live_from=1.5)
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    items = check.run_checks(reader, motion=False, out=io.StringIO(), boot_timeout=5)
    first = items[0]
    assert first.name == "link" and first.status == PASS, first.text
    assert "0 dropped, 0 corrupt" in first.text, first.text
