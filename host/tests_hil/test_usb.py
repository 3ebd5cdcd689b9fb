"""USB host (issue 4): the firmware's MAX3421E driver and HID enumeration against the
simulated MAX3421E and joystick (sim/max3421e_model.cpp, sim/hid_device.cpp), through the
simulator's CLI. Checked on both sides: the simulator's summary (what the device saw:
address, configuration, SET_IDLE, reports delivered) and the telemetry (what the firmware
made of it: usb_state, joy_*, fault bits). Scripts and descriptors: test/data/joystick/,
format in docs/usb.md. Times are simulated seconds (telemetry step x period)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import pytest

from dwt import link, model
from dwt.csvlog import read_run

import simrobot

DATA = simrobot.REPO / "test" / "data" / "joystick"
DESCRIPTORS = ["freedom24-synthetic", "logitech-f310", "saitek-x52", "freedom24-fs64"]

USB_RUNNING = 6        # firmware/usb_host.h UsbState
USB_DETACHED = 0
USB_NO_CHIP = 2
USB_HID_REFUSED = 9
F_LOST = 1 << 6        # dwt/link.h
F_USB = 1 << 7
F_LAYOUT = 1 << 8
F_DEADMAN = 1 << 9
ENUM_BY_S = 0.45       # 20 ms sample + 200 ms settle + 50 ms reset + 20 ms + transfers


def _run(elf: Path, args: Sequence[str], duration: float) -> Tuple[List[link.Telemetry], Dict]:
    with simrobot.SimRobot(elf, list(args), duration=duration) as s:
        frames = list(s.frames())
        summ = s.summary()
    assert frames, "no telemetry"
    return frames, summ


def _t(f: link.Telemetry) -> float:
    """Simulated time of a frame: the first control step comes one period after boot."""
    return (f.step + 1) * f.period_us * 1e-6


def _between(frames: List[link.Telemetry], t0: float, t1: float) -> List[link.Telemetry]:
    """The frames of [t0, t1), never none: all() of no frame would pass (a firmware that
    stopped sending, a run shorter than the window)."""
    w = [f for f in frames if t0 <= _t(f) < t1]
    assert w, f"no telemetry frame in [{t0:g}, {t1:g}) s (last at {_t(frames[-1]) if frames else None})"
    return w


def _joy(name: str, script: str = "neutral", extra: Sequence[str] = ()) -> List[str]:
    return ["--joystick-descriptor", str(DATA / f"{name}.hex"),
            "--joystick-script", str(DATA / f"{script}.txt"), *extra]


@pytest.mark.parametrize("speed", ["full", "low"])
@pytest.mark.parametrize("desc", DESCRIPTORS)
def test_enumerates_every_descriptor(elf: Path, desc: str, speed: str) -> None:
    extra = ["--joystick-low-speed"] if speed == "low" else []
    frames, summ = _run(elf, _joy(desc, "forward_button1", extra), 1.4)
    usb = summ["usb"]
    assert usb["enumerated"] and usb["address"] == 1 and usb["configuration"] == 1, usb
    assert usb["speed"] == speed
    assert usb["set_idle"] == "ok"
    assert usb["reports_delivered"] > 0
    assert usb["burst_violations"] == 0 and usb["hxfr_while_busy"] == 0
    late = _between(frames, 1.0, 9.9)
    assert late and all(f.usb_state == USB_RUNNING for f in late)
    assert all(f.faults & (F_USB | F_LAYOUT | F_LOST) == 0 for f in late)
    # forward_button1: button 1 held and the stick full forward from 0.8 s
    assert all(f.joy_buttons == 1 and f.joy_y > 100 and f.joy_x == 0 for f in late)


def test_stick_and_buttons_follow_the_script(elf: Path) -> None:
    frames, _ = _run(elf, _joy("freedom24-synthetic", "forward_button1"), 3.2)
    assert all(f.joy_buttons == 0 for f in _between(frames, ENUM_BY_S, 0.58))
    assert _between(frames, ENUM_BY_S, 0.58)
    assert all(f.joy_buttons == 1 and f.joy_y == 0 for f in _between(frames, 0.65, 0.78))
    full = _between(frames, 0.85, 1.78)
    assert full and all(f.joy_y == 127 for f in full)
    half = _between(frames, 1.85, 2.38)
    assert half and all(30 < f.joy_y < 100 for f in half)  # -0.5 after the dead zone
    assert all(f.joy_buttons == 0 and f.joy_y == 0 for f in _between(frames, 2.85, 9.9))


def test_button9_press_and_release(elf: Path) -> None:
    frames, _ = _run(elf, _joy("logitech-f310", "circle_button9"), 1.3)
    assert all(f.joy_buttons == 0x101 for f in _between(frames, 0.85, 0.98))
    assert all(f.joy_buttons == 0x001 for f in _between(frames, 1.05, 9.9))
    # JoystickDriver: button 9 pressed with button 1 held (freshly pressed at 0.6 s)
    # starts the circle (TrajectoryKind 4)
    run = _between(frames, 0.9, 9.9)
    assert run and all(f.state == link.STATE_TRAJECTORY and f.kind == 4 for f in run)


def test_button9_starts_the_circle_in_the_step_that_takes_a_config(elf: Path) -> None:
    """The host changes the period on every frame (Config 40 and 50 ms in turn, each taken
    while idle) while button 9 is pressed, so the press lands in a step that also takes a
    Config. The new period is set first and the joystick's Start runs with it; set the
    other way round, set_period() stopped the circle in the step that started it, and the
    press was lost."""
    frames: List[link.Telemetry] = []
    # --realtime: a Config must answer each frame within its period, in simulated time.
    with simrobot.SimRobot(elf, [*_joy("freedom24-synthetic", "circle_button9"), "--realtime"],
                           duration=2.0) as s:
        for f in s.frames():
            frames.append(f)
            if len(frames) < 30:  # to about 1.35 s, past the press (0.8 to 1.0 s)
                s.send(link.config_command(90 - f.period_us // 1000))
    periods = {f.period_us for f in frames[:30]}
    assert periods == {40000, 50000}, periods  # the Configs were taken
    run = [f for f in frames if f.state == link.STATE_TRAJECTORY]
    assert run and all(f.kind == 4 for f in run), "the press did not start the circle"
    assert run[0].step < frames[29].step, "the circle started only after the Configs"


# Driving by joystick (lib/dwt JoystickDriver in the firmware): each way of losing the
# dead man or the link must stop the robot. T_EVENT is when the script (or the unplug)
# changes; the change reaches the firmware with the next interrupt poll (bInterval 10 ms
# + the transfer); the control step after that stops the robot, so within one period.
T_EVENT = 2.4
POLL_S = 0.012
JOY_TIMEOUT_S = 0.200  # dwt::JoystickConfig::timeout_us


def _v5(f: link.Telemetry) -> float:
    """Measured v5 from the wheel rates in telemetry, y = H thetadot (eq. 114)."""
    return float(model.outputs([f.thd1, f.thd2])[0])


def _drive_then(elf: Path, args: Sequence[str], delay: float, fault: int,
                early: float = 0.0) -> None:
    """The robot must still drive until T_EVENT + delay - early and be stopped (Idle,
    PWM 0, no drive voltage) from T_EVENT + delay + one poll + one period on."""
    with simrobot.SimRobot(elf, list(args), duration=T_EVENT + 0.6, trace=True) as s:
        frames = list(s.frames())
        trace = s.trace()
    # Button 1 held (pressed at 0.6 s), stick full forward from 0.8 s: after 1 s the
    # robot runs at the commanded 1.0 m/s (JoystickDriver ramps at 3 m/s^2).
    cruise = _between(frames, 1.8, T_EVENT)
    assert cruise and all(f.state == link.STATE_MANUAL for f in cruise)
    assert all(abs(f.v5_ref - 1.0) < 1e-3 for f in cruise), [f.v5_ref for f in cruise]
    assert all(abs(_v5(f) - 1.0) <= 0.1 for f in cruise), [round(_v5(f), 3) for f in cruise]
    period = frames[-1].period_us * 1e-6
    t_stop = T_EVENT + delay + POLL_S + period
    moving = _between(frames, 1.8, T_EVENT + delay - early)
    assert moving and all(f.pwm1 or f.pwm2 for f in moving), "stopped too early"
    after = [f for f in frames if _t(f) >= t_stop - 1e-6]
    assert after and all(f.state == link.STATE_IDLE and f.pwm1 == 0 and f.pwm2 == 0
                         for f in after), [(round(_t(f), 3), f.state, f.pwm1) for f in after]
    assert all(f.faults & fault for f in after)
    # Braking, not driving: no drive voltage on the simulated motors from then on.
    assert all(abs(r["v1_V"]) < 1e-9 and abs(r["v2_V"]) < 1e-9
               for r in trace if r["t_s"] >= t_stop)


def test_joystick_release_of_button1_stops_within_one_period(elf: Path) -> None:
    _drive_then(elf, _joy("freedom24-synthetic", "drive_release"), 0.0, F_DEADMAN)


def test_joystick_asleep_report_stops_within_one_period(elf: Path) -> None:
    _drive_then(elf, _joy("freedom24-synthetic", "drive_asleep"), 0.0, F_LOST)


def test_joystick_detach_stops_within_one_period(elf: Path) -> None:
    _drive_then(elf, _joy("freedom24-synthetic", "drive_hold",
                     ["--joystick-unplug", f"{T_EVENT:g}"]), 0.0, F_LOST)


def test_joystick_silence_stops_200ms_plus_one_period(elf: Path) -> None:
    # No report and no NAK (the device repeats its last packet, which the host discards).
    # The device accepted SET_IDLE(100 ms), so only reports prove the link: the last one
    # came up to one idle period (100 ms) before T_EVENT.
    _drive_then(elf, _joy("freedom24-synthetic", "drive_stale"), JOY_TIMEOUT_S, F_LOST,
                early=0.100 + POLL_S)


def test_joystick_hung_device_naking_stops(elf: Path) -> None:
    # Only NAKs from T_EVENT on: after SET_IDLE(100 ms) reports must keep coming, so a NAK
    # keeps the last report but not the link: lost 200 ms after the last report, which
    # came up to one idle period (100 ms) before T_EVENT.
    _drive_then(elf, _joy("freedom24-synthetic", "drive_nak"), JOY_TIMEOUT_S, F_LOST,
                early=0.100 + POLL_S)


def test_joystick_only_naking_without_an_idle_rate_stops_200ms_later(elf: Path) -> None:
    # SET_IDLE STALLed (so no idle rate), then only NAKs from T_EVENT on: a NAK never
    # proves the link, so the robot stops 200 ms after the last report. It used to take a
    # NAK for "nothing changed" here and drove on with the last stick and button 1 for as
    # long as the receiver hung. Until T_EVENT the device reports on every poll.
    _drive_then(elf, _joy("freedom24-synthetic", "drive_nak", ["--joystick-stall-set-idle"]),
                JOY_TIMEOUT_S, F_LOST, early=POLL_S)


def test_host_stop_is_not_undone_by_the_joystick(elf: Path) -> None:
    # Button 1 held and the stick forward throughout: after the host's Stop the robot
    # stays stopped (the joystick needs a fresh press), it does not drive on by itself.
    t_stop = 2.0
    sent = None
    frames: List[link.Telemetry] = []
    # --realtime: the test's own reaction to the frame at 2 s is wall-clock time, which
    # a simulator running ahead of the clock would stretch on a loaded machine.
    with simrobot.SimRobot(elf, [*_joy("freedom24-synthetic", "drive_hold"), "--realtime"],
                           duration=3.5, trace=True) as s:
        for f in s.frames():
            frames.append(f)
            if sent is None and _t(f) >= t_stop:
                s.send(link.stop_command())
                sent = f.step
        trace = s.trace()
    assert sent is not None
    before = _between(frames, 1.8, t_stop)
    assert before and all(f.state == link.STATE_MANUAL and (f.pwm1 or f.pwm2) for f in before)
    after = [f for f in frames if f.step > sent]
    first = next(f for f in after if f.state == link.STATE_IDLE)
    period = frames[-1].period_us * 1e-6
    assert (first.step - sent) * period <= 0.2, "the Stop took too long"  # host latency
    rest = [f for f in after if f.step >= first.step]
    assert len(rest) * period > 1.0
    assert all(f.state == link.STATE_IDLE and f.pwm1 == 0 and f.pwm2 == 0 and
               f.joy_buttons & 1 and f.joy_y > 50 for f in rest), \
        [(f.step, f.state, f.pwm1) for f in rest if f.state != link.STATE_IDLE][:5]
    assert all(abs(r["v1_V"]) < 1e-9 and abs(r["v2_V"]) < 1e-9
               for r in trace if r["t_s"] >= _t(first) + period)


F_SATURATED = 1 << 5   # dwt/link.h kFaultSaturated


def test_button6_runs_the_step_at_the_reports_rho(elf: Path) -> None:
    """Appendix B.1 runs the step at rho = 2.78, the largest that keeps its first torque
    under the wheel limit: from rest its error is the whole H^-1 y_d = 25 rad/s per wheel,
    so tau = rho (I11 + I12)(0) 25 = 2.78 x 0.041745 N m (eq. 108 at alpha = 0) against
    0.1165 N m. At the drive's rho = 10 it would ask for 0.417 N m, saturated."""
    frames, _ = _run(elf, _joy("freedom24-synthetic", "step_button6"), 1.3)
    run = [f for f in _between(frames, 0.8, 9.9) if f.state == link.STATE_TRAJECTORY]
    assert run and all(f.kind == 1 for f in run), [(f.state, f.kind) for f in frames[-5:]]
    first = run[0]
    want = 2.78 * 0.041745
    assert first.tau1 == pytest.approx(want, rel=0.01) and first.tau2 == pytest.approx(want, rel=0.01)
    assert first.faults & F_SATURATED == 0


def test_release_of_button1_stops(elf: Path) -> None:
    frames, _ = _run(elf, _joy("freedom24-synthetic", "release_button1"), 2.0)
    moving = _between(frames, 0.9, 1.58)
    assert moving and all(f.joy_buttons == 1 and f.joy_y > 50 and f.joy_x > 0 and
                          f.state == link.STATE_MANUAL for f in moving)
    after = _between(frames, 1.65, 9.9)
    assert after and all(f.joy_buttons == 0 and f.joy_y > 50 for f in after)  # stick still forward
    assert any(f.faults & F_DEADMAN for f in after)
    assert all(f.state == link.STATE_IDLE for f in _between(frames, 1.7, 9.9))


def test_unplug_and_replug_recover_without_reset(elf: Path) -> None:
    frames, summ = _run(elf, _joy("freedom24-synthetic", "forward_button1",
                                  ["--joystick-unplug", "1.0", "--joystick-replug", "1.5"]), 2.4)
    assert all(f.usb_state == USB_RUNNING for f in _between(frames, ENUM_BY_S, 0.98))
    gone = _between(frames, 1.05, 1.48)
    assert gone and all(f.usb_state == USB_DETACHED for f in gone)
    assert all(f.faults & F_LOST and f.joy_buttons == 0 and f.joy_y == 0 for f in gone)
    back = _between(frames, 1.5 + ENUM_BY_S, 9.9)
    assert back and all(f.usb_state == USB_RUNNING and f.faults & F_LOST == 0 for f in back)
    assert all(f.joy_buttons == 1 and 30 < f.joy_y < 100 for f in back)  # half forward
    steps = [f.step for f in frames]
    assert steps == sorted(steps), "the firmware rebooted"
    usb = summ["usb"]
    assert usb["plugs"] == 2 and usb["unplugs"] == 1 and usb["enumerations"] == 2, usb


@pytest.mark.parametrize("unplug_s", [0.1, 0.26, 0.295, 0.2995, 0.31])
def test_unplug_at_any_stage(elf: Path, unplug_s: float) -> None:
    # settle, bus reset, early and late enumeration, first polls
    frames, summ = _run(elf, _joy("saitek-x52", "forward_button1",
                                  ["--joystick-unplug", f"{unplug_s}",
                                   "--joystick-replug", "0.6"]), 1.4)
    late = _between(frames, 0.6 + ENUM_BY_S, 9.9)
    assert late and all(f.usb_state == USB_RUNNING and f.joy_buttons == 1 for f in late)
    assert all(f.faults & (F_USB | F_LOST) == 0 for f in late)
    steps = [f.step for f in frames]
    assert steps == sorted(steps), "the firmware rebooted"
    assert summ["usb"]["enumerated"]


def test_late_plug(elf: Path) -> None:
    frames, summ = _run(elf, _joy("saitek-x52", "forward_button1",
                                  ["--joystick-plug", "1.0"]), 2.0)
    assert all(f.usb_state == USB_DETACHED for f in _between(frames, 0.1, 0.98))
    assert all(f.usb_state == USB_RUNNING for f in _between(frames, 1.0 + ENUM_BY_S, 9.9))
    assert summ["usb"]["enumerated"]


def test_stall_on_set_idle_is_accepted(elf: Path) -> None:
    frames, summ = _run(elf, _joy("freedom24-synthetic", "forward_button1",
                                  ["--joystick-stall-set-idle"]), 1.4)
    usb = summ["usb"]
    assert usb["set_idle"] == "stall" and usb["enumerated"], usb
    late = _between(frames, 1.0, 9.9)
    assert late and all(f.usb_state == USB_RUNNING and f.faults & F_USB == 0 for f in late)
    assert all(f.joy_buttons == 1 for f in late)


@pytest.mark.parametrize("speed", ["full", "low"])
def test_nak_rate_half_still_works(elf: Path, speed: str) -> None:
    extra = ["--joystick-nak-rate", "0.5"] + (["--joystick-low-speed"] if speed == "low" else [])
    frames, summ = _run(elf, _joy("saitek-x52", "forward_button1", extra), 2.0)
    usb = summ["usb"]
    assert usb["enumerated"] and usb["device_naks"] > 10, usb
    # full forward in forward_button1 from 0.8 s; every other poll NAKed: allow 0.2 s
    late = _between(frames, 1.0, 1.78)
    assert late and all(f.usb_state == USB_RUNNING for f in late)
    assert all(f.faults & (F_LOST | F_USB) == 0 and f.joy_y == 127 for f in late)


def test_chipres_clears_pinctl_side(elf: Path) -> None:
    # usb-facts.md §3.1 conflict: the firmware rewrites PINCTL after CHIPRES, so it must
    # come up whichever side the chip takes.
    frames, summ = _run(elf, _joy("freedom24-synthetic", "forward_button1",
                                  ["--joystick-chipres-clears-pinctl"]), 1.4)
    assert summ["usb"]["enumerated"]
    late = _between(frames, 1.0, 9.9)  # not empty: all() of no frame would pass
    assert late and all(f.usb_state == USB_RUNNING for f in late)


def test_sleeping_receiver_is_a_lost_link(elf: Path) -> None:
    frames, _ = _run(elf, _joy("freedom24-synthetic", "sleep"), 2.8)
    awake = _between(frames, ENUM_BY_S, 1.18)
    assert awake and all(f.joy_buttons == 1 and f.faults & F_LOST == 0 for f in awake)
    asleep = _between(frames, 1.25, 2.18)
    assert asleep and all(f.faults & F_LOST and f.joy_buttons == 0 for f in asleep)
    assert all(f.usb_state == USB_RUNNING for f in asleep)  # still enumerated
    again = _between(frames, 2.25, 9.9)
    assert again and all(f.faults & F_LOST == 0 and f.joy_buttons == 1 for f in again)


def test_raw_script_lines(elf: Path) -> None:
    frames, _ = _run(elf, _joy("freedom24-synthetic", "raw_freedom"), 1.8)
    # Each window must hold frames: all() of none passes, as it did for a firmware that
    # hung on its first report (watchdog resets, no frame past 0.5 s).
    centred = _between(frames, ENUM_BY_S, 0.78)
    assert centred and all(f.joy_buttons == 1 and f.joy_y == 0 for f in centred)
    forward = _between(frames, 0.85, 1.38)
    assert forward and all(f.joy_y == 127 for f in forward)
    asleep = _between(frames, 1.45, 9.9)
    assert asleep and all(f.faults & F_LOST for f in asleep)


def test_not_a_joystick_is_refused(elf: Path) -> None:
    frames, summ = _run(elf, _joy("mouse-only"), 1.2)
    late = _between(frames, 0.8, 9.9)
    assert late and all(f.usb_state == USB_HID_REFUSED and f.faults & F_LAYOUT for f in late)
    assert summ["usb"]["int_polls"] == 0  # nothing polled from a refused device


def test_shield_without_device(elf: Path) -> None:
    frames, summ = _run(elf, [], 0.8)
    assert summ["usb"]["chip_present"] and not summ["usb"]["attached"]
    late = _between(frames, 0.1, 9.9)
    assert late and all(f.usb_state == USB_DETACHED and f.faults & (F_USB | F_LOST) == 0
                        for f in late)


def test_no_shield(elf: Path) -> None:
    frames, _ = _run(elf, ["--no-usb-chip"], 0.8)
    late = _between(frames, 0.1, 9.9)
    assert late and all(f.usb_state == USB_NO_CHIP and f.faults & F_USB for f in late)


def test_the_usb_task_never_holds_off_a_control_step(elf: Path) -> None:
    """Issue 4: no USB call may hold the CPU long enough to delay a control step. Timer1's
    compare interrupt preempts the task, so what could delay a step are its interrupts-off
    sections: the step's start latency (compare match to the step marker) with the USB
    enumerating and polling must stay within the issue's 200 us (3,200 cycles) of the
    latency with no USB chip, and no step may overrun. How long the task's calls take is
    a figure for `make bench` (usb_task_cycles_max), not a test."""
    _, alone = _run(elf, ["--no-usb-chip"], 1.4)
    frames, busy = _run(elf, _joy("freedom24-synthetic", "forward_button1"), 1.4)
    assert busy["usb"]["enumerated"] and busy["usb"]["reports_delivered"] > 0, busy["usb"]
    lat, base = busy["step_start_latency_cycles"], alone["step_start_latency_cycles"]
    assert lat["count"] == base["count"] > 20, (lat, base)
    assert lat["max"] - base["min"] <= 3200, (lat, base)
    assert frames[-1].overruns == 0 and busy["watchdog_resets"] == 0


def test_dwt_hil_runs_a_scripted_joystick_drive(elf: Path, tmp_path: Path) -> None:
    """Issue 4: `dwt hil` passes the joystick options through, so a joystick-driven run is
    scripted end to end. forward_button1: button 1 at 0.6 s, full forward from 0.8 s
    (v5 = +1.0 m/s, the stick's full scale), half from 1.8 s, centred at 2.4 s, released at
    2.8 s. The log shows the references the stick gave and the robot moving forward (+y
    from Fig. 22's pose), then stopped."""
    out = tmp_path / "j.csv"
    r = subprocess.run([sys.executable, "-m", "dwt", "hil", "--joystick-descriptor",
                        str(DATA / "freedom24-synthetic.hex"), "--joystick-script",
                        str(DATA / "forward_button1.txt"), "--out", str(out),
                        "--elf", str(elf),  # the ELF under test (DWT_HIL_ELF too)
                        "--simulator", str(simrobot.SIM)], capture_output=True, text=True,
                       cwd=simrobot.REPO, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("joystick forward_button1 hil 50 ms")
    run = read_run(out)
    manual = run["state"] == 2
    assert manual.any() and run["v5_ref_mps"][manual].max() == pytest.approx(1.0, abs=1e-6)
    assert run["y5_m"][-1] > 1.0                      # about 1 s at 1 m/s, then half speed
    assert run["state"][-1] == 0 and run["pwm1"][-1] == 0 and run["pwm2"][-1] == 0
