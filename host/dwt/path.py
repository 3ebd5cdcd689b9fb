"""Waypoint path following (`dwt drive --path FILE`): the waypoint file, and the pose loop
that the host closes on the firmware's pose estimate. The path's segments, their time law
and the tracking law are lib/dwt's (dwt/path.h), reached through the native binding."""
from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

from . import _native
from .model import _ptr

END_TOLERANCE_M = 0.02  # the drive ends once the path's time is up and the robot is this close
END_GRACE_S = 3.0       # ... or this long after the path's time, wherever it is


class PathError(ValueError):
    """A waypoint file or path that cannot be driven; the message names the line."""


Waypoint = Tuple[float, float]


def max_waypoints() -> int:
    return int(_native.lib().dwt_path_max_waypoints())


def parse_waypoints(text: str) -> List[Waypoint]:
    """One waypoint a line, `X Y` in metres in the frame of the robot's pose at the start
    (x ahead, y to the left); '#' starts a comment, blank lines are skipped."""
    points: List[Waypoint] = []
    for n, raw in enumerate(text.splitlines(), 1):
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        try:
            if len(words) != 2:
                raise ValueError
            x, y = float(words[0]), float(words[1])
        except ValueError:
            raise PathError(f"line {n}: expected `X Y` (metres): {raw.strip()!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise PathError(f"line {n}: not a finite number: {raw.strip()!r}")
        points.append((x, y))
    if not points:
        raise PathError("no waypoints: give one `X Y` line per waypoint")
    cap = max_waypoints()
    if len(points) > cap:
        raise PathError(f"{len(points)} waypoints: at most {cap}")
    return points


@dataclass(frozen=True)
class PathLimits:
    speed: float = 0.3        # cruise speed of the straights [m/s]
    accel: float = 0.5        # their acceleration [m/s^2]
    turn_rate: float = 1.5    # turn rate on the spot [rad/s]
    turn_accel: float = 3.0   # its angular acceleration [rad/s^2]


@dataclass(frozen=True)
class Gains:
    """Feedback gains of dwt::track: kx [1/s], ky [1/m^2], kth [1/s]; all 0 is pure
    feed-forward."""
    kx: float
    ky: float
    kth: float

    @classmethod
    def default(cls) -> "Gains":
        out = np.empty(3)
        _native.lib().dwt_path_default_gains(_ptr(out))
        return cls(*(float(x) for x in out))


@dataclass(frozen=True)
class Segment:
    turn: bool          # a turn on the spot (amplitude rad, signed) or a straight (m)
    waypoint: int       # index of the waypoint it faces or reaches
    t0: float
    duration: float
    amplitude: float


@dataclass(frozen=True)
class Track:
    """One step of the pose loop: the set-point, the pose in the path's frame, the segment
    (-1 outside the path)."""
    v5: float
    w5: float
    x: float
    y: float
    th: float
    segment: int


class WaypointPath:
    """A dwt::Path in the library (freed with the object)."""

    def __init__(self, waypoints: Sequence[Waypoint], limits: PathLimits = PathLimits()) -> None:
        lib = _native.lib()
        self._lib = lib
        xy = np.array(waypoints, dtype=float).reshape(-1)
        lim = np.array([limits.speed, limits.accel, limits.turn_rate, limits.turn_accel])
        status = ctypes.c_int(0)
        self._handle = lib.dwt_path_new(_ptr(xy), len(xy) // 2, _ptr(lim), ctypes.byref(status))
        if not self._handle:
            raise PathError(f"the library refused the path (dwt::Status {status.value}: a "
                            "limit must be > 0, a coordinate finite and not too large, "
                            f"1 to {max_waypoints()} waypoints, at least one away from "
                            "the start)")
        self.waypoints = [tuple(map(float, w)) for w in waypoints]
        self.duration = float(lib.dwt_path_duration(self._handle))
        out = np.empty(8)
        self.segments: List[Segment] = []
        for k in range(lib.dwt_path_segment_count(self._handle)):
            lib.dwt_path_segment(self._handle, k, _ptr(out))
            self.segments.append(Segment(bool(out[0]), int(out[1]), float(out[2]),
                                         float(out[3]), float(out[4])))
        self.end = tuple(float(x) for x in self.at([self.duration])[0, :2])

    def __del__(self) -> None:
        handle = getattr(self, "_handle", None)
        if handle:
            self._lib.dwt_path_free(handle)
            self._handle = None

    def at(self, t: Sequence[float]) -> np.ndarray:
        """The reference at times t: rows (x, y, th, v, w, dv, dw)."""
        ts = np.ascontiguousarray(t, dtype=float)
        out = np.empty((len(ts), 7))
        self._lib.dwt_path_at(self._handle, len(ts), _ptr(ts), _ptr(out), None)
        return out

    def track(self, t: float, origin: Sequence[float], pose: Sequence[float], gains: Gains,
              v_max: float, w_max: float) -> Track:
        """The set-point at path time t for the firmware's pose (x5, y5, th5), with `origin`
        the pose (x5, y5, th5) where the path began."""
        o, p = np.array(origin, dtype=float), np.array(pose, dtype=float)
        g = np.array([gains.kx, gains.ky, gains.kth])
        out = np.empty(5)
        seg = self._lib.dwt_path_track(self._handle, t, _ptr(o), _ptr(p), _ptr(g), v_max, w_max,
                                       _ptr(out))
        return Track(*(float(x) for x in out), segment=int(seg))


@dataclass
class PathFollower:
    """The pose loop of a drive: `step()` on every telemetry frame while driving gives the
    set-point, None once the drive is over (the path's time is up and the robot within
    END_TOLERANCE_M of its end, or END_GRACE_S later)."""
    path: WaypointPath
    v_max: float
    w_max: float
    gains: Gains = field(default_factory=Gains.default)
    origin: Optional[Tuple[float, float, float]] = None  # the first driving frame's pose
    last: Optional[Track] = None
    elapsed: float = 0.0
    arrived: bool = False

    def step(self, elapsed: float, x5: float, y5: float,
             th5: float) -> Optional[Tuple[float, float]]:
        if self.origin is None:
            self.origin = (x5, y5, th5)
        self.elapsed = elapsed
        self.last = self.path.track(elapsed, self.origin, (x5, y5, th5), self.gains, self.v_max,
                                    self.w_max)
        if elapsed >= self.path.duration:
            self.arrived = self.end_error() <= END_TOLERANCE_M
            if self.arrived or elapsed >= self.path.duration + END_GRACE_S:
                return None
        return self.last.v5, self.last.w5

    def end_error(self) -> float:
        """Distance [m] of the pose estimate from the path's end."""
        if self.last is None:
            return math.hypot(*self.path.end)
        return math.hypot(self.last.x - self.path.end[0], self.last.y - self.path.end[1])

    def progress(self) -> str:
        """For the status line: the segment, the waypoint it heads for, the course left."""
        n, k = len(self.path.segments), -1 if self.last is None else self.last.segment
        if k < 0:
            state = "start" if self.last is None or self.elapsed <= 0 else "end"
            return f"path {state} ({n} segments), {self.end_error():.2f} m from the end"
        seg = self.path.segments[k]
        wx, wy = self.path.waypoints[seg.waypoint]
        to_wp = math.hypot(wx - self.last.x, wy - self.last.y)
        later = sum(s.amplitude for s in self.path.segments[k + 1:] if not s.turn)
        return (f"segment {k + 1} of {n} ({'turn' if seg.turn else 'straight'} to waypoint "
                f"{seg.waypoint + 1}), {to_wp + later:.2f} m to go")
