"""`dwt check` on the firmware in simavr: a well-wired robot passes, and each wiring fault
the simulator can make (--miswire-encoder N: UP/DN inverted; --cut-sense N: VPROPI not
wired) is found and named, on the right motor."""
from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import List

import pytest

from dwt import model
from dwt.check import MOTION_S, V5_TEST
from simrobot import SimRobot

HOST = Path(__file__).resolve().parents[1]


def run_check(robot: SimRobot, *args: str) -> subprocess.CompletedProcess:
    """`dwt check` on the simulated robot's pty, with our end of it kept open (unread: dwt
    check is its only reader) until dwt check has ended. Released first, the port had no
    host from then until dwt check opened it: the simulator, like a USB-serial chip, then
    keeps only 2 KiB of frames (sim/serial_link.h), and dwt check got those, a gap and the
    frames of now. Its link check counted the gap as dropped frames and failed whenever
    dwt check took more than about 0.85 s to open the port (17 frames of 120 bytes at 50
    ms), as it does on a loaded machine (2 s late: "36 dropped, 1 corrupt"). With a host
    there all along, nothing is dropped before dwt check listens, and whatever is lost
    while it does still fails the link check."""
    try:
        return subprocess.run([sys.executable, "-m", "dwt", "check", "--port", robot.pty,
                               *args], capture_output=True, text=True, timeout=60,
                              env=dict(os.environ, PYTHONPATH=str(HOST)))
    finally:
        robot.release()


def check(elf: Path, sim_args: List[str]) -> subprocess.CompletedProcess:
    # Real time: the motion test's keep-alive is in wall time, the firmware's in robot time.
    with SimRobot(elf, [*sim_args, "--realtime"], duration=600) as robot:
        return run_check(robot, "--yes")


def fails(r: subprocess.CompletedProcess) -> List[str]:
    return [ln for ln in r.stdout.splitlines() if ln.startswith("FAIL")]


def test_a_well_wired_robot_passes(elf: Path) -> None:
    r = check(elf, [])
    assert r.returncode == 0, r.stdout + r.stderr
    passed = [ln.split(":")[0].split(None, 1)[1] for ln in r.stdout.splitlines()
              if ln.startswith("PASS")]
    assert passed == ["link", "firmware", "faults at rest", "motor 1", "current 1",
                      "motor 2", "current 2"]


@pytest.mark.parametrize("motor", [1, 2])
def test_a_reversed_encoder_is_found_on_its_motor(elf: Path, motor: int) -> None:
    r = check(elf, ["--miswire-encoder", str(motor)])
    assert r.returncode == 1
    assert [ln.split(":")[0] for ln in fails(r)] == [f"FAIL  motor {motor}"], r.stdout
    assert "turned against its drive" in fails(r)[0]
    # Stopped at once (the loop runs away): far fewer counts than the whole test's drive,
    # 0.6 s at 0.05 m/s = 1.25 rad/s at the wheel, 19.2:1 to the rotor, 512 counts a turn.
    p = model.params()
    full = MOTION_S * V5_TEST / p.r * p.gearhead * 512 / (2 * math.pi)
    counts = int(re.search(r"([+-]\d+) counts", fails(r)[0]).group(1))
    assert abs(counts) < full / 4, (counts, full)


def test_a_cut_current_sense_is_found(elf: Path) -> None:
    r = check(elf, ["--cut-sense", "2"])
    assert r.returncode == 1
    assert [ln.split(":")[0] for ln in fails(r)] == ["FAIL  current 2"], r.stdout


def test_a_duty_weighted_current_sense_is_a_warning_not_a_failure(elf: Path) -> None:
    """With the datasheet's RC filter on VPROPI (--sense-model filtered: duty x |i|) the
    test's few percent of duty read about nothing on both motors, which must not fail a
    well-wired robot: a warning on each, exit 0."""
    r = check(elf, ["--sense-model", "filtered"])
    assert r.returncode == 0, r.stdout + r.stderr
    warned = [ln.split(":")[0] for ln in r.stdout.splitlines() if ln.startswith("WARN")]
    assert warned == ["WARN  current 1", "WARN  current 2"], r.stdout
    assert not fails(r)


JOY = Path(__file__).resolve().parents[2] / "test" / "data" / "joystick"


def check_joystick(elf: Path, script: str, seconds: str) -> subprocess.CompletedProcess:
    with SimRobot(elf, ["--realtime", "--joystick-descriptor",
                        str(JOY / "freedom24-synthetic.hex"), "--joystick-script",
                        str(JOY / script)], duration=600) as robot:
        r = run_check(robot, "--no-motion", "--joystick", "--joystick-seconds", seconds)
        robot.reopen()
        after = list(robot.frames(wall_timeout=0.3))
    return r, after


def test_the_joystick_controls_are_seen_and_the_robot_held(elf: Path) -> None:
    r, after = check_joystick(elf, "check_controls.txt", "15")
    assert r.returncode == 0, r.stdout + r.stderr
    for name in ("button 1", "stick forward", "stick right"):
        assert f"PASS  {name}: seen" in r.stdout, r.stdout
    # Held still: the host's Manual (0, 0) had the robot, and its Stop disarmed the stick.
    assert after and all(f.state == 0 and f.pwm1 == 0 and f.pwm2 == 0 for f in after)
    assert abs(after[-1].count1) < 20 and abs(after[-1].count2) < 20


def test_joystick_controls_never_used_fail(elf: Path) -> None:
    r, _ = check_joystick(elf, "neutral.txt", "2")
    assert r.returncode == 1
    assert [ln.split(":")[0] for ln in fails(r)] == [
        "FAIL  button 1", "FAIL  stick forward", "FAIL  stick right"], r.stdout


def test_a_robot_without_the_usb_shield_passes(elf: Path) -> None:
    r = check(elf, ["--no-usb-chip"])
    assert r.returncode == 0, r.stdout
    assert "INFO  usb: no MAX3421E" in r.stdout


def test_joystick_check_without_a_joystick_fails(elf: Path) -> None:
    with SimRobot(elf, ["--realtime"], duration=600) as robot:
        r = run_check(robot, "--no-motion", "--joystick")
    assert r.returncode == 1 and "FAIL  joystick: none running" in r.stdout, r.stdout
