"""`dwt friction`: the friction compensation the robot applies (docs/design.md, "Friction
compensation").

The firmware adds tau_f = c sat(phid_d / 5 rad/s) + b phid_d to each motor's rotor torque
(lib/dwt control.h), with c [N m] and b [N m s/rad] per motor, and compensates the friction
of the joint between the planet-carrier and the chassis, c_J sat(alphadot_d / 0.05 rad/s) +
b_J alphadot_d at alpha, as wheel torques; it keeps all six in its EEPROM. They come back in
telemetry a nibble per frame (link.FrictionPages), so reading them takes two whole cycles of
64 frames: 6.4 to 9.6 s at 50 ms, a tenth of that at 5 ms. Setting them is refused while
the robot runs.

    with open_port(...) as port:
        reader = link.Reader(port)
        print(read(reader))                        # what the robot holds
        write(reader, link.FrictionRecord(2e-3, 2e-6, 2e-3, 2e-6, 5e-3, 2e-2))"""
from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from . import link, logger, model

BAD_FRICTION = link.STATUS_BAD_FRICTION   # in Telemetry.last_status
RESEND_S = 4.0      # commands not seen in force within this are sent again (a lost frame;
#                     the same values again change nothing on the robot)
# The robot applies one staged command per control step (the latest wins), so the two
# motors' commands go one at a time, the second after this many frames of the first.
FRAMES_BETWEEN = 2


class FrictionError(RuntimeError):
    """The robot did not answer, refused the values, or is running."""


class FitFileError(ValueError):
    """A `dwt fit --json` file without a usable friction fit for both motors."""


MOTORS_AND_JOINT = ((1, "motor 1"), (2, "motor 2"), (link.JOINT_FRICTION, "the joint"))


def _f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def as_float32(r: link.FrictionRecord) -> link.FrictionRecord:
    """The record as the robot stores it (binary32): what read() gives back."""
    return link.FrictionRecord(*(_f32(x) for x in r.values()))


def _pairs(r: link.FrictionRecord) -> List[Tuple[int, str, float, float]]:
    """(at, name, c, b) of motor 1, motor 2 and the joint."""
    v = r.values()
    return [(at, name, v[2 * i], v[2 * i + 1]) for i, (at, name) in enumerate(MOTORS_AND_JOINT)]


def check(r: link.FrictionRecord) -> None:
    """Raises ValueError for values the firmware would refuse (dwt::friction_ok_at), after
    rounding to binary32 as they are sent. The robot compares in binary32, where the
    bound 0.005 is 0.004999999888: a value that rounds to it is refused there, and here."""
    for at, name, c, b in _pairs(as_float32(r)):
        c_max, b_max, _ = model.friction_limits(at)
        if not (model.friction_ok(c, b, at) and c < _f32(c_max) and b < _f32(b_max)):
            raise ValueError(f"{name}: c = {c:g} N m, b = {b:g} N m s/rad: the robot "
                             f"takes 0 <= c < {c_max:g} N m and 0 <= b < {b_max:g} N m s/rad")


def _settled(reader: link.Reader, timeout: float, want: Optional[link.FrictionRecord] = None,
             commands: Sequence[bytes] = ()) -> link.FrictionRecord:
    """Frames until the record has settled (and equals `want`, if given), sending
    `commands` one at a time FRAMES_BETWEEN frames apart, and all again every RESEND_S.
    Raises FrictionError on a refusal or the time-out."""
    pages = link.FrictionPages()
    first: Optional[link.Telemetry] = None
    last: Optional[link.Telemetry] = None
    queue = list(commands)
    end = time.monotonic() + timeout
    sent_at = time.monotonic()
    frames_since_send = 0  # the first command after FRAMES_BETWEEN frames: the robot is up
    while time.monotonic() < end:
        if queue and frames_since_send >= FRAMES_BETWEEN:
            reader.write_command(queue.pop(0))
            frames_since_send = 0
            sent_at = time.monotonic()
        for t in reader.poll():
            frames_since_send += 1
            first = first or t
            last = t
            if want is not None:
                if t.state != link.STATE_IDLE:
                    raise FrictionError(f"the robot is running ({link.state_name(t.state)}): "
                                        "stop it first (it takes friction only while idle)")
                if t.rx_rejects != first.rx_rejects and t.last_status == BAD_FRICTION:
                    raise FrictionError("the robot refused the values (dwt::Status "
                                        "BadFriction)")
            got = pages.feed(t)
            if got is not None and (want is None or got == want):
                return got
        if commands and not queue and time.monotonic() - sent_at >= RESEND_S:
            queue = list(commands)
    if first is None or last is None:
        raise FrictionError(logger.no_frame(timeout, reader.counters))
    if want is not None and pages.record is not None:
        raise FrictionError(f"the robot still holds {format_record(pages.record)} after "
                            f"{timeout:g} s ({(last.rx_rejects - first.rx_rejects) & 0xFF} "
                            "command frames refused meanwhile)")
    raise FrictionError(f"no complete friction record in the frames of {timeout:g} s "
                        "(frames lost, or a firmware without friction compensation)")


def read(reader: link.Reader, timeout: float = 15.0) -> link.FrictionRecord:
    """What the robot compensates now."""
    return _settled(reader, timeout)


def write(reader: link.Reader, r: link.FrictionRecord, timeout: float = 15.0
          ) -> link.FrictionRecord:
    """Sets the compensation of both motors and the joint (the robot stores it in its
    EEPROM) and waits until telemetry shows it in force. Raises ValueError for values out
    of range before anything is sent, FrictionError when the robot runs, refuses or does
    not answer."""
    check(r)
    commands = [link.friction_command(at, c, b) for at, _, c, b in _pairs(r)]
    return _settled(reader, timeout, want=as_float32(r), commands=commands)


def _number(v: Any) -> float:
    """A JSON number as a finite float, else NaN: not a bool (float(True) is 1), not
    Infinity, not an integer too large for a float."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return math.nan
    try:
        x = float(v)
    except OverflowError:
        return math.nan
    return x if math.isfinite(x) else math.nan


def _c_b(f: Dict[str, Any], what: str, path: Path) -> List[float]:
    """[c, b] of one fit entry, a value below zero (within its errors of none) as 0; NaN
    (which max() would make 0) is no value."""
    try:
        c, b = _number(f["coulomb"]), _number(f["viscous"])
    except (KeyError, TypeError):
        c = b = math.nan
    if math.isnan(c) or math.isnan(b):
        raise FitFileError(f"{path}: {what}: no finite numeric coulomb/viscous")
    return [max(0.0, c), max(0.0, b)]


def _by_motor(entries: Any) -> Dict[int, Dict[str, Any]]:
    """The fit entries by their "motor", which must be a JSON integer (1.5 is no motor)."""
    out = {}
    for f in entries:
        m = f["motor"]
        if isinstance(m, bool) or not isinstance(m, int):
            raise ValueError(f"motor {m!r} is not an integer")
        out[m] = f
    return out


def from_fit_json(path: Path) -> link.FrictionRecord:
    """The compensation from `dwt fit --json`: when its joint fit succeeded, that fit's
    motor values and the joint's (fitted together); otherwise each motor's own fit and no
    joint compensation (those motor values were fitted without one). A refused motor fit
    is an error."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        fits = _by_motor(data["friction"])
        joint = data.get("joint_friction")
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as e:
        raise FitFileError(f"{path}: not a `dwt fit --json` result with friction ({e})") from None
    if joint is not None and not isinstance(joint, dict):
        raise FitFileError(f"{path}: joint_friction is not an object: {joint!r:.40}")
    if joint is not None and not joint.get("refused"):
        try:
            fits = _by_motor(joint["motors"])
        except (KeyError, TypeError, ValueError) as e:
            raise FitFileError(f"{path}: joint_friction without its motors ({e})") from None
        joint_values = _c_b(joint, "the joint", path)
    else:
        joint_values = [0.0, 0.0]
    values: List[float] = []
    for motor in (1, 2):
        f = fits.get(motor)
        if f is None:
            raise FitFileError(f"{path}: no friction fit of motor {motor}")
        if f.get("refused"):
            raise FitFileError(f"{path}: motor {motor}'s friction fit was refused: {f['refused']}")
        values += _c_b(f, f"motor {motor}", path)
    return link.FrictionRecord(*values, *joint_values)


def format_record(r: link.FrictionRecord) -> str:
    return "; ".join(f"{name} c = {c:.4g} N m, b = {b:.4g} N m s/rad"
                     for _, name, c, b in _pairs(r))


def _target(args: argparse.Namespace, fitted: Optional[link.FrictionRecord],
            held: Callable[[], link.FrictionRecord]) -> Optional[link.FrictionRecord]:
    """The record the options ask for (None: only show): `fitted` (--from-fit's), or
    --set and --joint, either alone keeping the other part as the robot holds it (held()
    reads it)."""
    if fitted is not None:
        return fitted
    if args.clear:
        return link.FrictionRecord(0.0, 0.0, 0.0, 0.0)
    if args.set is None and args.joint is None:
        return None
    base = held().values() if args.set is None or args.joint is None else (0.0,) * 6
    motors = tuple(args.set) if args.set is not None else base[:4]
    joint = tuple(args.joint) if args.joint is not None else base[4:]
    return link.FrictionRecord(*motors, *joint)


def run_cli(args: argparse.Namespace) -> int:
    if args.joint is not None and (args.from_fit is not None or args.clear):
        print("dwt friction: error: --joint goes with --set or alone (--from-fit and "
              "--clear set the joint too)", file=sys.stderr)
        return 2
    fitted: Optional[link.FrictionRecord] = None
    try:
        # What can be checked before the port is opened.
        if args.from_fit is not None:
            fitted = from_fit_json(args.from_fit)
            check(fitted)
        check(link.FrictionRecord(*(tuple(args.set or (0.0,) * 4) +
                                    tuple(args.joint or (0.0, 0.0)))))
    except FitFileError as e:
        print(f"dwt friction: error: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        print(f"dwt friction: error: {e}", file=sys.stderr)
        return 2
    port = logger.open_port(args.port, args.baud)
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    try:
        target = _target(args, fitted, lambda: read(reader, args.timeout))
        got = read(reader, args.timeout) if target is None else write(reader, target, args.timeout)
    except FrictionError as e:
        print(f"dwt: error: {e}", file=sys.stderr)
        return 1
    finally:
        port.close()
    print(("compensating: " if target is None else "set: ") + format_record(got))
    return 0


def add_parser(sub: "argparse._SubParsersAction", number: Callable[[str], float],
               positive: Callable[[str], float], baud: Callable[[str], float]) -> None:
    p = sub.add_parser(
        "friction",
        description="The firmware adds c sat(phid_d / 5 rad/s) + b phid_d to each motor's "
                    "rotor torque (phid_d: the rotor speed the reference asks for), and "
                    "c_J sat(alphadot_d / 0.05 rad/s) + b_J alphadot_d at the joint between "
                    "the planet-carrier and the chassis as wheel torques, and keeps all in "
                    "its EEPROM. Without an option: print them (read from telemetry: 6.4 to "
                    "9.6 s at 50 ms). --set, --joint, --from-fit or --clear change them "
                    "(only while the robot is idle) and wait until telemetry shows them. "
                    "Exit 0 ok, 1 when the robot does not answer, refuses, runs, or the fit "
                    "file is unusable, 2 on bad arguments (values out of range), 130 when "
                    "interrupted.")
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyACM0")
    p.add_argument("--baud", type=baud, default=500000,
                   help="baud rate, 50..4000000 (default 500000, the firmware's rate)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--set", type=number, nargs=4, metavar=("C1", "B1", "C2", "B2"),
                   help="Coulomb c [N m] and viscous b [N m s/rad] at the rotor of motor 1, "
                        "then motor 2 (0 <= c < 0.005, 0 <= b < 1e-5); the joint's stays "
                        "as it is unless --joint is given too")
    g.add_argument("--from-fit", type=Path, metavar="FIT.json",
                   help="all from `dwt fit LOGS --json FIT.json`: its joint fit's motor and "
                        "joint values when the joint was fitted, else each motor's own fit "
                        "and no joint compensation (a fit below 0 counts as 0)")
    g.add_argument("--clear", action="store_true", help="no compensation (all zero)")
    p.add_argument("--joint", type=number, nargs=2, metavar=("C", "B"),
                   help="Coulomb c [N m] and viscous b [N m s/rad] at the joint between the "
                        "planet-carrier and the chassis (0 <= c < 0.1, 0 <= b < 0.1); the "
                        "motors' stay as they are unless --set is given too")
    p.add_argument("--timeout", type=positive, default=15.0,
                   help="wait at most this long [s] for the robot, per read or write "
                        "(default 15)")
