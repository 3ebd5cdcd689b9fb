"""`dwt friction`: the friction compensation the robot applies (docs/design.md, "Friction
compensation").

The firmware adds tau_f = c sat(phid_d / 5 rad/s) + b phid_d to each motor's rotor torque
(lib/dwt control.h), with c [N m] and b [N m s/rad] per motor that it keeps in its EEPROM.
They come back in telemetry a nibble per frame (link.FrictionPages), so reading them takes
two whole cycles of 32 frames: 3.2 to 4.8 s at 50 ms. Setting them is refused while
the robot runs.

    with open_port(...) as port:
        reader = link.Reader(port)
        print(read(reader))                        # what the robot holds
        write(reader, link.FrictionRecord(2e-3, 2e-6, 2e-3, 2e-6))"""
from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from pathlib import Path
from typing import Callable, List, Optional, Sequence

from . import link, logger, model

BAD_FRICTION = 12   # dwt::Status::BadFriction, in Telemetry.last_status
RESEND_S = 4.0      # commands not seen in force within this are sent again (a lost frame)
# The robot applies one staged command per control step (the latest wins), so the two
# motors' commands go one at a time, the second after this many frames of the first.
FRAMES_BETWEEN = 2


class FrictionError(RuntimeError):
    """The robot did not answer, refused the values, or is running."""


class FitFileError(ValueError):
    """A `dwt fit --json` file without a usable friction fit for both motors."""


def _f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


def as_float32(r: link.FrictionRecord) -> link.FrictionRecord:
    """The record as the robot stores it (binary32): what read() gives back."""
    return link.FrictionRecord(*(_f32(x) for x in (r.coulomb1, r.viscous1, r.coulomb2,
                                                   r.viscous2)))


def check(r: link.FrictionRecord) -> None:
    """Raises ValueError for values the firmware would refuse (dwt::friction_ok), after
    rounding to binary32 as they are sent. The robot compares in binary32, where the
    bound 0.005 is 0.004999999888: a value that rounds to it is refused there, and here."""
    c_max, b_max, _ = model.friction_limits()
    f = as_float32(r)
    for motor, c, b in ((1, f.coulomb1, f.viscous1), (2, f.coulomb2, f.viscous2)):
        if not (model.friction_ok(c, b) and c < _f32(c_max) and b < _f32(b_max)):
            raise ValueError(f"motor {motor}: c = {c:g} N m, b = {b:g} N m s/rad: the robot "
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
    frames_since_send = FRAMES_BETWEEN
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


def read(reader: link.Reader, timeout: float = 10.0) -> link.FrictionRecord:
    """What the robot compensates now."""
    return _settled(reader, timeout)


def write(reader: link.Reader, r: link.FrictionRecord, timeout: float = 10.0
          ) -> link.FrictionRecord:
    """Sets both motors' compensation (the robot stores it in its EEPROM) and waits until
    telemetry shows it in force. Raises ValueError for values out of range before anything
    is sent, FrictionError when the robot runs, refuses or does not answer."""
    check(r)
    commands = [link.friction_command(1, r.coulomb1, r.viscous1),
                link.friction_command(2, r.coulomb2, r.viscous2)]
    return _settled(reader, timeout, want=as_float32(r), commands=commands)


def from_fit_json(path: Path) -> link.FrictionRecord:
    """c and b per motor from `dwt fit --json`. A fit below zero (within its errors of no
    friction) is taken as 0; a refused fit is an error."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        fits = {int(f["motor"]): f for f in data["friction"]}
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise FitFileError(f"{path}: not a `dwt fit --json` result with friction ({e})") from None
    values: List[float] = []
    for motor in (1, 2):
        f = fits.get(motor)
        if f is None:
            raise FitFileError(f"{path}: no friction fit of motor {motor}")
        if f.get("refused"):
            raise FitFileError(f"{path}: motor {motor}'s friction fit was refused: {f['refused']}")
        try:
            values += [max(0.0, float(f["coulomb"])), max(0.0, float(f["viscous"]))]
        except (KeyError, TypeError, ValueError):
            raise FitFileError(f"{path}: motor {motor}: no numeric coulomb/viscous") from None
    return link.FrictionRecord(*values)


def format_record(r: link.FrictionRecord) -> str:
    return (f"motor 1 c = {r.coulomb1:.4g} N m, b = {r.viscous1:.4g} N m s/rad; "
            f"motor 2 c = {r.coulomb2:.4g} N m, b = {r.viscous2:.4g} N m s/rad")


def run_cli(args: argparse.Namespace) -> int:
    target: Optional[link.FrictionRecord] = None
    try:
        if args.set is not None:
            target = link.FrictionRecord(*args.set)
        elif args.from_fit is not None:
            target = from_fit_json(args.from_fit)
        elif args.clear:
            target = link.FrictionRecord(0.0, 0.0, 0.0, 0.0)
        if target is not None:
            check(target)
    except FitFileError as e:
        print(f"dwt friction: error: {e}", file=sys.stderr)
        return 1
    except ValueError as e:
        print(f"dwt friction: error: {e}", file=sys.stderr)
        return 2
    port = logger.open_port(args.port, args.baud)
    reader = link.Reader(port, in_waiting=lambda: port.in_waiting)
    try:
        got = read(reader, args.timeout) if target is None else write(reader, target, args.timeout)
    except FrictionError as e:
        print(f"dwt: error: {e}", file=sys.stderr)
        return 1
    finally:
        port.close()
    print(("compensating: " if target is None else "set: ") + format_record(got))
    return 0


def add_parser(sub: "argparse._SubParsersAction", number: Callable[[str], float],
               positive: Callable[[str], float]) -> None:
    p = sub.add_parser(
        "friction", help="show or set the friction compensation the robot applies",
        description="The firmware adds c sat(phid_d / 5 rad/s) + b phid_d to each motor's "
                    "rotor torque (phid_d: the rotor speed the reference asks for) and keeps "
                    "c and b in its EEPROM. Without an option: print them (read from "
                    "telemetry: 3.2 to 4.8 s at 50 ms). --set, --from-fit or --clear change "
                    "them (only while the robot is idle) and wait until telemetry shows "
                    "them. Exit 0 ok, 1 when the robot does not answer, refuses, runs, or "
                    "the fit file is unusable, 2 on bad arguments (values out of range).")
    p.add_argument("--port", required=True, help="serial device, e.g. /dev/ttyACM0")
    p.add_argument("--baud", type=int, default=500000, help="baud rate (default 500000)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--set", type=number, nargs=4, metavar=("C1", "B1", "C2", "B2"),
                   help="Coulomb c [N m] and viscous b [N m s/rad] at the rotor of motor 1, "
                        "then motor 2 (0 <= c < 0.005, 0 <= b < 1e-5)")
    g.add_argument("--from-fit", type=Path, metavar="FIT.json",
                   help="c and b per motor from `dwt fit LOGS --json FIT.json` (a fit below "
                        "0 counts as 0)")
    g.add_argument("--clear", action="store_true", help="no compensation (c = b = 0)")
    p.add_argument("--timeout", type=positive, default=10.0,
                   help="wait at most this long [s] for the robot (default 10)")

