// Waypoint path following (beyond the report: its §5 asks for "complex trajectories with
// obstacle patterns"). A path is a list of waypoints in the frame of the robot's pose at
// the start (x ahead, y to the left, heading 0 along x); for each waypoint the planet-
// carrier turns on the spot to face it, then drives straight to it, each segment with the
// 4-5-6-7 time law of trajectory.h. `track` is the pose-tracking law that the host closes
// on the firmware's pose estimate: a unicycle law in the style of Kanayama et al. (1990).
// Pure C++ (no Arduino headers); the firmware does not use it, the host does.
#pragma once
#include "params.h"

namespace dwt {

// Planar pose of the planet-carrier: x, y [m], heading th [rad], continuous (counts turns).
struct PlanarPose {
  real x, y, th;
};

// Limits of the time laws: cruise speed [m/s] and acceleration [m/s^2] of the straights,
// turn rate [rad/s] and angular acceleration [rad/s^2] of the turns. Each > 0, finite.
struct PathLimits {
  real speed, accel, turn_rate, turn_accel;
};

// One segment: a turn on the spot by `amplitude` rad (signed: > 0 to the left) or a
// straight of `amplitude` m (> 0), from `start`, over [t0, t0 + duration], ending at
// waypoint number `waypoint` (the turn faces it, the straight reaches it).
struct PathSegment {
  bool turn;
  uint8_t waypoint;
  real t0, duration, amplitude;
  PlanarPose start;
};

// The reference at one time: pose, twist (v, w) and its derivative, the segment it is in
// (-1 before the start and after the end, where the twist is 0).
struct PathReference {
  PlanarPose pose;
  Vec2 twist;      // (v [m/s], w [rad/s])
  Vec2 twist_dot;  // (dv/dt, dw/dt)
  int16_t segment;
};

class Path {
 public:
  static const uint8_t kMaxWaypoints = 64;
  static const uint8_t kMaxSegments = 2 * kMaxWaypoints;
  // A turn smaller than this is left out (the straight's own heading is the exact bearing:
  // the reference heading then steps by less than 1 mrad, far below what the robot can
  // resolve), and so is a waypoint closer than kMinLength to the one before (a repeat).
  static constexpr real kMinTurn = real(1e-3);     // rad
  static constexpr real kMinLength = real(1e-4);   // m

  // n waypoints, xy = x0, y0, x1, y1, ... Refuses n < 1 or n > kMaxWaypoints, a
  // non-finite coordinate or one so large that a length or the duration overflows, or
  // waypoints that all lie at the start (no segment) (BadTrajectory) and a limit that is
  // not > 0 and finite
  // (BadLimit); a refused path is empty (the start pose held).
  Status configure(const real* xy, int n, const PathLimits& limits);
  // t < 0 holds the start pose, t >= duration() the last one, both with zero twist.
  PathReference at(real t) const;
  real duration() const { return duration_; }
  int segment_count() const { return count_; }
  const PathSegment& segment(int k) const { return seg_[k]; }

 private:
  PathSegment seg_[kMaxSegments];
  uint8_t count_ = 0;
  real duration_ = 0;
  PlanarPose end_ = {0, 0, 0};

  void add(bool turn, uint8_t waypoint, real amplitude, const PlanarPose& start, real duration);
};

// The pose p expressed in the frame of `origin` (both in one world frame).
PlanarPose relative_pose(const PlanarPose& origin, const PlanarPose& p);

// Feedback gains of `track`: kx [1/s] along the robot's axis, ky [1/m^2] across it
// (multiplied by the reference speed, as in Kanayama's law), kth [1/s] on the heading
// (not multiplied by the speed: it also acts during a turn on the spot). All 0: pure
// feed-forward.
struct PathGains {
  real kx, ky, kth;
};
// The default gains and why (docs/design.md): the host closes this loop on one telemetry
// frame per 50 ms step plus the serial latency, around the firmware's wheel-rate loop of
// bandwidth rho = 10 1/s, so the outer loop has to stay several times slower than both.
// Along the axis, e_x decays at kx = 1.5 1/s. Across a straight at speed v the
// linearized error obeys e_y'' + kth e_y' + ky v^2 e_y = 0: with ky = 10 1/m^2 and
// kth = 2 1/s it is critically damped at v = 0.32 m/s (natural frequency 1 rad/s) and
// still damped 0.63 at 0.5 m/s (1.6 rad/s). On the spot the heading error decays at kth.
constexpr PathGains kPathGains = {real(1.5), real(10), real(2)};

// The planet-carrier's set-point (v5, w5) that makes the estimated pose `est` follow the
// reference `ref` (both in the path's frame). With the error in the robot's frame,
//   e_x = cos th (x_r - x) + sin th (y_r - y),  e_y = -sin th (x_r - x) + cos th (y_r - y),
//   e_th = th_r - th (wrapped to [-pi, pi]),
//   v = v_r cos e_th + kx e_x,   w = w_r + ky v_r e_y + kth sin e_th,
// Kanayama's law except for the heading term, which his law multiplies by v_r. The
// Lyapunov function V = (e_x^2 + e_y^2)/2 + (1 - cos e_th)/ky still decreases:
// dV/dt = -kx e_x^2 - (kth/ky) sin^2 e_th (for ky > 0). v and w are clamped to
// limits = (|v| max, |w| max), each on its own.
Vec2 track(const PathReference& ref, const PlanarPose& est, const PathGains& k, Vec2 limits);

}  // namespace dwt
