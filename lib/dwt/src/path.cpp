// Waypoint paths: turn-then-straight segments on the 4-5-6-7 time law, and the tracking law.
#include "dwt/path.h"

#include "dwt/trajectory.h"

namespace dwt {

namespace {

bool positive_finite(real x) { return x > 0 && __builtin_isfinite(x); }

// An angle brought to [-pi, pi]: the short way round.
real wrap_angle(real a) { return real(atan2(sin(a), cos(a))); }

}  // namespace

void Path::add(bool turn, uint8_t waypoint, real amplitude, const PlanarPose& start,
               real duration) {
  PathSegment& s = seg_[count_++];
  s.turn = turn;
  s.waypoint = waypoint;
  s.t0 = duration_;
  s.duration = duration;
  s.amplitude = amplitude;
  s.start = start;
  duration_ += duration;
}

Status Path::configure(const real* xy, int n, const PathLimits& lim) {
  count_ = 0;
  duration_ = 0;
  end_ = {0, 0, 0};
  if (!positive_finite(lim.speed) || !positive_finite(lim.accel) ||
      !positive_finite(lim.turn_rate) || !positive_finite(lim.turn_accel))
    return Status::BadLimit;
  if (xy == nullptr || n < 1 || n > kMaxWaypoints) return Status::BadTrajectory;
  for (int i = 0; i < 2 * n; ++i)
    if (!__builtin_isfinite(xy[i])) return Status::BadTrajectory;

  PlanarPose at = {0, 0, 0};  // where the robot is once the segments so far are done
  for (int i = 0; i < n; ++i) {
    const real dx = xy[2 * i] - at.x, dy = xy[2 * i + 1] - at.y;
    const real length = real(sqrt(dx * dx + dy * dy));
    if (length < kMinLength) continue;  // a repeat of the last waypoint
    const real bearing = real(atan2(dy, dx));
    const real turn = wrap_angle(bearing - at.th);
    if (abs_of(turn) >= kMinTurn) {
      add(true, uint8_t(i), turn, at, poly4567_duration(abs_of(turn), lim.turn_rate,
                                                        lim.turn_accel));
      at.th += turn;
    }
    // The straight runs along the exact bearing, kept continuous with the turns' sum.
    at.th += wrap_angle(bearing - at.th);
    add(false, uint8_t(i), length, at, poly4567_duration(length, lim.speed, lim.accel));
    at.x = xy[2 * i];
    at.y = xy[2 * i + 1];
  }
  // Coordinates (or limits) near the float range's end overflow a length or the time:
  // refused, or at() would return NaN. So is a path with no segment at all (every
  // waypoint at the start): there is nothing to drive.
  if (!__builtin_isfinite(duration_) || count_ == 0) {
    count_ = 0;
    duration_ = 0;
    return Status::BadTrajectory;
  }
  end_ = at;
  return Status::Ok;
}

PathReference Path::at(real t) const {
  PathReference r = {end_, {0, 0}, {0, 0}, -1};
  if (count_ == 0 || !(t < duration_)) return r;  // also NaN: the end held
  if (t < 0) {
    r.pose = seg_[0].start;
    return r;
  }
  int k = count_ - 1;
  while (k > 0 && t < seg_[k].t0) --k;
  const PathSegment& s = seg_[k];
  const real inv_t = 1 / s.duration;
  const real u = (t - s.t0) * inv_t;
  const real dist = s.amplitude * poly4567(u);
  const real rate = s.amplitude * poly4567_d1(u) * inv_t;
  const real accel = s.amplitude * poly4567_d2(u) * inv_t * inv_t;
  r.pose = s.start;
  r.segment = int16_t(k);
  if (s.turn) {
    r.pose.th += dist;
    r.twist = {0, rate};
    r.twist_dot = {0, accel};
  } else {
    r.pose.x += dist * real(cos(s.start.th));
    r.pose.y += dist * real(sin(s.start.th));
    r.twist = {rate, 0};
    r.twist_dot = {accel, 0};
  }
  return r;
}

PlanarPose relative_pose(const PlanarPose& o, const PlanarPose& p) {
  const real c = real(cos(o.th)), s = real(sin(o.th));
  const real dx = p.x - o.x, dy = p.y - o.y;
  return {c * dx + s * dy, -s * dx + c * dy, p.th - o.th};
}

Vec2 track(const PathReference& ref, const PlanarPose& est, const PathGains& k, Vec2 limits) {
  const real c = real(cos(est.th)), s = real(sin(est.th));
  const real dx = ref.pose.x - est.x, dy = ref.pose.y - est.y;
  const real ex = c * dx + s * dy, ey = -s * dx + c * dy;
  const real eth = wrap_angle(ref.pose.th - est.th);
  const real vr = ref.twist.a;
  const real v = vr * real(cos(eth)) + k.kx * ex;
  const real w = ref.twist.b + k.ky * vr * ey + k.kth * real(sin(eth));
  return {clamp_abs(v, limits.a), clamp_abs(w, limits.b)};
}

}  // namespace dwt
