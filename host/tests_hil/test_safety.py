"""The robot stops when it should: manual reference not refreshed (> 200 ms), a flood of
bad frames on the serial link, a watchdog reset. Each run drives the robot in Manual mode
with a refresh on every telemetry frame (so the refresh rate is in simulated time whatever
the simulator's speed), then takes the refreshes away.

"Stops within one period" is checked on the telemetry (PWM 0 and the fault bit) and on the
simulated motor terminals (--trace-csv, 1 kHz): the drive voltage is 0 from then on."""
from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import pytest

from dwt import link

import simrobot

V5 = 0.3            # m/s, Manual reference
RHO = 10.0
T_DRIVE = 1.0       # s of telemetry time before the manual run starts
T_CUT = 3.0         # s (simulated): refreshes stop / the fault is injected
TIMEOUT_S = 0.200   # docs/design.md
V5_LAST = 0.31      # m/s, the last refresh: telemetry's v5_ref shows the step applying it


def _manual(v5: float = V5) -> bytes:
    return link.manual_command(0, RHO, v5, 0.0)


def _drive_then_cut(s: simrobot.SimRobot, t_cut: float = T_CUT, last_v5: float = V5):
    """Refresh Manual on each frame until the frame time reaches t_cut (or the firmware
    rebooted: its step counter went back); then only keep reading. The last refresh sent
    asks for last_v5, so that telemetry (v5_ref) shows the step that applied it.
    Returns (frames, last_refresh_step)."""
    last_refresh = None
    cut = False
    frames: List[link.Telemetry] = []
    for t in s.frames():
        if frames and t.step < frames[-1].step:
            cut = True
        frames.append(t)
        period = t.period_us * 1e-6
        tf = t.step * period
        if tf >= t_cut:
            cut = True
        if not cut and tf >= T_DRIVE:
            s.send(_manual(last_v5 if tf + period >= t_cut else V5))
            last_refresh = t.step
    return frames, last_refresh


def _moving(frames: List[link.Telemetry]) -> bool:
    return any(f.state == link.STATE_MANUAL and (f.pwm1 or f.pwm2) and
               abs(f.thd1) + abs(f.thd2) > 1.0 for f in frames)


def _first_stopped(frames: List[link.Telemetry], after_step: int) -> Optional[link.Telemetry]:
    for f in frames:
        if f.step > after_step and f.pwm1 == 0 and f.pwm2 == 0:
            return f
    return None


def _volts_zero_after(trace, t0: float) -> bool:
    return all(abs(r["v1_V"]) < 1e-9 and abs(r["v2_V"]) < 1e-9 for r in trace if r["t_s"] >= t0)


def test_manual_timeout_stops_within_one_period(elf: Path) -> None:
    with simrobot.SimRobot(elf, duration=4.5, trace=True) as s:
        frames, last = _drive_then_cut(s, last_v5=V5_LAST)
        summ = s.summary()
        trace = s.trace()
    assert last is not None and _moving(frames), "the robot never drove in Manual mode"
    period = frames[-1].period_us * 1e-6
    stop = _first_stopped(frames, last)
    assert stop is not None, "the robot never stopped"
    # The last refresh arrived after step applied - 1 and by step `applied`, which applied
    # it: the 200 ms from its arrival end after step applied - 1 + 200 ms / period and
    # before step applied + 200 ms / period, the first step after them stops. However
    # late the host answered (in simulated time), the count runs from the arrival.
    applied = next(f.step for f in frames if abs(f.v5_ref - V5_LAST) < 1e-6)
    n = round(TIMEOUT_S / period)
    assert all(f.state == link.STATE_MANUAL for f in frames
               if applied <= f.step < applied + n), "stopped before the 200 ms"
    assert stop.step == applied + n, (stop.step, applied)
    assert any(f.faults & link_fault("command-timeout") for f in frames if f.step >= stop.step)
    assert all(f.pwm1 == 0 and f.pwm2 == 0 for f in frames if f.step >= stop.step)
    # On the simulated motors: no drive voltage from one period after that frame on. The
    # frame's time is step x period after boot; boot takes well under 0.1 s.
    assert _volts_zero_after(trace, (stop.step + 1) * period + 0.1)
    assert summ["watchdog_resets"] == 0


def link_fault(name: str) -> int:
    return next(bit for bit, n in link.FAULTS.items() if n == name)


def test_bad_frame_flood_stops_and_moves_nothing(elf: Path) -> None:
    # 0.6 s of random bytes at the line rate, starting 0.1 s after the refreshes stop: the
    # bytes from the host queue behind the flood on the simulated line, so a refresh sent
    # after its start would arrive half a second late (a good frame, which may drive).
    t_flood = T_CUT + 0.1
    with simrobot.SimRobot(elf, ["--serial-garbage-at", f"{t_flood:g}",
                                 "--serial-garbage-bytes", "25000"],
                           duration=5.0, trace=True) as s:
        frames, last = _drive_then_cut(s, last_v5=V5_LAST)
        summ = s.summary()
    assert last is not None and _moving(frames)
    period = frames[-1].period_us * 1e-6
    applied = next(f.step for f in frames if abs(f.v5_ref - V5_LAST) < 1e-6)
    assert applied * period < t_flood, "the host's last refresh came after the flood began"
    stop = _first_stopped(frames, last)
    assert stop is not None
    # The flood neither keeps the manual reference alive nor delays its timeout...
    assert stop.step == applied + round(TIMEOUT_S / period), (stop.step, applied)
    after = [f for f in frames if f.step >= stop.step]
    # ...and none of it moves a motor.
    assert all(f.pwm1 == 0 and f.pwm2 == 0 for f in after), "a bad frame moved the robot"
    assert any(f.faults & link_fault("bad-frame") for f in after)
    assert frames[-1].rx_rejects != frames[0].rx_rejects
    assert summ["serial"]["injected"] == 25000
    assert summ["watchdog_resets"] == 0, "the flood starved the control step"


def test_truncated_frame_refused(elf: Path) -> None:
    with simrobot.SimRobot(elf, ["--serial-truncated-at", "1.0"], duration=2.0) as s:
        frames = list(s.frames())
        s.summary()
    assert frames
    assert all(f.pwm1 == 0 and f.pwm2 == 0 and f.state == link.STATE_IDLE for f in frames)
    assert any(f.faults & link_fault("bad-frame") for f in frames)
    assert frames[-1].rx_rejects >= 1


WDT_TIMEOUTS_US = (32000, 64000)  # WDTO_30MS/60MS: 4K/8K cycles at 128 kHz (Table 10-3)
WDT_GUARD = 0.9           # the design's guard band (see test_watchdog_is_fed_...)
WDT_SPREAD_US = 6000      # the design's bound on a feed's lateness over one period


def wdt_timeout_us(period_us: int) -> int:
    """The time-out firmware/watchdog.cpp documents for a period: the shorter of 32 and
    64 ms of which 90 % covers one period plus the spread (not 16 ms: see there)."""
    return next(t for t in WDT_TIMEOUTS_US if period_us + WDT_SPREAD_US <= WDT_GUARD * t)


def _configured(s: simrobot.SimRobot, t: link.Telemetry, period_ms: int) -> bool:
    """Sends Config until a frame shows the period (one sent before the boot is lost)."""
    if t.period_us == period_ms * 1000:
        return True
    s.send(link.config_command(period_ms))
    return False


@pytest.mark.parametrize("period_ms", [50, 5])
def test_watchdog_reset_stops_within_one_period(elf: Path, period_ms: int) -> None:
    # The CPU is parked in a loop with interrupts off at T_CUT (--hang-at): only the
    # firmware's own watchdog gets it out. Until then the PWM registers hold their value,
    # as on the chip; from the reset on, the drive must be off.
    frames: List[link.Telemetry] = []
    with simrobot.SimRobot(elf, ["--hang-at", f"{T_CUT:g}"], duration=4.5, trace=True) as s:
        booted = False
        for t in s.frames():
            booted = booted or (bool(frames) and t.step < frames[-1].step)
            frames.append(t)
            if not booted and _configured(s, t, period_ms) and t.step * period_ms >= 200:
                s.send(_manual())  # on every frame until the reset
        summ = s.summary()
        trace = s.trace()
    assert _moving([f for f in frames if f.period_us == period_ms * 1000])
    assert summ["watchdog_resets"] == 1, summ["reset_times"]
    t_reset = summ["reset_times"][0]
    # Interrupts off for good: the first time-out's WDT_vect cannot run, the second one
    # resets (interrupt-and-system-reset mode, datasheet §10.9.2), so the reset comes at
    # most two time-outs after the last WDR, which was before the hang: 2 x 64 ms at
    # 50 ms, 2 x 32 ms at 5 ms (128 ms at every period before the time-out followed it).
    wdt_reset_max = 2 * wdt_timeout_us(period_ms * 1000) * 1e-6
    assert T_CUT < t_reset <= T_CUT + wdt_reset_max, \
        f"the watchdog took {(t_reset - T_CUT) * 1e3:.1f} ms " \
        f"(at most {wdt_reset_max * 1e3:.0f} ms expected)"
    assert _volts_zero_after(trace, t_reset + period_ms * 1e-3)
    # After the reboot: motors off and the first frames say why.
    rebooted = [f for f in frames if f.faults & link_fault("watchdog-reset")]
    assert rebooted, "no telemetry frame reported the watchdog reset"
    assert rebooted[0].pwm1 == 0 and rebooted[0].pwm2 == 0


HANG_AT = 2.0       # s (simulated): the control step hangs (--hang-in-step-at)
STALL_S = 0.020     # s: or is held up that long, 4 periods at 5 ms (--hang-in-step-for)
OVERRUN = 1 << 3    # kFaultOverrun


@pytest.mark.parametrize("held", ["for good", "for 20 ms"])
def test_a_hung_step_stops_the_motors_within_two_periods(elf: Path, held: str) -> None:
    """The control step stuck with interrupts on (parked from the step's own code): every
    ISR runs on, and the Timer1 ISR finds the step two ticks over. At 5 ms the motors must
    be off two periods after the hang, not at the watchdog's time-out (32 ms, 6 periods;
    the reset then comes as before). A step that ends after all must not drive with its
    duty from counts two periods old: the next step stops the run and says overrun until
    a Start, and the host's Manual is refused until a Stop, as after a time-out."""
    period = 5e-3
    args = ["--hang-in-step-at", f"{HANG_AT:g}"]
    if held != "for good":
        args += ["--hang-in-step-for", f"{STALL_S:g}"]
    frames: List[link.Telemetry] = []
    configured = False
    with simrobot.SimRobot(elf, args, duration=HANG_AT + 0.5, trace=True) as s:
        for t in s.frames():
            frames.append(t)
            configured = configured or t.period_us * 1e-6 == period
            if not configured:  # until a frame shows it: one sent before the boot is lost
                s.send(link.config_command(round(period * 1e3)))
            elif t.period_us * 1e-6 == period and t.step * period >= T_DRIVE:
                s.send(_manual())  # on every frame, before the hang and after it
        summ = s.summary()
        trace = s.trace()
    hang = next(f["t"] for f in summ["faults_injected"] if f["kind"] == "hang_in_step")
    driven = [f for f in frames if f.period_us * 1e-6 == period]
    assert _moving(driven)
    assert any(abs(r["v1_V"]) > 0.1 for r in trace if hang - 0.01 <= r["t_s"] < hang)
    # The hung step began at the tick before `hang`: the second tick after it stops the
    # motors; the trace is sampled at 1 kHz.
    assert _volts_zero_after(trace, hang + 2 * period + 1e-3), "the motors ran on"
    if held == "for good":
        assert summ["watchdog_resets"] == 1
        return
    assert summ["watchdog_resets"] == 0
    first = next(i for i, f in enumerate(driven) if f.faults & OVERRUN)
    assert all(f.overruns == 0 for f in driven[:first]), "overruns before the hang"
    # The ticks that came while the step was held were skipped, each counted.
    assert abs(driven[first].overruns - STALL_S / period) <= 1, driven[first].overruns
    after = driven[first:]
    assert len(after) > 50
    assert all(f.state == link.STATE_IDLE and f.pwm1 == 0 and f.pwm2 == 0 for f in after)
    assert all(f.faults & OVERRUN for f in after), "the overrun was not kept until a Start"
    assert any(f.last_status == NOT_ARMED for f in after), "Manual was not refused"


@pytest.mark.parametrize("period_ms", [50, 20, 5])
def test_watchdog_is_fed_well_inside_its_time_out(elf: Path, period_ms: int) -> None:
    """The longest interval between two WDRs, with the USB stack polling a joystick that
    holds button 1 and starts the parking input (the longest control steps): one period
    plus the spread of the step's duration and of loop()'s latency. The datasheet gives
    the watchdog's time-outs as typical only (its oscillator is voltage dependent), so the
    firmware must feed inside 90 % of the typical time-out it set for the period; simavr's
    oscillator is exact and would never show a real chip's early time-out."""
    data = Path(__file__).resolve().parents[2] / "test" / "data" / "joystick"
    args = ["--joystick-descriptor", str(data / "freedom24-synthetic.hex"),
            "--joystick-script", str(data / "park_button10.txt")]
    with simrobot.SimRobot(elf, args, duration=6.5) as s:
        frames = [t for t in s.frames() if _configured(s, t, period_ms)]
        summ = s.summary()
    parking = [f for f in frames if f.state == link.STATE_TRAJECTORY and f.kind == 5]
    assert len(parking) * period_ms * 1e-3 >= 4.0, "the joystick did not run the parking input"
    assert summ["watchdog_resets"] == 0
    assert summ["watchdog_timeout_us"] == wdt_timeout_us(period_ms * 1000)
    # Every interval, the one at 50 ms before the Config included, against its time-out.
    assert summ["watchdog_feed_max_ratio"] <= WDT_GUARD, summ["watchdog_feed_max_ratio"]
    assert 50000 <= summ["watchdog_feed_max_us"] <= WDT_GUARD * 64000
    assert 0 < summ["watchdog_feed_late_max_us"] <= WDT_SPREAD_US


def test_watchdog_follows_the_period_from_step_to_step(elf: Path) -> None:
    """A new period's time-out is set at the first feed after the step that applied it:
    from 5 ms to 50 ms the first 50 ms interval must already have 64 ms (32 ms would reset
    the chip), from 50 to 5 ms the 64 ms must not stay on."""
    periods = [5, 50, 20, 5, 50]
    seen: List[int] = []
    with simrobot.SimRobot(elf, duration=1.0 + 0.5 * len(periods)) as s:
        elapsed = 0.0  # s, summed over the frames (one per step)
        for t in s.frames():
            elapsed += t.period_us * 1e-6
            k = min(int(elapsed / 0.5), len(periods) - 1)
            if not seen or seen[-1] != t.period_us // 1000:
                seen.append(t.period_us // 1000)
            _configured(s, t, periods[k])
        summ = s.summary()
    assert seen[:len(periods) + 1] == [50] + periods, seen
    assert summ["watchdog_resets"] == 0, summ["reset_times"]
    assert summ["watchdog_feed_max_ratio"] <= WDT_GUARD, summ["watchdog_feed_max_ratio"]
    assert summ["watchdog_timeout_us"] == 64000


def test_bytes_lost_to_the_full_receive_ring_are_flagged(elf: Path) -> None:
    # 3,000 0x00 bytes (60 ms of line at 500 kbaud, more than a 50 ms period) while a
    # trajectory runs: the control step holds loop() off for milliseconds, over 64 bytes
    # arrive meanwhile, and the 64-byte ring drops some. Zeros are no frames (nothing is
    # refused), so only the lost-byte flag can show it; a Stop in such a burst would be
    # lost without it (the host resends its Stop until it sees Idle).
    import os
    sent_at: Optional[int] = None
    rejects = 0
    frames: List[link.Telemetry] = []
    with simrobot.SimRobot(elf, duration=3.0) as s:
        for t in s.frames():
            frames.append(t)
            if len(frames) == 2:
                s.send(link.start_command(2, 0, 10.0))  # straight (B.2), paper law
            if sent_at is None and t.state == link.STATE_TRAJECTORY and t.step > 5:
                rejects = t.rx_rejects
                data = b"\x00" * 3000
                while data:  # the pty takes what fits
                    try:
                        data = data[os.write(s.fd, data):]
                    except BlockingIOError:
                        pass
                sent_at = t.step
    assert sent_at is not None, "the trajectory never ran"
    after = [f for f in frames if f.step > sent_at]
    assert any(f.faults & link_fault("bad-frame") for f in after), "the loss was not flagged"
    assert all(f.rx_rejects == rejects for f in after)  # no frame was refused for it


NOT_ARMED = 11  # dwt::Status::NotArmed, in Telemetry.status_page (its low nibble) (the last refused command)


@pytest.mark.parametrize("cause", ["command-timeout", "watchdog-reset", "power-on"])
def test_motion_after_a_loss_of_control_needs_a_stop_first(elf: Path, cause: str) -> None:
    # After the robot stopped because the host fell silent (command time-out) or rebooted
    # on its watchdog, a host that just carries on sending Manual must not set it going
    # again: Manual is refused (NotArmed) until a Stop; after the Stop it is accepted.
    # From power-on too: on a stock Uno, Optiboot clears MCUSR, so the firmware cannot
    # tell a watchdog, brown-out or external reset from a power-on.
    args = ["--hang-at", f"{T_CUT:g}"] if cause == "watchdog-reset" else []
    phase, frames = ("refused" if cause == "power-on" else "driving"), []
    stop_step = None
    with simrobot.SimRobot(elf, args, duration=T_CUT + 2.0, arm=cause != "power-on") as s:
        for t in s.frames():
            rebooted = bool(frames) and t.step < frames[-1].step
            frames.append(t)
            tf = t.step * t.period_us * 1e-6
            if phase == "driving":
                if tf >= T_DRIVE and tf < T_CUT:
                    s.send(_manual())
                elif rebooted or (cause == "command-timeout" and tf >= T_CUT + 0.3):
                    phase = "refused"
            elif phase == "refused":
                s.send(_manual())  # a host that did not notice
                if t.last_status == NOT_ARMED and len([f for f in frames[-5:]
                                                    if f.state == link.STATE_IDLE]) == 5:
                    s.send(link.stop_command())
                    stop_step, phase = t.step, "rearmed"
            else:
                s.send(_manual())
        summ = s.summary()
    if cause != "power-on":
        assert _moving([f for f in frames if f.step * 0.05 < T_CUT])
    assert stop_step is not None, "Manual was never refused as NotArmed"
    refused = [f for f in frames if f.last_status == NOT_ARMED and f.step <= stop_step]
    assert refused and all(f.state == link.STATE_IDLE and f.pwm1 == 0 for f in refused)
    after = [f for f in frames if f.step > stop_step + 3]
    assert after and any(f.state == link.STATE_MANUAL for f in after), "the Stop did not re-arm"
    assert summ["watchdog_resets"] == (1 if cause == "watchdog-reset" else 0)
