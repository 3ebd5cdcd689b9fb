"""`dwt run` on the firmware in simavr, through the simulator's pty as through a robot's
USB serial port: the input runs to its end, and an interrupted run leaves the robot
stopped."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import List

import pytest

from dwt import csvlog, link
from simrobot import SimRobot

HOST = Path(__file__).resolve().parents[1]


def dwt(args: List[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(HOST))
    return subprocess.Popen([sys.executable, "-m", "dwt", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def test_run_drives_the_firmware_through_the_straight_input(elf: Path, tmp_path: Path) -> None:
    out = tmp_path / "s.csv"
    with SimRobot(elf, duration=600) as robot:
        robot.release()
        p = dwt(["run", "--port", robot.pty, "--trajectory", "straight", "--period-ms", "20",
                 "--out", str(out), "--timeout", "60"])
        stdout, stderr = p.communicate(timeout=90)
    assert p.returncode == 0, stderr
    assert stdout.startswith("straight paper run rho=10 20 ms")
    run = csvlog.read_run(out)
    assert run["y5_m"][-1] == pytest.approx(2.0, abs=0.1)     # 2.0 m along +y (B.2)
    assert int(run["state"][-1]) == link.STATE_IDLE


def test_an_interrupted_run_leaves_the_firmware_stopped(elf: Path, tmp_path: Path) -> None:
    """SIGINT one second into the 4 s parking input (simulated in real time): dwt run sends
    Stop, and the frames after it show the robot Idle with both PWM at 0 well before the
    input would have ended by itself."""
    out = tmp_path / "p.csv"
    period = 0.05
    with SimRobot(elf, ["--realtime"], duration=600) as robot:
        robot.release()
        p = dwt(["run", "--port", robot.pty, "--trajectory", "parking", "--out", str(out),
                 "--timeout", "60"])
        try:
            end = time.monotonic() + 30
            while not (out.exists() and len(out.read_text().splitlines()) > 1):
                assert p.poll() is None and time.monotonic() < end, p.communicate()
                time.sleep(0.05)
            time.sleep(0.3)
            p.send_signal(signal.SIGINT)
            _, stderr = p.communicate(timeout=20)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        assert p.returncode == 130, stderr
        run = csvlog.read_run(out)
        assert (run["state"] == link.STATE_TRAJECTORY).all() and len(run["t_s"]) > 0
        first_step = int(run["step"][0])
        robot.reopen()
        frames = []
        for t in robot.frames(wall_timeout=1.0):
            frames.append(t)
    last = frames[-1]
    assert last.state == link.STATE_IDLE and last.pwm1 == 0 and last.pwm2 == 0
    # Stopped by the Stop, not by the input's end (4 s after its first step).
    assert (last.step - first_step) * period < 4.0 - 1.0
