"""The `dwt` console script. Exit codes: 0 ok, 1 runtime error, 2 usage error."""
from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence, Tuple

EXIT_OK, EXIT_ERROR, EXIT_USAGE = 0, 1, 2

TRAJECTORY_NAMES = ("step", "straight", "rotation", "circle", "parking")
CONTROLLER_NAMES = ("paper", "feedforward", "computed-torque")
TORQUE_MAP_NAMES = ("report", "virtual-work")  # model.TORQUE_MAPS, without the binding

DESCRIPTION = """\
Host tools for the DWT mobile robot (report TR-CIM-10-25).

subcommands:
  sim    simulate a reference input as in report §3.6 (continuous robot, RK4, discrete or
         continuous controller) and write a CSV (docs/design.md) and optionally a figure
  plot   draw an Appendix-B-style figure of any run CSV (simulated or logged)
  log    log the robot's telemetry from a serial port into a CSV
  run    run a reference input on the robot over its serial port, log it and summarize
         it like `sim`
  hil    the same on the simulated robot (build/dwt-robot-sim running the firmware ELF)
  drive  drive the robot from the keyboard, a script of (v5, w5) set-points or a path of
         waypoints, and log it
  check  bring-up check of a robot: link, firmware status, motors, encoders, current sense
  info   print the model parameters and where the native binding is
  fit    fit each motor's R, K_emf (= K_tau) and friction from firmware logs
  friction  show or set the friction compensation the robot applies (kept in its EEPROM)
  alpha  show, zero or switch off the alpha sensor on the carrier-chassis joint (kept in
         its EEPROM); with it, `drive --chassis` may reverse

exit codes: 0 ok, 1 runtime error (e.g. missing port, lost port, binding not built),
2 usage error (bad arguments), 130 interrupted (Ctrl-C, SIGTERM) in every command that
talks to a robot but log (which then ends as at --duration)."""


class UsageError(Exception):
    """Arguments that parse but do not make sense together (exit 2)."""


def _number(kind: type, s: str) -> float:
    """s as a finite `kind`, or the argparse error for it."""
    try:
        v = kind(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {s!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite: {s!r}")
    return v


def _positive(kind: type) -> Callable[[str], float]:
    def conv(s: str) -> float:
        v = _number(kind, s)
        if not v > 0:
            raise argparse.ArgumentTypeError(f"must be finite and > 0: {s!r}")
        return v
    return conv


def _finite(s: str) -> float:
    return _number(float, s)


def _shown(x: float) -> str:
    """A bound as a user would write it: 4000000, not 4e+06; inf as inf."""
    return str(int(x)) if math.isfinite(x) and float(x).is_integer() else f"{x:g}"


def _within(lo: float, hi: float, kind: type = float,
            hi_open: bool = False) -> Callable[[str], float]:
    """A converter to `kind` in [lo, hi] (or [lo, hi) with hi_open)."""
    def conv(s: str) -> float:
        if kind is int:
            try:
                v: float = int(s)
            except ValueError:
                raise argparse.ArgumentTypeError(f"not an integer: {s!r}") from None
        else:
            v = _number(kind, s)
        if not (lo <= v < hi if hi_open else lo <= v <= hi):
            raise argparse.ArgumentTypeError(
                f"must be in [{_shown(lo)}, {_shown(hi)}{')' if hi_open else ']'}: {s!r}")
        return v
    return conv


_baud = _within(50, 4_000_000, int)  # every command with a --port
# The longest run the simulator takes, for its time options (hil.SIM_MAX_S; not imported
# here: the parser is built before any command module is).
_sim_time = _within(0, 1e9)


def _add_controller_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", choices=CONTROLLER_NAMES, default="paper",
                   help="paper: tau = rho I (H^-1 y_d - x) (eq. 132); feedforward: "
                        "I H^-1 y_d' (§4 open loop); computed-torque: feed-forward + "
                        "feedback + C x (default: paper)")


def _add_run_options(p: argparse.ArgumentParser, trajectory_required: bool = True) -> None:
    p.add_argument("--trajectory", required=trajectory_required, choices=TRAJECTORY_NAMES,
                   help="reference input of Appendix B" +
                        ("" if trajectory_required else " (optional with --joystick-script)"))
    p.add_argument("--rho", type=_positive(float), default=None,
                   help="closed-loop pole -rho [1/s] (default 2.78 for step, 10 otherwise)")
    _add_controller_option(p)
    p.add_argument("--out", required=True, type=Path, help="output CSV")
    p.add_argument("--plot", type=Path, default=None, help="also write a figure (PNG)")


def _add_port_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyACM0")


def _add_baud_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--baud", type=_baud, default=500000,
                   help="baud rate, 50..4000000 (default 500000, the firmware's rate)")


def _add_period_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--period-ms", type=int, default=50,
                   help="control period [ms], 5..50 (default 50)")


def _add_robot_run_options(p: argparse.ArgumentParser) -> None:
    """What a run of the firmware takes beyond _add_run_options (`dwt run`, `dwt hil`)."""
    _add_period_option(p)
    p.add_argument("--timeout", type=_positive(float), default=None,
                   help="wall-clock limit [s] (default: 3 x trajectory duration + 30)")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="dwt", description=DESCRIPTION,
                                 usage="%(prog)s [-h] [--version] COMMAND ...",
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="store_true", help="print the version and exit")
    # The description lists the subcommands (each with more than its one-line help): not
    # argparse as well.
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", help=argparse.SUPPRESS, prog="dwt")

    p = sub.add_parser(
        "sim",
        description="Simulate the continuous robot (full dynamics by default, RK4 with the "
                    "library's plant_step at --dt-ms) under the library's torque law, "
                    "discrete at --period-ms with a zero-order hold or --continuous; "
                    "wheel-rate and torque saturations as in the library. Initial pose "
                    "Fig. 22. Writes the CSV of docs/design.md and prints one summary line: "
                    "peak |tau1|, |tau2| and the RMS and max planet-carrier path error. "
                    "With --loop firmware, the firmware's own control loop instead (what "
                    "`dwt hil` runs in simavr, here natively and deterministic), with DC "
                    "motors, rotor friction and its compensation.")
    _add_run_options(p)
    p.add_argument("--dynamics", choices=("full", "linearized"), default="full",
                   help="plant model: full (eq. 105) or linearized (C = 0, §3.2)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--period-ms", type=_positive(float), default=50.0,
                   help="control period [ms] (default 50, as on the robot)")
    g.add_argument("--continuous", action="store_true",
                   help="evaluate the controller at every integration step")
    p.add_argument("--duration", type=_positive(float), default=None,
                   help="simulated time [s] (default: trajectory duration + 1 s)")
    p.add_argument("--dt-ms", type=_positive(float), default=1.0,
                   help="integration step [ms], at most 1 (default 1)")
    p.add_argument("--sample-ms", type=_positive(float), default=10.0,
                   help="CSV row interval [ms] (default 10)")
    m = p.add_argument_group(
        "plant mismatch (report §5: the controller, tuned for params.h, on another robot)")
    m.add_argument("--plant-inertia-scale", type=_positive(float), default=1.0, metavar="S",
                   help="the simulated robot's I(alpha) and C are S times the report's, "
                   "e.g. with a payload (0.25..4, default 1)")
    m.add_argument("--plant-wheel-radius", type=_positive(float), default=None, metavar="M",
                   help="the simulated robot's wheel radius [m], within 25 %% of the "
                   "controller's (params.h: 0.040 m, the default)")
    m.add_argument("--plant-torque-map", choices=TORQUE_MAP_NAMES, default="report",
                   help="how the simulated robot's motors turn its wheels (--loop firmware): "
                   "report, eqs. 91-92, as the controller assumes (default); virtual-work, "
                   "M(alpha)^T, which keeps the energy balance in turns (docs/design.md)")
    m.add_argument("--joint-viscous", type=_within(0, 100), default=0.0, metavar="B",
                   help="viscous friction b [N m s/rad] at the joint between the planet-"
                   "carrier and the chassis (report §5's first friction source), on alpha "
                   "(default 0)")
    m.add_argument("--joint-coulomb", type=_within(0, 100), default=0.0, metavar="C",
                   help="Coulomb friction c [N m] at that joint: c tanh(alpha_dot / 0.01 "
                   "rad/s) (default 0)")
    m.add_argument("--front-axle-viscous", type=_within(0, 100), default=0.0, metavar="B",
                   help="viscous friction b [N m s/rad] at each front wheel's axle in the "
                   "planet-carrier (report §5), on the wheel's rate (default 0)")
    m.add_argument("--front-axle-coulomb", type=_within(0, 100), default=0.0, metavar="C",
                   help="Coulomb friction c [N m] there: c tanh(thd / 0.05 rad/s) (default 0)")
    m.add_argument("--rear-axle-viscous", type=_within(0, 100), default=0.0, metavar="B",
                   help="viscous friction b [N m s/rad] at each rear wheel's axle in the "
                   "chassis (report §5), on the rear wheel's rate (default 0)")
    m.add_argument("--rear-axle-coulomb", type=_within(0, 100), default=0.0, metavar="C",
                   help="Coulomb friction c [N m] there: c tanh(rate / 0.05 rad/s) (default 0)")
    # sim.REAR_TRACK_RANGE, REAR_WHEEL_RADIUS_RANGE (sim.py is imported only when it runs)
    m.add_argument("--rear-track", type=_within(0.1, 0.4), default=0.200,
                   metavar="M", help="the rear wheels' track l6 [m] for the rear axles' "
                   "friction; not in the report: assumed = l5, 0.200 m (0.1..0.4)")
    m.add_argument("--rear-wheel-radius", type=_within(0.02, 0.08),
                   default=0.040, metavar="M", help="the rear wheels' radius r6 [m] for the "
                   "rear axles' friction; not in the report: assumed = r, 0.040 m (0.02..0.08)")
    f = p.add_argument_group(
        "the firmware's loop (lib ControlLoop, as the Uno runs it) instead of the torque law")
    f.add_argument("--loop", choices=("torque", "firmware"), default="torque",
                   help="torque: the torque law on the robot, the report's §3.6 study (the "
                   "default); firmware: the firmware's control loop, from encoder counts to "
                   "the voltage law and the duty, driving the robot through its DC motors")
    f.add_argument("--motor-coulomb", type=_within(0, 100), default=0.0, metavar="C",
                   help="Coulomb friction c [N m] at each rotor: c tanh(phid / 1 rad/s), as "
                   "the simulated robot's (firmware loop; default 0)")
    f.add_argument("--motor-viscous", type=_within(0, 100), default=0.0, metavar="B",
                   help="viscous friction b [N m s/rad] at each rotor (firmware loop; "
                   "default 0)")
    f.add_argument("--compensate-friction", type=_finite, nargs=2, default=None,
                   metavar=("C", "B"),
                   help="the friction compensation the loop is told for both motors, as "
                   "`dwt friction` sets the robot's (firmware loop; default none)")
    f.add_argument("--compensate-joint", type=_finite, nargs=2, default=None,
                   metavar=("C", "B"),
                   help="the compensation of the joint's friction the loop is told, as `dwt "
                   "friction --joint` sets the robot's (firmware loop; default none)")
    f.add_argument("--alpha-sensor", action="store_true",
                   help="give the loop the alpha sensor's reading of the true alpha at every "
                   "control step (16384 counts a turn), as the robot's once `dwt alpha` has "
                   "set it up, instead of dead-reckoning alpha (firmware loop)")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="also print rows, simulated time and wall time to stderr")

    p = sub.add_parser("plot",
                       description="Draw an Appendix-B-style figure of a run CSV (simulated "
                                   "or a firmware log): v5, w5, wheel rates, torques with "
                                   "their limits, paths in the plane and alpha. With "
                                   "--compare OTHER (the same reference input run on the "
                                   "robot and simulated, say), OTHER's actual traces are "
                                   "drawn on the same panels and stderr gets the RMS and "
                                   "max difference of v5, w5, the wheel rates, the torques, "
                                   "alpha and the planet-carrier's position (mm), with OTHER "
                                   "interpolated onto the CSV's times over the span both "
                                   "cover. Each run's time starts at its run's start, as "
                                   "`dwt run`, `dwt hil` and `dwt sim` write them; runs that "
                                   "do not overlap in time are an error (exit 1).")
    p.add_argument("csv", type=Path, help="run CSV (docs/design.md schema)")
    p.add_argument("--out", required=True, type=Path, help="output image (PNG)")
    p.add_argument("--title", default=None, help="figure title (default: the file name)")
    p.add_argument("--compare", metavar="OTHER", type=Path, default=None,
                   help="another run CSV to draw on the same panels and compare with")

    p = sub.add_parser(
        "log",
        description="Read telemetry frames from the robot's serial port and write the CSV "
                    "(first 20 columns computed from the telemetry, then the firmware "
                    "columns). A status line on stderr shows frames/s, dropped (seq gaps) "
                    "and corrupt (CRC/length) frames. Ends at --duration or Ctrl-C (exit 0) "
                    "or when the port vanishes (exit 1); the CSV then holds every good "
                    "frame. SIGTERM is handled like Ctrl-C. A missing or busy port is exit 1, "
                    "and so is an end (--duration or Ctrl-C) without a single frame. The CSV "
                    "is created with "
                    "the first frame: a session that logs nothing leaves a file already at "
                    "--out as it was.")
    _add_port_option(p)
    p.add_argument("--out", required=True, type=Path, help="output CSV")
    _add_baud_option(p)
    p.add_argument("--duration", type=_positive(float), default=None,
                   help="stop after this many seconds (default: until Ctrl-C)")

    p = sub.add_parser(
        "run",
        description="Command the robot at --port (its Uno's USB serial port; the Uno resets "
                    "when the port opens, so the first telemetry frame is awaited): Config "
                    "(the period) and Start (input, controller, rho), log until the run is "
                    "over (Idle again) plus 1 s, send Stop, then write the CSV/figure and "
                    "the summary line of `dwt sim`. Stop is sent however the run ends, "
                    "Ctrl-C and SIGTERM included; if the link itself is lost the input "
                    "still ends by itself (Hold, then Idle). The joystick's button 1 does "
                    "not gate a run from the host, so stay by the robot. Exit 0 when the "
                    "run finished, 1 when it did not (missing or busy port, lost port, "
                    "command refused, the robot restarted, time-out, the firmware stopped "
                    "the run on a fault: an encoder, a stalled wheel), 2 on bad arguments, "
                    "130 when interrupted (the CSV holds what was logged).")
    _add_port_option(p)
    _add_run_options(p)
    _add_robot_run_options(p)
    _add_baud_option(p)

    p = sub.add_parser(
        "drive",
        description="Drive the robot at --port with Manual (v5, w5) references (with "
                    "--chassis: the chassis' (v6, w6)) and log it "
                    "like `dwt log`. From the keyboard (stdin a terminal): up/w faster, "
                    "down/s slower then backwards, left/a and right/d turn, space/x stop, q "
                    "quit; each press is 0.1 m/s or 0.5 rad/s. Or from --script FILE: lines "
                    "`T V5 W5` (s, m/s, rad/s) hold from robot time T on, and a last line "
                    "`T stop` ends the drive. The reference is re-sent every 0.1 s: the "
                    "firmware stops the robot 200 ms after the last one, so a PC that dies "
                    "stops it too. Stop is sent however the drive ends (q, the script's end, "
                    "Ctrl-C, SIGTERM, an error), and the drive ends if the robot restarts. "
                    "Or along --path FILE: waypoints `X Y` [m] in the frame of the robot's "
                    "pose at the start (x ahead, y to the left); the robot turns on the spot "
                    "to face each one and drives straight to it, on the 4-5-6-7 time law, "
                    "while the PC closes a pose loop on the firmware's pose estimate; the "
                    "drive ends once the path's time is up and the estimate is within 2 cm "
                    "of the last waypoint (or 3 s later). "
                    "Exit 0 after q, the script or the path, 1 on a missing, silent or lost "
                    "port, refused commands (a reversing chassis whose alpha sensor does "
                    "not read), a stop by the firmware or a restart, 2 on bad arguments or "
                    "a bad script or path (with --chassis, a script that reverses on a "
                    "robot whose alpha sensor does not read), 130 when interrupted.")
    _add_port_option(p)
    p.add_argument("--out", required=True, type=Path, help="output CSV")
    p.add_argument("--script", type=Path, default=None,
                   help="timed set-points instead of the keyboard (see above)")
    p.add_argument("--path", type=Path, default=None,
                   help="waypoints to drive through instead of the keyboard (see above)")
    # Bounded below: 1e-300 m/s made a drive of 1e300 s. Above: the firmware's limits.
    p.add_argument("--path-speed", type=_within(0.01, 1.0), default=0.3,
                   help="--path: cruise speed of the straights [m/s], 0.01..1 (default 0.3)")
    p.add_argument("--path-accel", type=_within(0.01, 100.0), default=0.5,
                   help="--path: their acceleration [m/s^2], 0.01..100 (default 0.5)")
    p.add_argument("--path-turn-rate", type=_within(0.01, 10.0), default=1.5,
                   help="--path: turn rate on the spot [rad/s], 0.01..10 (default 1.5)")
    p.add_argument("--path-turn-accel", type=_within(0.01, 1000.0), default=3.0,
                   help="--path: angular acceleration of the turns [rad/s^2], 0.01..1000 "
                        "(default 3)")
    _add_controller_option(p)
    p.add_argument("--rho", type=_positive(float), default=10.0,
                   help="closed-loop pole -rho [1/s] (default 10, as the joystick's)")
    p.add_argument("--chassis", action="store_true",
                   help="the set-points are the chassis' (v6, w6) instead: chassis velocity "
                        "control (report §5); the firmware steers the planet-carrier so that "
                        "the chassis follows them. Forward only (v6 >= 0) unless the alpha "
                        "sensor reads (`dwt alpha`): then it reverses too")
    p.add_argument("--v-max", type=_positive(float), default=0.5,
                   help="largest |v5| [m/s] (default 0.5; the firmware's limit is 1.0)")
    p.add_argument("--w-max", type=_positive(float), default=2.5,
                   help="largest |w5| [rad/s] (default 2.5; the firmware's limit is 10)")
    _add_period_option(p)
    p.add_argument("--timeout", type=_positive(float), default=15.0,
                   help="wait at most this long [s] for the robot's first frame (default 15)")
    _add_baud_option(p)

    p = sub.add_parser(
        "check",
        description="Check a robot over its serial port from its telemetry: the link (frame "
                    "rate, drops, CRC errors), the firmware's start-up status, faults at rest "
                    "and the USB host's state; then, asked for (or --yes), a motion test: "
                    "0.05 m/s straight ahead for at most 0.6 s (about 3 cm), then Stop. It "
                    "finds a motor that turns against its drive (motor leads or encoder A/B "
                    "swapped; it stops at once, as the loop then runs away), an encoder that "
                    "counts nothing, and a current sense that reads nothing while the other "
                    "reads current (both silent: a warning). One PASS/FAIL/WARN/INFO line "
                    "per check. Exit 0 when all pass, 1 when one fails (or no "
                    "telemetry comes), 2 on bad arguments, 130 when interrupted.")
    _add_port_option(p)
    _add_baud_option(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--yes", action="store_true", help="run the motion test without asking")
    g.add_argument("--no-motion", action="store_true", help="skip the motion test")
    p.add_argument("--timeout", type=_positive(float), default=15.0,
                   help="wait at most this long [s] for the robot's first frame (default 15)")
    p.add_argument("--joystick", action="store_true",
                   help="also ask for button 1 and the stick forward and right, and check "
                        "that telemetry shows them (the robot is held still meanwhile)")
    p.add_argument("--joystick-seconds", type=_positive(float), default=15.0, metavar="S",
                   help="how long to wait for them (default 15)")

    p = sub.add_parser(
        "hil",
        description="Build the firmware and the simulator if missing (make firmware sim), "
                    "start build/dwt-robot-sim on the firmware ELF, send Config and Start "
                    "over its serial pty, log until the run is over (Idle again) plus 1 s, "
                    "send Stop, then write the CSV/figure and the summary line of `dwt sim`. "
                    "With --joystick-descriptor and --joystick-script (docs/usb.md) the "
                    "simulated joystick drives instead: no Start is sent, and the run is "
                    "logged for --duration seconds (default: the script's last line + 2 s). "
                    "Exit 0 when the run finished, 1 when it did not (simulator failed, "
                    "command refused, the robot restarted, timeout, the firmware stopped "
                    "the run on a fault: an encoder, a stalled wheel), 2 on bad arguments, "
                    "130 when interrupted (Ctrl-C or SIGTERM; the CSV holds what was "
                    "logged).")
    _add_run_options(p, trajectory_required=False)
    _add_robot_run_options(p)
    j = p.add_argument_group("simulated joystick (passed to the simulator, docs/usb.md)")
    j.add_argument("--joystick-descriptor", type=Path, default=None, metavar="FILE",
                   help="its descriptors, hex as in test/data/joystick/*.hex")
    j.add_argument("--joystick-script", type=Path, default=None, metavar="FILE",
                   help="timed axis, hat and button values or raw reports")
    j.add_argument("--joystick-low-speed", action="store_true", help="a low-speed device")
    j.add_argument("--joystick-plug", type=_sim_time, default=None, metavar="S",
                   help="plug-in time [s], >= 0 (default 0)")
    j.add_argument("--joystick-unplug", type=_sim_time, default=None,
                   metavar="S", help="unplug time [s], >= 0")
    j.add_argument("--joystick-replug", type=_sim_time, default=None,
                   metavar="S", help="plug-in again time [s], >= 0")
    j.add_argument("--joystick-nak-rate", type=_within(0, 1, hi_open=True), default=None,
                   metavar="F", help="fraction of interrupt polls NAKed, in [0, 1)")
    j.add_argument("--joystick-stall-set-idle", action="store_true",
                   help="the device STALLs SET_IDLE")
    j.add_argument("--duration", type=_positive(float), default=None,
                   help="robot time [s] a joystick run is logged (default: the script's end "
                        "+ 2 s)")
    a = p.add_argument_group("simulated alpha sensor (passed to the simulator, sim/README.md)")
    a.add_argument("--alpha-sensor", type=_within(0, 16383, int), default=None,
                   metavar="ZERO", help="fit an AS5047P on alpha (CSn D8) that reads ZERO "
                                        "(0..16383) at alpha = 0")
    a.add_argument("--alpha-sensor-reversed", action="store_true",
                   help="its angle grows as alpha decreases")
    a.add_argument("--alpha-sensor-fail-at", type=_sim_time, default=None, metavar="S",
                   help="robot time [s] its magnet is lost (DIAAGC then says so)")
    p.add_argument("--repo", type=Path, default=None,
                   help="repository root (default: found from the working directory)")
    p.add_argument("--simulator", type=Path, default=None,
                   help="simulator binary (default: REPO/build/dwt-robot-sim)")
    p.add_argument("--elf", type=Path, default=None,
                   help="firmware ELF (default: REPO/.pio/build/uno/firmware.elf)")
    p.add_argument("--sim-arg", action="append", default=[], metavar="ARG",
                   help="extra argument for the simulator, repeatable; write options as "
                        "--sim-arg=--realtime")

    p = sub.add_parser(
        "fit",
        description="Least squares on the DC motor equation |V - K_emf phid| = R |i| per "
                    "motor (V = pwm/255 x battery, phid the rotor speed from the wheel "
                    "rates and alpha, |i| the logged current magnitude); prints R, K_emf "
                    "(= K_tau), samples used, RMS residual and the dwt::Params defaults; "
                    "then each motor's rotor friction c sign(phid) + b phid from K_tau i = "
                    "the rotor torque the logged motion needs (the model) + friction, or why "
                    "it was refused; then the friction at the carrier-chassis joint, "
                    "c_J sign(alphadot) + b_J alphadot, fitted together with both motors' "
                    "(their joint-aware c and b), from the rows where alpha moves "
                    "(|alphadot| > 0.05 rad/s): it assumes the model's I(alpha), C and "
                    "kinematics, takes any other torque that follows alphadot (the chassis' "
                    "wheels, a caster) as the joint's, and is refused, saying which run to "
                    "log, when alpha hardly moves or moves in step with the rotors (a "
                    "rotation in place, a circle alone); log a parking run, where alpha "
                    "moves while the carrier drives. "
                    "Exit 1 when a log is unusable or has too few usable samples.")
    p.add_argument("csv", type=Path, nargs="+",
                   help="firmware log CSV(s) (dwt log / dwt hil), each once: a file named "
                        "twice would count double and is refused")
    p.add_argument("--battery", type=_within(1, 60), default=None,
                   help="battery voltage [V], 1..60 (default: params.h, 22.2)")
    p.add_argument("--json", type=Path, default=None, help="also write the results as JSON")
    p.add_argument("--sense", choices=("instant", "filtered"), default="instant",
                   help="what a current reading is: |i| at that instant (instant, the "
                        "default), or duty x |i| behind an RC filter on VPROPI (filtered; "
                        "readings under 10 %% duty are left out). The residual does not tell "
                        "them apart reliably: know your shield (sim/README.md)")
    p.add_argument("--current-offset", type=_within(-0.1, 0.1), default=None, metavar="A",
                   help="added to each |i| reading [A], within +-0.1 (20 ADC steps; default: "
                        "the mean truncation of the "
                        "firmware's reading, half an ADC LSB + 0.5 mA = 2.94 mA)")
    p.add_argument("--timing", action="append", default=None,
                   metavar="OFFSET,before|after",
                   help="when a row's current was read: at t + OFFSET periods, OFFSET in "
                        "[-1, 1) or -1+d (the previous step's end, from step_cycles), before "
                        "or after that period's new pwm took effect; once for both motors or "
                        "twice (motor 1, motor 2); write a negative OFFSET with '=', e.g. "
                        "--timing=-0.2,before; default: the firmware's ADC polling, motor 1 "
                        "-1+d,before and motor 2 0,before (offset 0, side fitted, for a log "
                        "without step_cycles)")

    p.add_argument("--no-joint", action="store_true",
                   help="leave out the joint's friction fit (the motors' own fits only)")
    p.add_argument("--torque-map", choices=TORQUE_MAP_NAMES, default="report",
                   help="how the wheel torques the logged motion needs are put on the motors "
                        "for the friction fit: report, eqs. 91-92 (default, as the loop "
                        "does); virtual-work, M(alpha)^-T (docs/design.md, \"The report's "
                        "torque map\"; the residual does not tell the two apart)")

    from .friction import add_parser as add_friction_parser
    add_friction_parser(sub, _finite, _positive(float), _baud)

    from .alpha import add_parser as add_alpha_parser
    from .link import ALPHA_COUNTS
    add_alpha_parser(sub, _within(0, ALPHA_COUNTS - 1, int), _positive(float), _baud)

    sub.add_parser("info", description="Print the library's parameters and the binding's path.")
    return ap


def _sigterm_as_interrupt(signum: int, frame: object) -> None:
    """SIGTERM ends the commands that hold a port (log, run, drive, check, hil) like Ctrl-C:
    the CSV is flushed and closed, Stop sent, the port closed and the simulator stopped,
    instead of dying with them left behind."""
    raise KeyboardInterrupt


def _port_lost(args: argparse.Namespace, e: OSError) -> Optional[str]:
    """The message for pyserial's error on a port that was open: unplugged, or the
    simulated robot ended (its pty closed). Opening errors are PortError already."""
    port = getattr(args, "port", None)
    if port is None or type(e).__module__.split(".")[0] != "serial":
        return None
    after = {"friction": f"; `dwt friction --port {port}` shows what the robot holds",
             "alpha": f"; `dwt alpha --port {port}` shows what the robot holds",
             "drive": "; the robot stops by itself 200 ms after the last reference",
             "run": "; the reference input still ends by itself (Hold, then Idle)",
             }.get(args.command, "")
    return f"lost the serial port {port} (pyserial: {e}){after}"


def _err(msg: str) -> None:
    print(f"dwt: error: {msg}", file=sys.stderr)


def _check_figure(path: Optional[Path]) -> None:
    if path is not None:
        from . import plot
        problem = plot.output_problem(path)
        if problem:
            raise UsageError(problem)


def cmd_sim(args: argparse.Namespace) -> int:
    from . import csvlog, sim
    _check_figure(args.plot)
    opts = sim.SimOptions(trajectory=args.trajectory, rho=args.rho, dynamics=args.dynamics,
                          controller=args.controller,
                          period_ms=None if args.continuous else args.period_ms,
                          duration=args.duration, dt_ms=args.dt_ms, sample_ms=args.sample_ms,
                          plant_inertia_scale=args.plant_inertia_scale,
                          plant_wheel_radius=args.plant_wheel_radius, loop=args.loop,
                          motor_coulomb=args.motor_coulomb, motor_viscous=args.motor_viscous,
                          compensation=tuple(args.compensate_friction or (0.0, 0.0)),
                          joint_viscous=args.joint_viscous, joint_coulomb=args.joint_coulomb,
                          front_axle_viscous=args.front_axle_viscous,
                          front_axle_coulomb=args.front_axle_coulomb,
                          rear_axle_viscous=args.rear_axle_viscous,
                          rear_axle_coulomb=args.rear_axle_coulomb,
                          rear_track=args.rear_track, rear_wheel_radius=args.rear_wheel_radius,
                          joint_compensation=tuple(args.compensate_joint or (0.0, 0.0)),
                          alpha_sensor=args.alpha_sensor,
                          plant_torque_map=args.plant_torque_map)
    try:
        res = sim.simulate(opts)
    except sim.SimError as e:
        raise UsageError(str(e)) from None
    # Both files or neither: the CSV replaces one already at --out only once the figure
    # is written (a figure that fails leaves the earlier CSV as it was).
    with csvlog.replacing(args.out) as csv_tmp:
        csvlog.write_array(csv_tmp, res.data)
        if args.plot is not None:
            from . import plot
            plot.plot_run(csv_tmp, args.plot, title=f"simulation: {res.label()}")
    # Where the files went on stderr: stdout is the one summary line.
    print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot is not None else ""),
          file=sys.stderr)
    print(res.summary.line(res.label()))
    if args.verbose:
        print(f"{len(res.data)} rows, {res.duration:g} s simulated in {res.wall_time * 1000:.1f} ms "
              f"(native loop), final kinetic energy {res.final_energy:.3g} J", file=sys.stderr)
        if args.loop == "firmware":
            print(f"the loop's alpha within {res.max_alpha_error:.3g} rad of the true alpha "
                  f"({'from the alpha sensor' if args.alpha_sensor else 'dead-reckoned'})",
                  file=sys.stderr)
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    from . import compare
    from .csvlog import read_run
    run = read_run(args.csv)  # fails fast, before matplotlib is imported
    if len(run.data) == 0:
        _err(f"{args.csv}: no rows to plot (only a header)")
        return EXIT_ERROR
    other = read_run(args.compare) if args.compare is not None else None
    # Compared before the figure is drawn: runs that cannot be compared leave no figure.
    comparison = compare.compare(run, other) if other is not None else None
    _check_figure(args.out)
    from . import plot
    plot.plot_run(run, args.out, title=args.title, compare=other)
    note = " (its last line was cut off and is left out)" if run.truncated else ""
    print(f"wrote {args.out}{note}", file=sys.stderr)
    if comparison is not None and other is not None:
        cut = f" (the last line of {other.path} was cut off and is left out)" \
            if other.truncated else ""
        print(comparison.summary(other.path.name) + cut, file=sys.stderr)
    return EXIT_OK


def cmd_log(args: argparse.Namespace) -> int:
    from . import link, logger
    port = logger.open_port(args.port, args.baud)
    try:
        reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
        res = logger.Logger(reader, args.out, duration=args.duration).run()
    finally:
        try:
            port.close()
        except Exception:
            pass
    try:  # the CSV is complete: a closed stderr must not turn that into a failure
        print(res.message(), file=sys.stderr)
        if res.rows == 0 and res.reason != logger.REASON_INTERRUPTED:
            _err(logger.no_frame(args.duration, res.counters))
    except (OSError, ValueError):
        pass
    if res.reason == logger.REASON_PORT_LOST or res.rows == 0:
        return EXIT_ERROR
    return EXIT_OK


def _check_period_and_gain(period_ms: int, rho: Optional[float]) -> None:
    """What the firmware's Config and Start/Manual would refuse (docs/protocol.md)."""
    if not 5 <= period_ms <= 50:
        raise UsageError("--period-ms must be 5..50 (the firmware refuses others)")
    if rho is not None and rho * period_ms / 1000.0 >= 1:
        raise UsageError("rho x period must be < 1 (the firmware refuses others)")
    if rho is not None:
        from .model import rho_min  # dwt::kRhoMin, through the binding
        if rho < rho_min():
            raise UsageError(f"rho must be >= {rho_min():g} 1/s (the firmware refuses less)")


def _check_robot_run(args: argparse.Namespace) -> None:
    from .runner import rho_of
    _check_period_and_gain(args.period_ms, rho_of(args) if args.trajectory else None)
    _check_figure(args.plot)


def cmd_run(args: argparse.Namespace) -> int:
    from . import runner
    _check_robot_run(args)
    return runner.run_cli(args)


def cmd_drive(args: argparse.Namespace) -> int:
    from . import drive
    _check_period_and_gain(args.period_ms, args.rho)
    v_lim, w_lim = drive.firmware_limits()
    if args.v_max > v_lim or args.w_max > w_lim:
        raise UsageError(f"--v-max <= {v_lim:g} m/s and --w-max <= {w_lim:g} rad/s (the "
                         "firmware refuses more)")
    if args.path is not None and (args.script is not None or args.chassis):
        raise UsageError("--path drives the planet-carrier by itself: not with --script or "
                         "--chassis")
    if args.path is not None and (args.path_speed > args.v_max or
                                  args.path_turn_rate > args.w_max):
        raise UsageError("--path-speed <= --v-max and --path-turn-rate <= --w-max (the "
                         "set-point, feed-forward plus feedback, is held to those)")
    return drive.run_cli(args)


def cmd_check(args: argparse.Namespace) -> int:
    from . import check
    return check.run_cli(args)


def cmd_hil(args: argparse.Namespace) -> int:
    from . import hil
    if args.trajectory is None:
        if args.joystick_script is None or args.joystick_descriptor is None:
            raise UsageError("--trajectory, or a joystick run: --joystick-descriptor and "
                             "--joystick-script")
        for f in (args.joystick_script, args.joystick_descriptor):
            if not f.is_file():
                raise UsageError(f"no such file: {f}")
    elif args.duration is not None:
        raise UsageError("--duration is for joystick runs (a reference input ends by itself)")
    if args.alpha_sensor is None:
        for name in ("reversed", "fail_at"):
            if getattr(args, f"alpha_sensor_{name}") not in (None, False):
                raise UsageError(f"--alpha-sensor-{name.replace('_', '-')} needs --alpha-sensor")
    # What the simulator refuses without another option (sim/main.cpp), or would ignore.
    if args.joystick_replug is not None and args.joystick_unplug is None:
        raise UsageError("--joystick-replug needs --joystick-unplug")
    if args.joystick_descriptor is None:
        for name in ("script", "plug", "unplug", "replug", "nak_rate", "low_speed",
                     "stall_set_idle"):
            v = getattr(args, f"joystick_{name}")
            if v is not None and v is not False:
                raise UsageError(f"--joystick-{name.replace('_', '-')} needs "
                                 "--joystick-descriptor")
    # Given explicitly, they must be there: only the defaults are built when missing.
    for name in ("elf", "simulator"):
        f = getattr(args, name)
        if f is not None and not f.is_file():
            raise UsageError(f"--{name}: no such file: {f}")
    if args.repo is not None and not (args.repo / "Makefile").is_file():
        raise UsageError(f"--repo: {args.repo} is not the repository (no Makefile there)")
    _check_robot_run(args)
    try:
        return hil.run_cli(args)
    except hil.ScriptError as e:
        raise UsageError(str(e)) from None
    except hil.HilError as e:
        _err(str(e))
        return EXIT_ERROR


def cmd_fit(args: argparse.Namespace) -> int:
    from . import fit
    return fit.run_cli(args)


def cmd_friction(args: argparse.Namespace) -> int:
    from . import friction
    return friction.run_cli(args)


def cmd_alpha(args: argparse.Namespace) -> int:
    from . import alpha
    return alpha.run_cli(args)


def cmd_info(args: argparse.Namespace) -> int:
    from . import _native, model
    print(f"binding: {_native.library_path()}")
    p = model.params()
    for k, v in vars(p).items():
        print(f"{k} = {v:g}")
    for name in TRAJECTORY_NAMES:
        print(f"{name}: duration {model.trajectory_duration(name):.4f} s")
    return EXIT_OK


COMMANDS: Dict[str, Callable[[argparse.Namespace], int]] = {
    "sim": cmd_sim, "plot": cmd_plot, "log": cmd_log, "run": cmd_run, "drive": cmd_drive,
    "check": cmd_check, "hil": cmd_hil, "info": cmd_info,
    "fit": cmd_fit, "friction": cmd_friction, "alpha": cmd_alpha,
}


def _subparsers(ap: argparse.ArgumentParser) -> "argparse._SubParsersAction":
    return next(a for a in ap._actions  # noqa: SLF001 (argparse keeps them here)
                if isinstance(a, argparse._SubParsersAction))


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


# Every number float() reads with a leading '-' (argparse's own test knows -1 and -0.5 only).
_SIGNED_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)(e[-+]?\d+)?$|^-(inf|infinity|nan)$", re.I)


def _join_signed_values(ap: argparse.ArgumentParser, argv: List[str]) -> List[str]:
    """`--rho -inf`, `--current-offset -1e-3`: argparse takes a value that starts with '-'
    for an option unless it looks like a plain negative number, and then says "expected one
    argument". Written as `--rho=-inf` it reaches the option's own range check. An option
    of several values (`--set -1e-3 0 0 0`) cannot be written so: each parser is told that
    such a token is a number instead (none has an option that looks like one)."""
    parsers = [ap, *_subparsers(ap).choices.values()]
    for p in parsers:
        p._negative_number_matcher = _SIGNED_NUMBER  # noqa: SLF001 (argparse's own test)
    takes_value = {o for p in parsers for a in p._actions
                   if a.nargs is None for o in a.option_strings}
    out: List[str] = []
    for token in argv:
        if out and out[-1] in takes_value and token.startswith("-") and _is_number(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def _parse(ap: argparse.ArgumentParser, argv: Optional[List[str]]) -> argparse.Namespace:
    """parse_args, but an unknown option is reported by its subcommand's parser, with that
    subcommand's usage (argparse's top-level parser would print the top-level one)."""
    argv = _join_signed_values(ap, list(sys.argv[1:] if argv is None else argv))
    args, extra = ap.parse_known_args(argv)
    if extra:
        parser = _subparsers(ap).choices.get(args.command or "", ap)
        parser.error(f"unrecognized arguments: {' '.join(extra)}")  # exits 2
    return args


OUTPUT_ARGS = ("out", "plot", "json")
INPUT_ARGS = ("csv", "compare", "script", "path", "joystick_script", "joystick_descriptor", "elf",
              "simulator", "from_fit", "port")


def _same_file(a: Path, b: Path) -> bool:
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def _check_outputs(args: argparse.Namespace) -> None:
    """No output may be an input of the same command (it would be replaced before or while
    it is read) or another output (one would replace the other)."""
    def paths(names: Sequence[str]) -> List[Tuple[str, Path]]:
        out: List[Tuple[str, Path]] = []
        for name in names:
            v = getattr(args, name, None)
            if name == "port" and isinstance(v, str) and v:  # a device path, not a Path
                v = Path(v)
            for p in v if isinstance(v, list) else [v]:
                if isinstance(p, Path):
                    out.append((name, p))
        return out
    outputs, inputs = paths(OUTPUT_ARGS), paths(INPUT_ARGS)
    for name, p in outputs:
        # Before anything runs, and for every output alike (--out of `dwt log` was exit 1
        # once the port was open, --plot exit 2).
        if p.is_dir():
            raise UsageError(f"--{name} {p} is a directory; give a file name in it")
        if not p.parent.is_dir():
            raise UsageError(f"--{name} {p}: no directory {p.parent}")
        # run and hil summarize (and draw) the run from their CSV once it is written: a
        # special file (/dev/null) took the whole run and then failed the read (exit 1).
        if name == "out" and args.command in ("run", "hil") and p.exists() and not p.is_file():
            raise UsageError(f"--out {p} is not a regular file: the run's summary is read "
                             "back from it")
    for i, (name, p) in enumerate(outputs):
        for other, q in inputs + outputs[i + 1:]:
            if _same_file(p, q):
                label = "an input" if other == "csv" else f"--{other.replace('_', '-')}"
                raise UsageError(f"--{name} {p} is also {label}: it would be overwritten")


def main(argv: Optional[List[str]] = None) -> int:
    ap = build_parser()
    args = _parse(ap, argv)  # exits 2 on bad usage
    if args.version:
        from . import __version__
        print(f"dwt {__version__}")
        return EXIT_OK
    if args.command is None:
        ap.print_help(sys.stderr)
        return EXIT_USAGE
    from ._native import NativeLibraryError
    from .compare import CompareError
    from .csvlog import CsvFormatError, PlotError
    from .logger import PortError
    if args.command in ("log", "run", "drive", "check", "hil", "friction", "alpha"):
        signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        _check_outputs(args)
        code = COMMANDS[args.command](args)
        sys.stdout.flush()  # here, so that a reader gone away is seen below, not at exit
        return code
    except BrokenPipeError:
        # `dwt fit ... | head -1`: the reader has what it wanted; no error text for it.
        # Standard output goes to /dev/null so that the exit's flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_ERROR
    except UsageError as e:
        print(f"dwt {args.command}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except (PortError, NativeLibraryError, CsvFormatError, PlotError, CompareError) as e:
        _err(str(e))
        return EXIT_ERROR
    except OSError as e:
        lost = _port_lost(args, e)
        _err(lost or (f"{e.filename or ''}: {e.strerror or e}" if e.filename else str(e)))
        return EXIT_ERROR
    except KeyboardInterrupt:
        _err("interrupted")
        return 130


if __name__ == "__main__":
    sys.exit(main())
