"""`dwt drive --path`: the waypoint file, the follower's end rule and frame change (the
segments and the tracking law are tested natively, test/test_path), and the CLI's
refusals."""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from conftest import run_dwt
from dwt.path import (END_GRACE_S, END_TOLERANCE_M, PathError, PathFollower, WaypointPath,
                      max_waypoints, parse_waypoints)


def test_a_good_file_gives_its_waypoints_in_order() -> None:
    text = "# a course\n\n1 0\n  1.5e0\t-0.25   # right of the line\n-2 3\n"
    assert parse_waypoints(text) == [(1.0, 0.0), (1.5, -0.25), (-2.0, 3.0)]


@pytest.mark.parametrize("text,where", [
    ("1 0\n2\n", "line 2: expected `X Y`"),
    ("1 0 0\n", "line 1: expected `X Y`"),
    ("1 0\n\n# c\none 2\n", "line 4: expected `X Y`"),
    ("1 nan\n", "line 1: not a finite number"),
    ("inf 0\n", "line 1: not a finite number"),
    ("# only a comment\n\n", "no waypoints"),
])
def test_a_bad_file_is_refused_naming_the_line(text: str, where: str) -> None:
    with pytest.raises(PathError, match=where):
        parse_waypoints(text)


def test_a_path_that_never_leaves_the_start_is_refused() -> None:
    """Every waypoint at the start (0, 0): no segment to drive; refused rather than
    "done" at once."""
    with pytest.raises(PathError, match="at least one away from the start"):
        WaypointPath(parse_waypoints("0 0\n0 0\n"))


def test_too_many_waypoints_are_refused() -> None:
    cap = max_waypoints()
    assert len(parse_waypoints("1 0\n" * cap)) == cap
    with pytest.raises(PathError, match=f"at most {cap}"):
        parse_waypoints("1 0\n" * (cap + 1))


def test_the_follower_works_in_the_start_frame_and_ends_at_the_last_waypoint() -> None:
    """A robot that is exactly on the reference, seen from a world frame where the path
    starts at (1, 2) facing +y: the set-point is the reference twist (no feedback), and
    the drive ends at the path's end, arrived."""
    path = WaypointPath([(1, 0), (1, 1)])
    f = PathFollower(path, v_max=0.5, w_max=2.5)
    x0, y0, th0 = 1.0, 2.0, math.pi / 2
    t = 0.0
    while True:
        x, y, th, v, w = path.at([t])[0, :5]
        # The path frame's (x, y) is (x0 - y, y0 + x) in this world frame.
        sp = f.step(t, x0 - y, y0 + x, th0 + th)
        if sp is None:
            break
        assert sp == pytest.approx((v, w), abs=1e-9)
        t += 0.05
    assert t == pytest.approx(path.duration, abs=0.051)
    assert f.arrived and f.end_error() < 1e-9
    assert "path end" in f.progress()


def test_a_robot_that_does_not_get_there_ends_after_the_grace_time() -> None:
    path = WaypointPath([(0.5, 0)])
    f = PathFollower(path, v_max=0.5, w_max=2.5)
    assert f.step(0.0, 0, 0, 0) is not None   # the origin
    assert "segment 1 of 1 (straight to waypoint 1), 0.50 m to go" in f.progress()
    stuck = 2 * END_TOLERANCE_M  # the robot stays short of the end
    assert f.step(path.duration, 0.5 - stuck, 0, 0) is not None
    assert f.step(path.duration + END_GRACE_S - 0.05, 0.5 - stuck, 0, 0) is not None
    assert f.step(path.duration + END_GRACE_S, 0.5 - stuck, 0, 0) is None
    assert not f.arrived and f.end_error() == pytest.approx(stuck)


def test_the_library_refuses_bad_limits() -> None:
    from dwt.path import PathLimits
    with pytest.raises(PathError, match="refused"):
        WaypointPath([(1, 0)], PathLimits(speed=0.0))


def test_drive_refuses_path_with_script_or_chassis_and_bad_files(tmp_path: Path) -> None:
    course = tmp_path / "c.txt"
    course.write_text("1 0\n")
    base = ["drive", "--port", "/dev/null", "--out", str(tmp_path / "x.csv")]
    r = run_dwt(base + ["--path", str(course), "--script", str(course)], cwd=tmp_path)
    assert r.returncode == 2 and "not with --script or --chassis" in r.stderr
    r = run_dwt(base + ["--path", str(course), "--chassis"], cwd=tmp_path)
    assert r.returncode == 2 and "not with --script or --chassis" in r.stderr
    r = run_dwt(base + ["--path", str(course), "--path-speed", "0.6"], cwd=tmp_path)
    assert r.returncode == 2 and "--path-speed <= --v-max" in r.stderr
    for opt in ("--path-speed", "--path-accel", "--path-turn-rate", "--path-turn-accel"):
        r = run_dwt(base + ["--path", str(course), opt, "1e-300"], cwd=tmp_path)  # 1e300 s
        assert r.returncode == 2 and f"argument {opt}: must be in [0.01," in r.stderr, r.stderr
    r = run_dwt(base + ["--path", str(tmp_path / "missing.txt")], cwd=tmp_path)
    assert r.returncode == 2 and "cannot read" in r.stderr and "missing.txt" in r.stderr
    bad = tmp_path / "bad.txt"
    bad.write_text("1 0\n1 x\n")
    r = run_dwt(base + ["--path", str(bad)], cwd=tmp_path)
    assert r.returncode == 2 and f"{bad}: line 2: expected `X Y`" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "x.csv").exists()
