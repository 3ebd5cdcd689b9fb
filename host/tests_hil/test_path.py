"""Waypoint path following (`dwt drive --path`, dwt/path.h) on the firmware in simavr: the
robot's TRUE path (the simulator's trace, not the firmware's estimate) over a slalom of four
waypoints, with the pose loop closed on the firmware's estimate, and without its feedback.

The tolerances: the drive ends once the estimate is within END_TOLERANCE_M (2 cm) of the
last waypoint; the estimate is dead reckoning from the encoders, whose error against the
true pose in the simulated robot is a few mm (test_backlash: at most 4.4 mm over the five
reference inputs, sim/README.md), so the true end is within 3 cm. At each waypoint the reference stops
(a straight ends there, a turn on the spot follows), so the true path passes it within the
same 3 cm: the tracking error at a segment's end plus the estimate's drift."""
from __future__ import annotations

import argparse
import math
import signal
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import pytest

from dwt import cli, drive
from dwt.path import Gains, PathFollower, parse_waypoints
from simrobot import REPO, SimRobot

COURSE = REPO / "test" / "data" / "paths" / "slalom.txt"
PASS_TOLERANCE_M = 0.03
END_TOLERANCE_M = 0.03


def true_path(trace: Sequence[Dict[str, float]]) -> List[Tuple[float, float]]:
    """The trace's carrier positions in the frame of its first pose (the robot stands still
    until the drive begins, so that is the pose the path starts from)."""
    x0, y0, th0 = trace[0]["x5_m"], trace[0]["y5_m"], trace[0]["th5_rad"]
    c, s = math.cos(th0), math.sin(th0)
    return [(c * (r["x5_m"] - x0) + s * (r["y5_m"] - y0),
             -s * (r["x5_m"] - x0) + c * (r["y5_m"] - y0)) for r in trace]


def drive_course(elf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                 gains: Gains) -> Tuple[int, List[float], float]:
    """`dwt drive --path` in this process, so that the test can set the follower's gains
    (the library's tracking law takes them; the CLI has no such option); returns the exit
    code, the true path's closest approach to each waypoint and its end distance from the
    last."""
    load = drive.load_path

    def with_gains(args: argparse.Namespace) -> PathFollower:
        f = load(args)
        f.gains = gains
        return f
    monkeypatch.setattr(drive, "load_path", with_gains)
    # cli.main turns SIGTERM into Ctrl-C for the session; not for the rest of pytest.
    handler = signal.getsignal(signal.SIGTERM)
    with SimRobot(elf, ["--realtime"], duration=600, trace=True) as robot:
        robot.release()
        try:
            code = cli.main(["drive", "--port", robot.pty, "--out", str(tmp_path / "path.csv"),
                             "--path", str(COURSE)])
        finally:
            signal.signal(signal.SIGTERM, handler)
        robot.stop()
        trace = robot.trace()
    points = true_path(trace)
    waypoints = parse_waypoints(COURSE.read_text())
    closest = [min(math.hypot(x - wx, y - wy) for x, y in points) for wx, wy in waypoints]
    end = math.hypot(points[-1][0] - waypoints[-1][0], points[-1][1] - waypoints[-1][1])
    return code, closest, end


def test_the_robot_drives_the_slalom_through_every_waypoint(
        elf: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    """And the pose feedback matters: pure feed-forward (gains 0: the same set-points as a
    timed script of the reference twist) ends at least twice as far off. What it lacks is
    what the wheel-rate loop's lag (1/rho = 0.1 s) and the 50 ms hold leave behind at each
    turn's end: a heading error that each straight turns into a sideways one."""
    code, closest, end = drive_course(elf, tmp_path, monkeypatch, Gains.default())
    err = capsys.readouterr().err
    assert code == 0, err
    assert "path done:" in err
    ff_code, ff_closest, ff_end = drive_course(elf, tmp_path, monkeypatch, Gains(0, 0, 0))
    ff_err = capsys.readouterr().err
    with capsys.disabled():
        print(f"\nfeedback: closest approach to each waypoint "
              f"{[round(d, 4) for d in closest]} m, end {end:.4f} m\n"
              f"feed-forward only: closest approach {[round(d, 4) for d in ff_closest]} m, "
              f"end {ff_end:.4f} m")
    assert all(d < PASS_TOLERANCE_M for d in closest), closest
    assert end < END_TOLERANCE_M
    assert ff_code == 0, ff_err
    assert ff_end > 2 * end, (ff_end, end)
