"""The encoder on alpha end to end, the firmware in simavr with the simulated AS5047P: `dwt
alpha --zero` finds the sensor's zero and the EEPROM keeps it over a power-off; alpha then
is the robot's true one within the sensor's count where the dead reckoning drifts (gear
backlash); the chassis reverses with it (`dwt drive --chassis`) and is refused without;
a magnet lost while reversing stops the robot; a sensor refused for counting the wrong way
is read again when the joystick takes over. The frames themselves:
test_alpha_sensor_bus.py."""
from __future__ import annotations

import binascii
import math
import struct
from pathlib import Path
from typing import Dict, Sequence, Tuple

import numpy as np
import pytest

from dwt import csvlog, link
from simrobot import REPO, SIM, SimRobot, build_without_usb
from test_chassis import chassis_twist
from test_reference_inputs import _dwt
from test_run_real import dwt
from test_usb import DATA, POLL_S, _t

ZERO = 5000                    # the simulated sensor's reading at alpha = 0 (its mounting)
COUNT = 2 * math.pi / 16384    # one count of the sensor [rad]


def stored_sensor(eeprom: Path, zero: int, flags: int = link.ALPHA_ENABLED) -> None:
    """An EEPROM holding the alpha sensor's configuration as settings.h lays it out:
    'F', version 3, the 24-byte friction record (none), u16 zero, u8 flags, u8 0, and the
    CRC-16/XMODEM of those 30 bytes, written here from the layout (not by the host)."""
    body = b"F\x03" + bytes(24) + struct.pack("<HBB", zero, flags, 0)
    crc = binascii.crc_hqx(body, 0)
    eeprom.write_bytes(body + struct.pack("<H", crc) + b"\xff" * (1024 - len(body) - 2))


def test_zero_found_and_kept_over_a_power_off(elf: Path, tmp_path: Path) -> None:
    eeprom = tmp_path / "eeprom.bin"
    sensor = ["--alpha-sensor", str(ZERO), "--eeprom", str(eeprom)]
    with SimRobot(elf, ["--realtime", *sensor], duration=90) as sim:
        sim.release()
        r = _dwt(["alpha", "--port", sim.pty, "--zero"])
        assert r.returncode == 0, r.stdout + r.stderr
        sim.reopen()
        frames = [t for _, t in zip(range(10), sim.frames(30))]
        sim.stop()  # the simulator writes its EEPROM to the file as it ends
    # The robot stands at alpha = 0: the sensor reads its zero, and alpha is 0.
    assert len(frames) == 10
    assert all(t.alpha_status == link.ALPHA_OK and t.alpha_angle == ZERO for t in frames)
    assert all(abs(t.alpha) < COUNT for t in frames)
    raw = eeprom.read_bytes()
    assert raw[:2] == b"F\x03"
    zero, flags, reserved = struct.unpack_from("<HBB", raw, 26)
    assert (zero, flags, reserved) == (ZERO, link.ALPHA_ENABLED, 0)
    assert struct.unpack_from("<H", raw, 30)[0] == binascii.crc_hqx(raw[:30], 0)
    # Powered on again: the sensor is read from the first frame on, nothing sent.
    with SimRobot(elf, sensor, duration=0.5) as sim:
        again = list(sim.frames(30))
    assert again and all(t.alpha_status == link.ALPHA_OK for t in again)


@pytest.mark.usefixtures("elf")  # the session's build: the simulator
def test_read_by_the_firmware_built_without_the_usb_files(tmp_path: Path) -> None:
    """A robot without the USB host shield runs the firmware built without the USB files
    (usb_weak.cpp links instead), and the alpha sensor needs the SPI bus all the same. The
    sensor's zero reading comes back whole, from the first frame on, with no reset (it
    hung on its first byte with the SPI off: a watchdog reset every 128 ms, no frame)."""
    elf = build_without_usb(REPO, tmp_path)
    eeprom = tmp_path / "eeprom.bin"
    stored_sensor(eeprom, ZERO)
    with SimRobot(elf, ["--alpha-sensor", str(ZERO), "--eeprom", str(eeprom)],
                  duration=1.0) as sim:
        frames = list(sim.frames(30))
        summ = sim.summary()
    assert summ["watchdog_resets"] == 0, summ["reset_times"]
    assert len(frames) >= 15  # 1 s at 50 ms, the first tick 50 ms after the boot
    assert all(t.alpha_status == link.ALPHA_OK and t.alpha_angle == ZERO for t in frames)


def _parking(elf: Path, tmp: Path, sensed: bool) -> float:
    """Parking under computed torque with 3 degrees of backlash at each gearhead: the
    largest difference between the firmware's alpha and the robot's true one (the
    simulator's trace at the step's end) over the last 10 logged steps, the robot standing
    (Idle, after the Hold phase)."""
    eeprom = tmp / f"e-{sensed}.bin"
    stored_sensor(eeprom, ZERO, link.ALPHA_ENABLED if sensed else 0)
    csv, trace = tmp / f"p-{sensed}.csv", tmp / f"p-{sensed}-tr.csv"
    sim = ["--trace-csv", str(trace), "--trace-hz", "1000", "--backlash", "3",
           "--eeprom", str(eeprom), "--alpha-sensor", str(ZERO)]
    r = _dwt(["hil", "--trajectory", "parking", "--controller", "computed-torque",
              "--out", str(csv), "--elf", str(elf), "--simulator", str(SIM),
              *[f"--sim-arg={a}" for a in sim]])
    assert r.returncode == 0, r.stderr[-2000:]
    run = csvlog.read_run(csv)
    assert (run["alpha_status"] == (link.ALPHA_OK if sensed else link.ALPHA_OFF)).all()
    assert (run["state"][-10:] == link.STATE_IDLE).all()
    tr = np.genfromtxt(trace, delimiter=",", names=True)
    worst = 0.0
    for step, alpha in zip(run["step"][-10:], run["alpha_rad"][-10:]):
        j = int(np.searchsorted(tr["fw_steps"], step + 1))  # the first sample after it
        assert j < len(tr)
        worst = max(worst, abs(float(alpha) - float(tr["alpha_rad"][j])))
    return worst


def test_alpha_is_the_robots_where_the_dead_reckoning_drifts(elf: Path, tmp_path: Path) -> None:
    """The encoders see the rotors, not the wheels behind the gearheads' play, so eq. 103
    integrates the play's error into alpha: a wheel's angle can be off by half the play
    (0.026 rad), which is (r / l5) x 0.026 = 5.2 mrad = 14 counts of alpha if the other
    wheel's is not. Here the dead reckoning must be off by more than 5 counts (a third of
    that). The sensor reads alpha itself: to within the count that its floor drops (and
    binary32's rounding of alpha)."""
    sensed_err = _parking(elf, tmp_path, sensed=True)
    reckoned_err = _parking(elf, tmp_path, sensed=False)
    print(f"alpha at rest: sensed {sensed_err / COUNT:.2f} counts off, dead-reckoned "
          f"{reckoned_err / COUNT:.2f}")
    assert sensed_err <= 1.1 * COUNT
    assert reckoned_err > 5 * COUNT


def _drive(elf: Path, tmp: Path, script: str, sim_args: Sequence[str],
           timeout: float = 60) -> Tuple[int, str, Dict, Dict]:
    """`dwt drive --chassis --script` on a robot with the sensor fitted: the exit code, its
    stderr, the log's columns and the simulator's summary."""
    path, out, summ = tmp / "s.txt", tmp / "d.csv", tmp / "d.json"
    path.write_text(script)
    with SimRobot(elf, ["--realtime", "--summary", str(summ), *sim_args],
                  duration=600) as robot:
        robot.release()
        p = dwt(["drive", "--port", robot.pty, "--out", str(out), "--script", str(path),
                 "--chassis"])
        _, stderr = p.communicate(timeout=timeout)
        robot.reopen()
        summary = robot.stop()
    run = csvlog.read_run(out) if out.exists() and out.stat().st_size else {}
    return p.returncode, stderr, run, summary


@pytest.mark.parametrize("v6,w6", [(-0.3, 0.5), (-0.4, -1.0)])
def test_the_chassis_reverses_with_the_sensor(elf: Path, tmp_path: Path, v6: float,
                                              w6: float) -> None:
    """Eqs. 13-14 written out: v6 = v5 cos(alpha), w6 = v5 sin(alpha) / l0, from the logged
    wheel rates and alpha (the sensor's: the robot's own, test above); the robot's true
    alpha stays off a jackknife."""
    eeprom = tmp_path / "e.bin"
    stored_sensor(eeprom, ZERO)
    code, stderr, run, summ = _drive(elf, tmp_path, f"0 {v6} {w6}\n4.0 stop\n",
                                     ["--eeprom", str(eeprom), "--alpha-sensor", str(ZERO)])
    assert code == 0, stderr
    late = (run["state"] == link.STATE_CHASSIS) & (run["t_s"] > 3.0)  # the last second
    assert late.sum() >= 15
    got_v6, got_w6 = chassis_twist(run, late)
    assert got_v6 == pytest.approx(v6, abs=0.03), (got_v6, got_w6)
    assert got_w6 == pytest.approx(w6, abs=0.05 * abs(w6) + 0.05), (got_v6, got_w6)
    assert (run["alpha_status"] == link.ALPHA_OK).all()
    assert abs(summ["plant"]["alpha"]) < math.pi / 2


def test_reversing_is_refused_without_the_sensor(elf: Path, tmp_path: Path) -> None:
    """Dead-reckoned, alpha would diverge backwards (test_chassis natively): the host
    refuses the script before anything moves (exit 2, its line named)."""
    code, stderr, run, summ = _drive(elf, tmp_path, "0 -0.3 0.5\n4.0 stop\n", [])
    assert code == 2, stderr
    assert "line 1" in stderr and "alpha" in stderr, stderr
    assert abs(summ["plant"]["x5"]) < 1e-3 and abs(summ["plant"]["y5"]) < 1e-3


def test_a_magnet_lost_while_reversing_stops_the_robot(elf: Path, tmp_path: Path) -> None:
    """From 5 s (simulated) the sensor's DIAAGC says the magnet is gone: the firmware reads
    errors, dead-reckons, and 0.25 s (kAlphaFreshTime) after its last good reading stops
    the reversing chassis with kFaultEncoder, latched; the drive ends with exit 1. The
    fault's time counts from the simulator's start, the script's from the drive's first
    frame of its Manual: 5 s leaves the drive's set-up 4.75 s (at 2 s, a loaded machine
    once logged the error from the first row on), and the script still reverses then."""
    eeprom = tmp_path / "e.bin"
    stored_sensor(eeprom, ZERO)
    code, stderr, run, summ = _drive(
        elf, tmp_path, "0 -0.3 0.5\n6.0 stop\n",
        ["--eeprom", str(eeprom), "--alpha-sensor", str(ZERO), "--alpha-sensor-fail-at", "5"])
    assert code == 1, stderr
    assert "alpha" in stderr, stderr
    bad = run["alpha_status"] == link.ALPHA_ERROR
    assert bad.any() and (run["alpha_status"][~bad] == link.ALPHA_OK).all()
    first_bad = int(np.argmax(bad))
    assert first_bad > 0, "the drive began after the sensor failed: no good reading logged"
    assert bad[first_bad:].all()  # an error from then on
    stopped = np.flatnonzero(run["faults"].astype(int) & link.FAULT_ENCODER)
    assert stopped.size, "no kFaultEncoder"
    period = 0.05
    # Stopped at the step kAlphaFreshTime after the last good reading (5 steps at 50 ms).
    assert int(stopped[0]) - (first_bad - 1) == round(0.25 / period)
    assert (run["state"][int(stopped[0]):] == link.STATE_IDLE).all()


def test_a_sensor_counting_the_wrong_way_is_refused_while_reversing(elf: Path,
                                                                    tmp_path: Path) -> None:
    """The sensor mounted the other way round than its configuration says: it reads -alpha.
    Left in charge, the reversing chassis turned the robot round (alpha -3.09 rad, the
    chassis then driving forward at +0.31 m/s for -0.30 asked). The loop refuses it once
    its readings' change and the wheels' (eq. 103) differ by kAlphaDriftLimit (0.1 rad:
    the true alpha has moved about 0.05), stops the chassis at that step with
    kFaultEncoder, and says ALPHA_REFUSED; the drive ends with exit 1 naming the cause.
    The drive's closing Stop has the sensor read again."""
    eeprom = tmp_path / "e.bin"
    stored_sensor(eeprom, ZERO)
    script, out = tmp_path / "s.txt", tmp_path / "d.csv"
    script.write_text("0 -0.3 0.5\n4.0 stop\n")
    with SimRobot(elf, ["--realtime", "--eeprom", str(eeprom), "--alpha-sensor", str(ZERO),
                        "--alpha-sensor-reversed"], duration=600) as robot:
        robot.release()
        p = dwt(["drive", "--port", robot.pty, "--out", str(out), "--script", str(script),
                 "--chassis"])
        _, stderr = p.communicate(timeout=60)
        robot.reopen()
        after = robot.next_frames(10)
        summ = robot.stop()
    assert p.returncode == 1, stderr
    assert "refused the alpha sensor" in stderr and "wrong way" in stderr, stderr
    run = csvlog.read_run(out)
    refused = run["alpha_status"] == link.ALPHA_REFUSED
    assert refused.any()
    first = int(np.argmax(refused))
    assert (run["alpha_status"][:first] == link.ALPHA_OK).all()
    stopped = np.flatnonzero(run["faults"].astype(int) & link.FAULT_ENCODER)
    assert stopped.size and int(stopped[0]) == first  # stopped at the refusing step
    assert (run["state"][first:] == link.STATE_IDLE).all()
    # The refusing frame's angle is the sensor's reading of the true alpha (reversed):
    # about 0.05 rad when the sum passed 0.1, plus what a period reversing at 0.3 m/s
    # adds (alpha_dot up to about 1 rad/s: 0.05 rad).
    moved = abs(run["alpha_angle"][first] - ZERO) * COUNT
    assert 0.02 < moved < 0.15, moved
    # Then the motors are off: the robot coasts to rest, not turned round (alpha -3.09
    # without the check).
    assert abs(summ["plant"]["alpha"]) < math.pi / 4, summ["plant"]
    # After the drive's Stop the readings are taken again (at rest they are not checked).
    assert after and after[-1].alpha_status == link.ALPHA_OK, [t.alpha_status for t in after]


def test_a_refused_sensor_is_read_again_when_the_joystick_takes_over(elf: Path,
                                                                     tmp_path: Path) -> None:
    """The reversed sensor again, the joystick driving forward and turning right (w5 < 0,
    so alpha goes negative and the sensor reads it positive): the loop refuses it and
    dead-reckons, and neither the dead man's stop nor standing still takes it back (only
    someone taking charge: commands.cpp). A fresh press of button 1 is the joystick taking
    over: from that step the sensor is read again (ALPHA_OK, the loop's alpha its reading),
    and it is still checked, so driving on refuses it once more."""
    eeprom, script = tmp_path / "e.bin", tmp_path / "j.txt"
    stored_sensor(eeprom, ZERO)
    press, release, again, drive = 0.8, 1.6, 2.6, 3.2  # [s] simulated
    script.write_text(f"0.6 0 0 0 0 c 1\n{press} 0.2 -0.5 0 0 c 1\n{release} 0 0 0 0 c 0\n"
                      f"{again} 0 0 0 0 c 1\n{drive} 0.2 -0.5 0 0 c 1\n")
    with SimRobot(elf, ["--eeprom", str(eeprom), "--alpha-sensor", str(ZERO),
                        "--alpha-sensor-reversed", "--joystick-descriptor",
                        str(DATA / "freedom24-synthetic.hex"), "--joystick-script",
                        str(script)], duration=drive + 0.8) as robot:
        frames = list(robot.frames())
    lag = POLL_S + frames[-1].period_us * 1e-6  # a report reaches the loop's next step

    def status(t0: float, t1: float) -> list:
        return [f.alpha_status for f in frames if t0 + lag <= _t(f) < t1]

    def reading(f: link.Telemetry) -> float:  # the sensor's alpha as configured [rad]
        return link.alpha_counts(f.alpha_angle, ZERO, False) * COUNT

    driven = status(press, again)  # driving, then stopped by the dead man and standing
    assert driven[0] == link.ALPHA_OK and driven[-1] == link.ALPHA_REFUSED, driven
    first = driven.index(link.ALPHA_REFUSED)
    assert all(s == link.ALPHA_REFUSED for s in driven[first:]), driven
    idle = [f for f in frames if release + lag <= _t(f) < again]
    assert idle and all(f.state == link.STATE_IDLE for f in idle)
    assert all(f.alpha < 0 < reading(f) for f in idle)  # dead-reckoned, not the reading
    taken = [f for f in frames if again + lag <= _t(f) < drive]
    assert taken
    assert all(f.alpha_status == link.ALPHA_OK and f.state == link.STATE_MANUAL
               for f in taken), [(f.alpha_status, f.state) for f in taken]
    assert all(abs(f.alpha - reading(f)) <= COUNT for f in taken)
    redriven = status(drive, drive + 0.8)
    assert redriven[-1] == link.ALPHA_REFUSED, redriven
