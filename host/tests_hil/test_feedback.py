"""The firmware's feedback monitor (lib/dwt/src/dwt/feedback_monitor.h) on the simulated
robot: a reversed encoder (--miswire-encoder N) or an unplugged one (--cut-encoder N) stops
a reference input with its motor's fault bit, `dwt hil` says why and exits 1, and motion
needs a Stop before it is accepted again. The healthy runs of every trajectory and mode,
elsewhere in this suite, are what shows that it does not trip when it should not."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

import pytest

from dwt import link, plot
from dwt.csvlog import read_run

import simrobot
from test_run_real import dwt

SILENT = {1: 1 << 11, 2: 1 << 12}
REVERSED = {1: 1 << 13, 2: 1 << 14}
STALLED = 1 << 15  # either wheel
NOT_ARMED = 11  # dwt::Status::NotArmed, in Telemetry.status_page (its low nibble)


def hil(elf: Path, tmp: Path, sim_args: Sequence[str]) -> Tuple[subprocess.CompletedProcess,
                                                                 dict, List[dict]]:
    """A straight run under `dwt hil` with the plant traced; returns the process, the CSV
    columns and the trace rows."""
    csv, trace = tmp / "run.csv", tmp / "trace.csv"
    extra = [f"--sim-arg={a}" for a in [*sim_args, "--trace-csv", str(trace)]]
    r = subprocess.run([sys.executable, "-m", "dwt", "hil", "--trajectory", "straight",
                        "--out", str(csv), "--elf", str(elf), "--simulator", str(simrobot.SIM),
                        *extra], capture_output=True, text=True, cwd=simrobot.REPO, timeout=600)
    rows = trace.read_text().strip().splitlines()
    head = rows[0].split(",")
    return r, read_run(csv), [dict(zip(head, map(float, x.split(",")))) for x in rows[1:]]


def first_with(run: dict, bit: int) -> Optional[int]:
    hits = [i for i, f in enumerate(run["faults"].astype(int)) if f & bit]
    return hits[0] if hits else None


def travel(trace: List[dict]) -> float:
    return math.hypot(trace[-1]["x5_m"] - trace[0]["x5_m"], trace[-1]["y5_m"] - trace[0]["y5_m"])


@pytest.mark.parametrize("motor", [1, 2])
def test_a_reversed_encoder_stops_the_run_at_once(elf: Path, motor: int, tmp_path: Path) -> None:
    r, run, trace = hil(elf, tmp_path, ["--miswire-encoder", str(motor)])
    assert r.returncode == 1, r.stderr[-1500:]
    assert f"encoder {motor} counts the wrong way" in r.stderr
    i = first_with(run, REVERSED[motor])
    assert i is not None, "no reversed fault in the log"
    assert not int(run["faults"][i]) & REVERSED[3 - motor]
    # Within a second of the start, and stopped from that frame on (state Idle, PWM 0).
    assert run["t_s"][i] < 1.0
    assert all(run["state"][i:] == link.STATE_IDLE)
    assert all(run["pwm1"][i:] == 0) and all(run["pwm2"][i:] == 0)
    # The straight reference covers 2 m; the robot itself moved a few centimetres.
    assert travel(trace) < 0.1, travel(trace)


@pytest.mark.parametrize("motor", [1, 2])
def test_an_encoder_unplugged_mid_run_stops_it_after_a_quarter_second(
        elf: Path, motor: int, tmp_path: Path) -> None:
    cut_at = 2.0  # simulator time: the run is under way (it starts a few steps after boot)
    r, run, _ = hil(elf, tmp_path, ["--cut-encoder", str(motor), "--cut-encoder-at", str(cut_at)])
    assert r.returncode == 1, r.stderr[-1500:]
    assert f"encoder {motor} counted nothing" in r.stderr
    i = first_with(run, SILENT[motor])
    assert i is not None, "no silent fault in the log"
    # The firmware's own clock: steps of 50 ms from its boot, the simulator's time 0.
    t_trip = run["step"][i] * 0.05
    assert cut_at + 0.25 - 0.05 <= t_trip <= cut_at + 0.25 + 0.2, t_trip
    assert all(run["pwm1"][i:] == 0) and all(run["pwm2"][i:] == 0)


def test_after_a_trip_motion_needs_a_stop(elf: Path) -> None:
    """Like a command time-out: the next Start is refused (NotArmed) until a Stop."""
    start = link.start_command(2, 0, 10.0)  # straight, paper law
    with simrobot.SimRobot(elf, ["--miswire-encoder", "1"], duration=8.0) as s:
        phase, tripped_at = "start", None
        refused = started_again = False
        for t in s.frames():
            if phase == "start":
                s.send(start)
                if t.state == link.STATE_TRAJECTORY:
                    phase = "running"
            elif phase == "running" and t.faults & REVERSED[1]:
                assert t.state == link.STATE_IDLE and t.pwm1 == 0 and t.pwm2 == 0
                phase, tripped_at = "again", t.step
                s.send(start)
            elif phase == "again" and t.step > tripped_at + 3:
                assert t.state == link.STATE_IDLE
                refused = t.last_status == NOT_ARMED
                s.send(link.stop_command())
                phase = "stopped"
            elif phase == "stopped" and t.state == link.STATE_IDLE:
                s.send(start)
                phase = "restart"
            elif phase == "restart" and t.state == link.STATE_TRAJECTORY:
                started_again = True
                # A new start clears the latched fault bit.
                assert not t.faults & REVERSED[1]
                break
        s.stop()
    assert tripped_at is not None, "the monitor never tripped"
    assert refused, "a Start right after the trip was not refused with NotArmed"
    assert started_again, "after a Stop the Start was not accepted"


def test_joystick_after_a_trip_needs_a_fresh_press_of_button_1(elf: Path) -> None:
    """Driving with the stick, button 1 held on: the trip stops the robot, and holding
    button 1 and the stick does not set it going again; releasing and pressing it does."""
    data = simrobot.REPO / "test" / "data" / "joystick"
    with simrobot.SimRobot(elf, ["--miswire-encoder", "1", "--joystick-descriptor",
                                 str(data / "freedom24-synthetic.hex"), "--joystick-script",
                                 str(data / "forward_repress.txt")], duration=4.4) as s:
        frames = list(s.frames())
        s.summary()
    t = [(f.step + 1) * f.period_us * 1e-6 for f in frames]  # simulated time of each frame
    trips = [i for i, f in enumerate(frames) if f.faults & REVERSED[1]]
    assert trips, "the monitor never tripped"
    first = trips[0]
    assert frames[first - 1].state == link.STATE_MANUAL  # the stick was driving it
    assert t[first] < 3.0
    held = [f for f, tf in zip(frames[first:], t[first:]) if tf < 3.2]
    assert held and all(f.state == link.STATE_IDLE and f.pwm1 == 0 and f.pwm2 == 0
                        for f in held), "it moved again with button 1 still held"
    assert all(f.joy_buttons & 1 for f, tf in zip(frames[first:], t[first:]) if tf < 2.95)
    again = [f for f, tf in zip(frames, t) if 3.2 < tf < 4.4]
    assert any(f.state == link.STATE_MANUAL for f in again), "a fresh press did not re-arm"


@pytest.mark.parametrize("wheel", [1, 2])
def test_a_wheel_blocked_on_the_floor_stops_the_drive(elf: Path, wheel: int,
                                                     tmp_path: Path) -> None:
    """`dwt drive` at 0.3 m/s, the wheel held from 3.0 s (simulator time, --stall-wheel N).
    Its rotor still turns as alpha swings round, so no encoder looks silent; the robot
    would pivot about the wheel for as long as the drive lasts. The loop's torque on the
    still wheel is about a quarter of the limit: 1.5 s of a fifth or more trips the
    stalled signature (native test_monitor: within 3 s with the dips below it). The log
    ends with the frame that says so, and `dwt plot` marks it."""
    stall_at = 3.0
    script, out = tmp_path / "s.txt", tmp_path / "d.csv"
    script.write_text("0 0.3 0\n9.0 stop\n")
    with simrobot.SimRobot(elf, ["--realtime", "--stall-wheel", str(wheel), "--stall-at",
                                 str(stall_at)], duration=600) as robot:
        robot.release()
        p = dwt(["drive", "--port", robot.pty, "--out", str(out), "--script", str(script)])
        _, stderr = p.communicate(timeout=60)
    assert p.returncode == 1, stderr[-1500:]
    assert "a wheel did not turn" in stderr, stderr[-1500:]
    run = read_run(out)
    i = first_with(run, STALLED)
    assert i is not None, "no stalled fault in the log"
    assert i == len(run["faults"]) - 1  # the drive's last frame
    assert not int(run["faults"][i]) & (SILENT[1] | SILENT[2] | REVERSED[1] | REVERSED[2])
    # The firmware's clock: step k ends (k + 1) periods after boot, the simulator's 0.
    t_trip = (run["step"][i] + 1) * 0.05
    assert stall_at + 1.5 <= t_trip <= stall_at + 3.0, t_trip
    assert abs(run[f"thd{wheel}_radps"][i]) < 0.5  # the log shows which wheel
    assert plot.stop_events(run) == [(i, ["wheel-stalled"])]


@pytest.mark.parametrize("kind", ["straight", "parking", "circle"])
def test_static_friction_is_not_a_silent_encoder(elf: Path, kind: str, tmp_path: Path) -> None:
    """Coulomb friction of 0.004 N m per rotor, two thirds of the rotor torque limit
    (0.1165 N m / 19.2): the motors stand still at the start until the loop's voltage breaks
    them away, below the silent threshold (20 % of the voltage limit at stall is 82 % of
    that torque), so the run goes to its end. Nor is it a stalled wheel: the wheels stand
    still under a fifth of the torque limit or more for less than the 1.5 s that trips it
    (the circle longest, 0.80 s, when this was written)."""
    csv = tmp_path / "run.csv"
    r = subprocess.run([sys.executable, "-m", "dwt", "hil", "--trajectory", kind,
                        "--out", str(csv), "--elf", str(elf), "--simulator", str(simrobot.SIM),
                        "--sim-arg=--motor-coulomb", "--sim-arg=0.004"],
                       capture_output=True, text=True, cwd=simrobot.REPO, timeout=600)
    assert r.returncode == 0, r.stderr[-1500:]
    run = read_run(csv)
    assert not any(int(f) & (SILENT[1] | SILENT[2] | STALLED) for f in run["faults"])
