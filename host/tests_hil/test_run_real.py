"""`dwt run` on the firmware in simavr, through the simulator's pty as through a robot's
USB serial port: the input runs to its end, and an interrupted run leaves the robot
stopped."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import List, Tuple

import pytest

from dwt import csvlog, link
from procwait import signal_when
from simrobot import SimRobot

HOST = Path(__file__).resolve().parents[1]


def dwt(args: List[str]) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(HOST))
    return subprocess.Popen([sys.executable, "-m", "dwt", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)


def start_drive(robot: SimRobot, tmp_path: Path, script: str) -> Tuple[subprocess.Popen, Path]:
    """`dwt drive --script` (the lines given) on the simulated robot's pty, released to it;
    returns the process and its CSV path."""
    path, out = tmp_path / "s.txt", tmp_path / "d.csv"
    path.write_text(script)
    robot.release()
    return dwt(["drive", "--port", robot.pty, "--out", str(out), "--script", str(path)]), out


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
        stderr = signal_when(p, lambda: out.exists() and len(out.read_text().splitlines()) > 1,
                             "nothing logged", settle=0.3, timeout=30)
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


def test_drive_script_moves_the_firmware_and_stops_it(elf: Path, tmp_path: Path) -> None:
    """`dwt drive --script`: 0.3 m/s straight ahead for 2 s, simulated in real time (the
    keep-alive is in wall time, the firmware's 200 ms time-out in robot time). The carrier
    covers 0.3 x 2 m less the lag of the wheel-rate loop, v / rho = 0.03 m (a first-order
    response with pole -rho, rho = 10); 0.05 m allows for the 50 ms period and the torque
    limit at the start. No command time-out on the way, Idle with PWM 0 after the Stop."""
    with SimRobot(elf, ["--realtime"], duration=600) as robot:
        p, out = start_drive(robot, tmp_path, "0 0.3 0\n2.0 stop\n")
        _, stderr = p.communicate(timeout=60)
        robot.reopen()
        frames = list(robot.frames(wall_timeout=0.5))
    assert p.returncode == 0, stderr
    run = csvlog.read_run(out)
    manual = run["state"] == link.STATE_MANUAL
    assert manual.sum() * 0.05 == pytest.approx(2.0, abs=0.1)
    assert run["y5_m"][manual][-1] == pytest.approx(0.6 - 0.3 / 10, abs=0.05)
    assert not (run["faults"].astype(int) & 1).any()          # kFaultCommandTimeout
    assert frames and frames[-1].state == link.STATE_IDLE
    assert frames[-1].pwm1 == 0 and frames[-1].pwm2 == 0


def test_drive_ends_when_the_firmware_restarts(elf: Path, tmp_path: Path) -> None:
    """The firmware hangs 1.5 s in (--hang-at: interrupts off for good) and its watchdog
    resets it; it comes back Idle. `dwt drive` must end there (exit 1, said why) rather than
    set the rebooted robot moving again with its next keep-alive."""
    with SimRobot(elf, ["--realtime", "--hang-at", "1.5"], duration=600) as robot:
        p, out = start_drive(robot, tmp_path, "0 0.2 0\n6 stop\n")
        _, stderr = p.communicate(timeout=60)
        robot.reopen()
        frames = list(robot.frames(wall_timeout=0.5))
        summ = robot.stop()
    assert summ["watchdog_resets"] == 1
    assert p.returncode == 1 and "the robot restarted" in stderr, stderr
    assert frames and all(f.state == link.STATE_IDLE for f in frames)


def test_drive_ends_when_the_robots_frames_stop_coming(elf: Path, tmp_path: Path) -> None:
    """The robot's TX line is cut 2 s in (--serial-tx-cut-at: the host's bytes still
    arrive). `dwt drive --script`, whose clock runs on the frames, held its 0.2 m/s and
    kept the robot going for as long as it ran; now it stops sending after 0.5 s without
    a frame and exits 1, and the firmware's 200 ms time-out stops the robot."""
    cut = 2.0
    with SimRobot(elf, ["--realtime", "--serial-tx-cut-at", f"{cut:g}"], duration=600,
                  trace=True) as robot:
        path, out = tmp_path / "s.txt", tmp_path / "d.csv"
        path.write_text("0 0.2 0\n20 stop\n")
        robot.release()
        p = dwt(["drive", "--port", robot.pty, "--out", str(out), "--script", str(path)])
        _, stderr = p.communicate(timeout=60)
        time.sleep(1.5)  # real time: the robot runs on past the time-out (no frame to wait for)
        summ = robot.stop()
        trace = robot.trace()
    assert [f["kind"] for f in summ["faults_injected"]] == ["serial_tx_cut"]
    assert p.returncode == 1 and "no good telemetry frame for 0.5 s" in stderr, stderr
    driven = [r for r in trace if r["t_s"] < cut]
    assert any(abs(r["v1_V"]) > 0.1 for r in driven), "the robot never drove"
    # 0.5 s of wall time in a real-time run, then the 200 ms time-out: 1 s is a wide margin
    stopped = [r for r in trace if r["t_s"] >= cut + 1.0]
    assert stopped and all(abs(r["v1_V"]) < 1e-9 and abs(r["v2_V"]) < 1e-9 for r in stopped)


def test_drive_ends_when_a_hung_step_stopped_the_robot(elf: Path, tmp_path: Path) -> None:
    """At 5 ms the firmware's control step is held up for 20 ms (--hang-in-step-for, with
    interrupts on): the firmware stops the robot and keeps kFaultOverrun until a start.
    `dwt drive` must end there (exit 1, said why), not carry on sending set-points to a
    robot that stands (every Manual refused, NotArmed) and call the script done."""
    args = ["--realtime", "--hang-in-step-at", "1.5", "--hang-in-step-for", "0.02"]
    with SimRobot(elf, args, duration=600) as robot:
        path, out = tmp_path / "s.txt", tmp_path / "d.csv"
        path.write_text("0 0.2 0\n6 stop\n")
        robot.release()
        p = dwt(["drive", "--port", robot.pty, "--out", str(out), "--script", str(path),
                 "--period-ms", "5"])
        _, stderr = p.communicate(timeout=60)
        summ = robot.stop()
    assert [f["kind"] for f in summ["faults_injected"]] == ["hang_in_step", "hang_in_step_end"]
    assert summ["watchdog_resets"] == 0
    assert p.returncode == 1, stderr
    assert "the firmware stopped the robot: a control step ran two periods over" in stderr
    run = csvlog.read_run(out)
    assert int(run["state"][-1]) == link.STATE_IDLE and int(run["faults"][-1]) & link.FAULT_OVERRUN


def test_drive_ends_when_a_stall_of_this_pc_stopped_the_robot(elf: Path, tmp_path: Path) -> None:
    """`dwt drive` frozen for 0.5 s (SIGSTOP, as a PC that stalls): no Manual for longer
    than the firmware's 200 ms, so the robot stops on its command time-out. When dwt drive
    runs again it must not set the robot going by itself with its next keep-alive: it ends
    (exit 1, said why), and the robot stays Idle with PWM 0."""
    import signal
    with SimRobot(elf, ["--realtime"], duration=600) as robot:
        p, out = start_drive(robot, tmp_path, "0 0.2 0\n6 stop\n")
        deadline = time.monotonic() + 30
        while not (out.exists() and len(out.read_text().splitlines()) > 20):
            assert p.poll() is None and time.monotonic() < deadline, p.communicate()
            time.sleep(0.05)
        p.send_signal(signal.SIGSTOP)
        time.sleep(0.5)
        p.send_signal(signal.SIGCONT)
        _, stderr = p.communicate(timeout=60)
        robot.reopen()
        frames = list(robot.frames(wall_timeout=0.5))
    assert p.returncode == 1 and "command time-out" in stderr, stderr
    run = csvlog.read_run(out)
    assert (run["state"] == link.STATE_MANUAL).any()
    assert run["t_s"][-1] < 4.0, "it drove on until the script's end"
    assert frames and all(f.state == link.STATE_IDLE and f.pwm1 == 0 and f.pwm2 == 0
                          for f in frames)
