"""A stand-in for build/dwt-robot-sim in the `dwt hil` tests: same command line and `pty:`
line; answers Config/Start/Manual/Stop over the pty like the firmware's control loop would, with a
robot that follows its reference exactly. Runs 10x faster than real time (--speed). With
--record FILE it appends the name of each command it receives to FILE, one per line;
--restart-at S resets it (Idle, step from 0) at run time S (into a Start's or a Manual's
run: a host slow to start cannot miss it); --trip-at S --trip-faults
N stops a run at run time S with fault bits N latched until the next start, as the
firmware's feedback monitor does; --alpha-reading A: its alpha sensor reads angle A (status
ok) in every frame, until --alpha-lost-at S of run time (then its readings fail, for
good; run time, as --restart-at, so that a host slow to start cannot miss it);
without a reading a Chassis that reverses (v6 < 0) is refused as the firmware does
(BadReference, rx_rejects, kFaultBadFrame); other options (the
simulator's --joystick-* ...) are recorded as a line `args ...`."""
from __future__ import annotations

import argparse
import os
import signal
import struct
import sys
import time
import tty

import numpy as np

from dwt import link, model

stop = False


def on_term(*_: object) -> None:
    global stop
    stop = True


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--elf", required=True)
    ap.add_argument("--pty-link", required=True)
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--ignore-first-start", action="store_true")
    ap.add_argument("--lose-stops", type=int, default=0,
                    help="the first N Stop frames are lost (received and recorded, no effect)")
    ap.add_argument("--speed", type=float, default=10.0, help="simulated / wall time")
    ap.add_argument("--record", default=None, help="append received command names here")
    ap.add_argument("--restart-at", type=float, default=None,
                    help="run time of a reset: Idle, default period, step from 0")
    ap.add_argument("--trip-at", type=float, default=None, help="run time of a monitor trip")
    ap.add_argument("--trip-faults", type=int, default=1 << 13, help="the bits it latches")
    ap.add_argument("--alpha-reading", type=int, default=None,
                    help="the angle its alpha sensor reads (default: no sensor)")
    ap.add_argument("--alpha-lost-at", type=float, default=None,
                    help="run time from which its alpha sensor's readings fail")
    a, passed = ap.parse_known_args()   # the rest: simulator options it does not model
    signal.signal(signal.SIGTERM, on_term)
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    os.symlink(os.ttyname(slave), a.pty_link)
    print(f"pty: {os.ttyname(slave)}", flush=True)
    if a.record is not None and passed:
        with open(a.record, "a") as f:
            f.write("args " + " ".join(passed) + "\n")
    period_us, state, kind, mode, rho = 20000, 0, 0, 0, 0.0
    seq = step = 0
    t_run = 0.0
    pose = np.array(model.INITIAL_POSE)
    starts = 0
    latched = 0
    manual, manual_at = (0.0, 0.0), 0.0
    rx_rejects, last_status, bad_frame = 0, 0, False
    buf = bytearray()
    sim_t = 0.0
    alpha_lost = False
    next_at = time.monotonic()
    while not stop and sim_t < a.duration:
        alpha_lost = alpha_lost or (a.alpha_lost_at is not None and state in (1, 2) and
                                    t_run >= a.alpha_lost_at)
        alpha_status = 0 if a.alpha_reading is None else 2 if alpha_lost else 1
        try:
            buf += os.read(master, 4096)
        except (BlockingIOError, OSError):
            pass
        while b"\x00" in buf:
            i = buf.index(b"\x00")
            chunk, buf = bytes(buf[:i]), buf[i + 1:]
            try:
                p = link.decode_frame(chunk)
            except link.FrameError:
                continue
            if a.record is not None:
                name = {link.TYPE_CONFIG: "config", link.TYPE_START: "start",
                        link.TYPE_STOP: "stop", link.TYPE_MANUAL: "manual",
                        link.TYPE_CHASSIS: "chassis"}.get(p[0],
                                                                             f"type{p[0]}")
                if p[0] in (link.TYPE_MANUAL, link.TYPE_CHASSIS):
                    name += " %.3f %.3f" % struct.unpack("<BBfff", p)[3:]
                with open(a.record, "a") as f:
                    f.write(name + "\n")
            if p[0] == link.TYPE_CONFIG and state == 0:
                period_us = struct.unpack("<BH", p)[1] * 1000
            elif p[0] == link.TYPE_START:
                starts += 1
                if a.ignore_first_start and starts == 1:
                    continue
                _, kind, mode, rho = struct.unpack("<BBBf", p)
                state, t_run, latched = 1, 0.0, 0
                pose = np.array(model.INITIAL_POSE)
            elif p[0] in (link.TYPE_MANUAL, link.TYPE_CHASSIS):  # the chassis' taken as y_d
                _, mode, rho, v5, w5 = struct.unpack("<BBfff", p)
                if p[0] == link.TYPE_CHASSIS and v5 < 0 and alpha_status != 1:
                    rx_rejects, last_status = (rx_rejects + 1) & 0xFF, 10   # BadReference
                    bad_frame = True
                    continue
                if state != 2:
                    t_run = 0.0
                state, kind, manual, manual_at = 2, 0, (v5, w5), sim_t
            elif p[0] == link.TYPE_STOP:
                if a.lose_stops > 0:
                    a.lose_stops -= 1
                    continue
                state = 0
        if a.restart_at is not None and state in (1, 2) and t_run >= a.restart_at:
            a.restart_at = None
            period_us, state, step, seq = 20000, 0, 0, 0
        dt = period_us / 1e6
        faults = latched | (link.FAULT_BAD_FRAME if bad_frame else 0)
        bad_frame = False
        if state in (1, 2) and a.trip_at is not None and t_run >= a.trip_at:
            state, latched = 0, a.trip_faults
            faults |= latched
        if state == 2 and sim_t - manual_at > 0.2:   # the firmware's Manual time-out
            state, faults = 0, 1                      # kFaultCommandTimeout
        ref = model.trajectory_reference(kind, [t_run])[0] if state == 1 else np.zeros(4)
        if state == 2:
            ref[:2] = manual
        xd = model.output_matrix_inverse() @ ref[:2]
        tel = link.Telemetry(
            type=1, version=link.SCHEMA_VERSION, seq=seq & 0xFFFF, step=step, period_us=period_us, state=state,
            mode=mode, kind=kind, rx_rejects=rx_rejects, faults=faults, overruns=0, step_cycles=20000,
            t=t_run, count1=0, count2=0, v5_ref=ref[0], w5_ref=ref[1], thd1_ref=xd[0],
            thd2_ref=xd[1], thd1=xd[0], thd2=xd[1], x5_ref=pose[0], y5_ref=pose[1],
            x5=pose[0], y5=pose[1], th5=pose[2], alpha=0.0, tau1=0.001 * ref[2],
            tau2=0.001 * ref[2], i1_mA=0, i2_mA=0, vtau1_mV=0, vtau2_mV=0, vemf1_mV=0,
            vemf2_mV=0, vf1_mV=0, vf2_mV=0, pwm1=0, pwm2=0, joy_buttons=0, joy_x=0, joy_y=0,
            usb_state=0, status_page=last_status,
            alpha_sensor=(alpha_status << 14) | (a.alpha_reading if alpha_status == 1 else 0))
        try:
            os.write(master, link.encode_frame(tel.pack()))
        except OSError:
            pass
        if state in (1, 2):
            pose = model.integrate_carrier(pose, ref[:2], dt)
            t_run += dt
            if state == 1 and t_run > model.trajectory_duration(kind):
                state = 0
        seq += 1
        step += 1
        sim_t += dt
        # Paced by deadlines, not by a sleep after each frame's work: the frame rate stays
        # the nominal one on a loaded machine (dwt check judges it); after a stall of over
        # 0.1 s it starts again rather than send a burst.
        next_at += dt / a.speed
        delay = next_at - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -0.1:
            next_at = time.monotonic()
    print('{"fake": true}', flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
