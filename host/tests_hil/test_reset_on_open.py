"""The host sessions on a robot that resets when its port opens, as a real Uno does (its
USB-serial chip pulses DTR into RESET; Optiboot is silent ~1.5 s): the simulator's
--reset-on-open (sim/open_reset.h). `dwt hil` and `dwt drive` wait out the silence and run
on the new boot, whose step count starts again at 0; nothing the firmware sent before the
open reaches them; the EEPROM outlives the reset, the robot's motion does not stop for it
(only the MCU resets), and the MCU is held: no step, no motor voltage, for the whole hold.
Frames from before the reset that a USB-serial chip still hands over (--open-stale-bytes)
only make a session set the robot up again."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List

import numpy as np
import pytest

from dwt import csvlog, link

import simrobot
from test_run_real import dwt, start_drive

HOLD_S = 1.5  # the default: Optiboot's silence (sim/open_reset.h)
WATCHDOG_RESET = 1 << 2  # kFaultWatchdogReset: this boot is not one


def _trace(path: Path) -> List[Dict[str, float]]:
    rows = path.read_text().strip().splitlines()
    head = rows[0].split(",")
    return [dict(zip(head, map(float, r.split(",")))) for r in rows[1:]]


def test_hil_runs_on_the_boot_after_the_reset(elf: Path, tmp_path: Path) -> None:
    csv, summ, trace = tmp_path / "s.csv", tmp_path / "summary.json", tmp_path / "trace.csv"
    sim_args = ["--reset-on-open", "--summary", str(summ), "--trace-csv", str(trace)]
    r = subprocess.run([sys.executable, "-m", "dwt", "hil", "--trajectory", "straight",
                        "--out", str(csv), "--elf", str(elf), "--simulator", str(simrobot.SIM),
                        *[f"--sim-arg={a}" for a in sim_args]],
                       capture_output=True, text=True, cwd=simrobot.REPO, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("straight paper hil rho=10 50 ms"), r.stdout
    s = json.loads(summ.read_text())
    # dwt hil's open reset the robot, once; no watchdog in it.
    assert s["open_resets"] == 1 and s["resets"] == 1 and s["watchdog_resets"] == 0, s
    assert s["reset_on_open_s"] == HOLD_S and s["serial"]["first_opens"] == 1
    reset_t = s["reset_times"][0]

    # The whole input, from the set-up on, every step one frame: the new boot's.
    run = csvlog.read_run(csv)
    step = run["step"].astype(int)
    assert np.all(np.diff(step) == 1), "a step without its frame"
    assert len(step) >= 4.0 / 0.05 and step[0] < 20, (len(step), step[0])
    assert run["y5_m"][-1] == pytest.approx(2.0, abs=0.1)  # 2.0 m along +y: it ran to its end
    assert int(run["state"][-1]) == link.STATE_IDLE
    assert not np.any(run["faults"].astype(int) & WATCHDOG_RESET)

    # Held: from the reset no step and no motor voltage for the hold; the first step after
    # it then comes at least HOLD_S after the reset (plus the firmware's own 50 ms to its
    # first tick), and the CSV's steps are all of that boot.
    rows = _trace(trace)
    held = [x for x in rows if reset_t < x["t_s"] < reset_t + HOLD_S]
    assert len(held) >= 0.9 * HOLD_S * 100, len(held)  # the trace's 100 Hz
    # The count where the reset left it (a step may have ended between the trace's last
    # row before the reset and the reset itself): it stays there, motors off.
    at_reset = held[0]["fw_steps"]
    assert all(x["fw_steps"] == at_reset and x["v1_V"] == 0 and x["v2_V"] == 0 for x in held)
    first = next(x for x in rows if x["fw_steps"] > at_reset)
    assert first["t_s"] >= reset_t + HOLD_S + 0.05, (first, reset_t)
    assert rows[-1]["fw_steps"] - at_reset >= step[-1] + 1


def test_nothing_sent_before_the_open_reaches_the_host(elf: Path) -> None:
    """A host that opens the port after the robot ran alone (here with a plain open, which
    flushes nothing) gets the new boot from its first frame on: none of the frames the
    firmware sent before, which would otherwise come first (up to 2 KiB of them, test_telemetry)
    and look like a robot that restarts under the host's eyes."""
    with simrobot.SimRobot(elf, ["--reset-on-open", "0.2", "--no-usb-chip"],
                           duration=600) as robot:
        before = robot.next_frames(10)
        robot.release()
        time.sleep(1.0)  # the robot runs alone: frames the host must not get
        robot.reopen()
        after = robot.next_frames(10)
        counters = robot.decoder.counters
        summ = robot.stop()
    assert len(before) == 10 and before[0].step == 0
    assert [t.step for t in after] == list(range(10)), [t.step for t in after]
    assert after[0].seq == 0 and counters.restarts == 0 and counters.corrupt == 0
    assert summ["open_resets"] == 2 and summ["serial"]["discarded"] > 0, summ["serial"]


def test_drive_runs_after_the_reset_its_open_makes(elf: Path, tmp_path: Path) -> None:
    """Another program had the port (and reset the robot with its own open); it closes it,
    and `dwt drive` opens it again: the robot resets once more, its step count starts again,
    and the drive waits out the silence and runs its script (as test_run_real's drive,
    simulated in real time: the keep-alives are wall-clock)."""
    with simrobot.SimRobot(elf, ["--realtime", "--reset-on-open"], duration=600) as robot:
        before = robot.next_frames(40)
        assert len(before) == 40, "no frames after the first open's reset"
        last_before = before[-1].step
        p, out = start_drive(robot, tmp_path, "0 0.3 0\n2.0 stop\n")
        _, stderr = p.communicate(timeout=90)
        summ = robot.stop()  # not reopened: that would reset it again
    assert p.returncode == 0, stderr
    assert summ["open_resets"] == 2 and summ["resets"] == 2 and summ["watchdog_resets"] == 0
    t0, t1 = summ["reset_times"]
    assert t1 - t0 >= HOLD_S + 40 * 0.05  # the drive's open, after the 40 frames we read
    run = csvlog.read_run(out)
    step = run["step"].astype(int)
    # The step count started again: the drive's first frame is one of the new boot's.
    assert step[0] < 20 < last_before, (step[0], last_before)
    assert np.all(np.diff(step) == 1)
    manual = run["state"] == link.STATE_MANUAL
    assert manual.sum() * 0.05 == pytest.approx(2.0, abs=0.1)
    assert run["y5_m"][manual][-1] == pytest.approx(0.6 - 0.3 / 10, abs=0.05)
    assert not (run["faults"].astype(int) & (1 | WATCHDOG_RESET)).any()  # no time-out either


def test_a_reset_keeps_the_eeprom_and_the_moving_robot(elf: Path, tmp_path: Path) -> None:
    """The EEPROM survives the reset (the file written back at the end is the one loaded:
    bytes the firmware does not take for a record, so it writes nothing), and the robot's
    physical state does not reset with the MCU: the wheels that were turning coast on into
    the hold, with no motor voltage. In real time, so that the Manual's keep-alives, one a
    frame, keep it driving up to the reopen."""
    ee = tmp_path / "eeprom.bin"
    pattern = bytes((i * 37 + 11) & 0xFF for i in range(1024))
    ee.write_bytes(pattern)
    args = ["--realtime", "--reset-on-open", "0.5", "--eeprom", str(ee), "--no-usb-chip"]
    with simrobot.SimRobot(elf, args, duration=600, trace=True) as robot:
        robot.send(link.stop_command())
        driving = 0
        for t in robot.frames(wall_timeout=20):
            robot.send(link.manual_command(0, 10.0, 0.3, 0.0))
            driving += t.state in link.MANUAL_STATES
            if driving >= 20:  # 1 s at 0.3 m/s
                break
        assert driving >= 20, "the Manual was not taken"
        robot.release()
        robot.reopen()  # the second open: reset, held 0.5 s while the robot rolls on
        after = robot.next_frames(5)
        summ = robot.stop()
        rows = robot.trace()
    assert after and after[0].step < 5 and after[0].state == link.STATE_IDLE
    assert not any(t.faults & WATCHDOG_RESET for t in after)
    assert summ["open_resets"] == 2 and summ["reset_on_open_s"] == 0.5
    assert ee.read_bytes() == pattern
    t = summ["reset_times"][1]
    coast = [x for x in rows if t < x["t_s"] < t + 0.1]
    assert coast and all(x["v1_V"] == 0 and x["v2_V"] == 0 for x in coast)
    assert min(abs(x["thd1_radps"]) for x in coast) > 1.0, coast[:3]  # driven at ~8 rad/s


@pytest.mark.parametrize("session", ["run", "drive"])
def test_a_set_up_on_frames_from_before_the_reset_is_done_again(elf: Path, tmp_path: Path,
                                                                 session: str) -> None:
    """A USB-serial chip that buffers more than the 16U2 hands over 480 B (four frames) the
    firmware sent after the last close, ahead of the reset's silence (--open-stale-bytes).
    On them the session's set-up goes through: its Config, then a frame at that period,
    Idle. The new boot's step count then goes back: a restart before the session's own
    part began, so it sets the robot up again and runs (runner.py, `began`), rather than
    ending "restarted" with nothing done."""
    args = ["--realtime", "--reset-on-open", "--open-stale-bytes", "480", "--no-usb-chip"]
    with simrobot.SimRobot(elf, args, duration=600) as robot:
        assert len(robot.next_frames(20)) == 20  # the first open's boot, then the close
        robot.release()
        time.sleep(0.5)  # in real time: ten frames, 1,200 B, sent to nobody before the open
        if session == "drive":
            p, out = start_drive(robot, tmp_path, "0 0.3 0\n1.0 stop\n")
        else:
            out = tmp_path / "r.csv"
            p = dwt(["run", "--port", robot.pty, "--trajectory", "straight", "--out", str(out),
                     "--timeout", "60"])
        _, stderr = p.communicate(timeout=90)
        summ = robot.stop()
    assert p.returncode == 0, stderr
    assert summ["open_resets"] == 2 and summ["serial"]["stale"] == 480, summ["serial"]
    run = csvlog.read_run(out)
    step = run["step"].astype(int)
    assert step[0] < 40 and np.all(np.diff(step) == 1)  # all of the new boot
    moving = run["state"] == (link.STATE_MANUAL if session == "drive" else link.STATE_TRAJECTORY)
    assert moving.any()
