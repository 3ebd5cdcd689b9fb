#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "dwt/path.h"

using namespace dwt;

namespace {

const double kPiD = 3.14159265358979323846;
const PathLimits kLimits = {0.3, 0.5, 1.5, 3.0};  // m/s, m/s^2, rad/s, rad/s^2

Path make(const std::vector<double>& xy, const PathLimits& lim = kLimits) {
  Path p;
  REQUIRE(p.configure(xy.data(), int(xy.size() / 2), lim) == Status::Ok);
  return p;
}

// A 1 m square to the left: straight ahead, then three left turns of 90 degrees.
const std::vector<double> kSquare = {1, 0, 1, 1, 0, 1, 0, 0};

double wrap(double a) { return std::atan2(std::sin(a), std::cos(a)); }

}  // namespace

TEST_CASE("segments: turns on the spot the short way, then straights of the waypoint distance") {
  const Path sq = make(kSquare);
  // The first waypoint is dead ahead: no turn before the first straight.
  REQUIRE(sq.segment_count() == 7);
  for (int k = 0; k < 7; ++k) {
    const PathSegment& s = sq.segment(k);
    CHECK(s.turn == (k % 2 == 1));
    CHECK(s.amplitude == doctest::Approx(s.turn ? kPiD / 2 : 1.0).epsilon(1e-12));
    CHECK(s.waypoint == (k + 1) / 2);
  }
  CHECK(sq.segment(6).start.th == doctest::Approx(3 * kPiD / 2));  // continuous: 270 deg

  // A right turn is negative; a target almost behind goes the short way, on either side.
  const Path right = make({1, 0, 1, -1});
  CHECK(right.segment(1).amplitude == doctest::Approx(-kPiD / 2));
  const Path back_left = make({1, 0, 0, 0.01});   // bearing pi - 0.01: left by pi - 0.01
  const Path back_right = make({1, 0, 0, -0.01});  // right by the same
  CHECK(back_left.segment(1).amplitude == doctest::Approx(kPiD - std::atan2(0.01, 1)));
  CHECK(back_right.segment(1).amplitude == doctest::Approx(-(kPiD - std::atan2(0.01, 1))));
  CHECK(back_left.segment(2).amplitude == doctest::Approx(std::hypot(1.0, 0.01)));

  // A repeated waypoint is skipped; a path whose waypoints all lie at the start has no
  // segment at all and is refused (nothing to drive), holding the start pose.
  const Path rep = make({1, 0, 1, 0, 2, 0});
  REQUIRE(rep.segment_count() == 2);
  CHECK(rep.segment(1).waypoint == 2);
  CHECK(rep.segment(1).amplitude == doctest::Approx(1.0));
  Path none;
  const double at_start[] = {0, 0, 0, 0};
  CHECK(none.configure(at_start, 2, kLimits) == Status::BadTrajectory);
  CHECK(none.segment_count() == 0);
  CHECK(none.duration() == 0);
  CHECK(none.at(1).pose.x == 0);
  // A 3-4-5 triangle: at (3, 4), heading +y, the start lies back at bearing atan2(-4, -3):
  // a left turn by the exterior angle pi - atan(3/4), then the 5 m hypotenuse.
  const Path tri = make({3, 0, 3, 4, 0, 0});
  REQUIRE(tri.segment_count() == 5);
  CHECK(tri.segment(3).amplitude == doctest::Approx(kPiD - std::atan2(3.0, 4.0)));
  CHECK(tri.segment(4).amplitude == doctest::Approx(5.0));
}

TEST_CASE("the reference is continuous, its twist is its pose's derivative, the limits hold") {
  const Path sq = make(kSquare);
  const double T = sq.duration(), h = 1e-4;
  double max_jump = 0, max_pose_err = 0, max_twist_err = 0;
  double max_v = 0, max_w = 0, max_dv = 0, max_dw = 0;
  for (double t = h; t < T - h; t += 7 * h) {
    const PathReference a = sq.at(t - h), b = sq.at(t), c = sq.at(t + h);
    max_jump = std::fmax(max_jump, std::hypot(c.pose.x - b.pose.x, c.pose.y - b.pose.y));
    max_jump = std::fmax(max_jump, std::fabs(c.pose.th - b.pose.th));
    // d(x, y)/dt = v (cos th, sin th), dth/dt = w; d(v, w)/dt = twist_dot.
    const double vx = (c.pose.x - a.pose.x) / (2 * h), vy = (c.pose.y - a.pose.y) / (2 * h);
    const double wth = (c.pose.th - a.pose.th) / (2 * h);
    max_pose_err = std::fmax(max_pose_err, std::fabs(vx - b.twist.a * std::cos(b.pose.th)));
    max_pose_err = std::fmax(max_pose_err, std::fabs(vy - b.twist.a * std::sin(b.pose.th)));
    max_pose_err = std::fmax(max_pose_err, std::fabs(wth - b.twist.b));
    max_twist_err = std::fmax(max_twist_err,
                              std::fabs((c.twist.a - a.twist.a) / (2 * h) - b.twist_dot.a));
    max_twist_err = std::fmax(max_twist_err,
                              std::fabs((c.twist.b - a.twist.b) / (2 * h) - b.twist_dot.b));
    max_v = std::fmax(max_v, std::fabs(b.twist.a));
    max_w = std::fmax(max_w, std::fabs(b.twist.b));
    max_dv = std::fmax(max_dv, std::fabs(b.twist_dot.a));
    max_dw = std::fmax(max_dw, std::fabs(b.twist_dot.b));
  }
  // At 1.5 rad/s (the fastest rate) h moves the pose by 1.5e-4: no step beyond that.
  CHECK(max_jump < 2e-4);
  CHECK(max_pose_err < 1e-6);
  CHECK(max_twist_err < 1e-4);
  // Each limit is respected, and the speeds are reached: a 1 m straight at 0.3 m/s and
  // 0.5 m/s^2 is speed-bound (35/16 x 1/0.3 = 7.29 s > sqrt(7.51 x 1/0.5) = 3.88 s), and
  // so is a 90-degree turn at 1.5 rad/s and 3 rad/s^2 (35/16 x 1.571/1.5 = 2.29 s >
  // sqrt(7.51 x 1.571/3) = 1.98 s), with max s' = 35/16 and max s'' = 84 sqrt(5)/25 = 7.51.
  CHECK(max_v <= 0.3 + 1e-12);
  CHECK(max_v > 0.3 * 0.999);
  CHECK(max_w <= 1.5 + 1e-12);
  CHECK(max_w > 1.5 * 0.999);
  CHECK(max_dv <= 0.5 + 1e-12);
  CHECK(max_dw <= 3.0 + 1e-12);
  // An acceleration-bound straight (5 m/s cruise is never reached in 1 m at 0.5 m/s^2)
  // peaks at the acceleration limit.
  const Path fast = make({1, 0}, {5.0, 0.5, 1.5, 3.0});
  double peak_dv = 0;
  for (double t = 0; t < fast.duration(); t += 1e-3)
    peak_dv = std::fmax(peak_dv, std::fabs(fast.at(t).twist_dot.a));
  CHECK(peak_dv == doctest::Approx(0.5).epsilon(1e-3));
}

TEST_CASE("the reference starts at the origin and ends, and stays, at the last waypoint") {
  const Path sq = make({1, 0, 1, 1, -0.5, 1.5});
  const PathReference start = sq.at(0), before = sq.at(-1);
  CHECK(start.pose.x == 0);
  CHECK(before.pose.th == 0);
  CHECK(before.twist.a == 0);
  for (double t : {sq.duration(), sq.duration() + 10.0}) {
    const PathReference e = sq.at(t);
    CHECK(e.pose.x == doctest::Approx(-0.5));
    CHECK(e.pose.y == doctest::Approx(1.5));
    // Along the last leg, (-1.5, 0.5) from (1, 1): the turn from pi/2 goes left.
    CHECK(e.pose.th == doctest::Approx(kPiD - std::atan2(0.5, 1.5)));
    CHECK(e.twist.a == 0);
    CHECK(e.twist.b == 0);
    CHECK(e.segment == -1);
  }
  // Just before the end the reference is already there (the time law's s(1) = 1).
  const PathReference late = sq.at(sq.duration() - 1e-6);
  CHECK(late.pose.x == doctest::Approx(-0.5).epsilon(1e-6));
  CHECK(late.segment == sq.segment_count() - 1);
}

TEST_CASE("refusals leave an empty path") {
  Path p = make(kSquare);
  const double nan = std::nan(""), inf = INFINITY;
  CHECK(p.configure(kSquare.data(), 0, kLimits) == Status::BadTrajectory);
  CHECK(p.segment_count() == 0);
  CHECK(p.duration() == 0);
  std::vector<double> many(2 * (Path::kMaxWaypoints + 1), 1.0);
  CHECK(p.configure(many.data(), Path::kMaxWaypoints + 1, kLimits) == Status::BadTrajectory);
  CHECK(p.configure(many.data(), Path::kMaxWaypoints, kLimits) == Status::Ok);
  const double bad_x[] = {1, 0, nan, 1}, bad_y[] = {1, inf};
  CHECK(p.configure(bad_x, 2, kLimits) == Status::BadTrajectory);
  CHECK(p.configure(bad_y, 1, kLimits) == Status::BadTrajectory);
  CHECK(p.configure(nullptr, 1, kLimits) == Status::BadTrajectory);
  // Finite, but the distance between them overflows: no NaN reference, a refusal.
  const double huge[] = {1e308, 0, -1e308, 0};
  CHECK(p.configure(huge, 2, kLimits) == Status::BadTrajectory);
  CHECK(p.segment_count() == 0);
  CHECK(p.at(1).pose.x == 0);
  for (int i = 0; i < 4; ++i)
    for (double bad : {0.0, -1.0, nan, inf}) {
      PathLimits lim = kLimits;
      (&lim.speed)[i] = bad;
      CHECK(p.configure(kSquare.data(), 4, lim) == Status::BadLimit);
      CHECK(p.segment_count() == 0);
    }
}

TEST_CASE("relative_pose: a pose in the frame of another") {
  // Origin at (1, 2) facing +y: a point 1 m further along +y is 1 m ahead, one at x = 0
  // is 1 m to the left.
  const PlanarPose o = {1, 2, kPiD / 2};
  const PlanarPose a = relative_pose(o, {1, 3, kPiD / 2});
  CHECK(a.x == doctest::Approx(1));
  CHECK(a.y == doctest::Approx(0).epsilon(1e-12));
  CHECK(a.th == doctest::Approx(0));
  const PlanarPose b = relative_pose(o, {0, 2, kPiD});
  CHECK(b.x == doctest::Approx(0).epsilon(1e-12));
  CHECK(b.y == doctest::Approx(1));
  CHECK(b.th == doctest::Approx(kPiD / 2));
}

namespace {

// A unicycle driven the way the host drives the robot: the set-point computed every 50 ms
// from the pose (held in between), followed by a first-order lag of rate rho = 10 1/s (the
// firmware's wheel-rate loop), integrated with 1 ms Euler steps. Returns the largest pose
// error (distance) from time `settle` on, and the end distance to the last waypoint.
struct Run {
  double worst_after = 0, worst_heading_after = 0, end_distance = 0;
};
Run drive(const Path& path, PlanarPose q, const PathGains& gains, double settle) {
  const double dt = 1e-3, period = 0.05, rho = 10;
  const Vec2 caps = {0.5, 2.5};
  double v = 0, w = 0;
  Vec2 sp = {0, 0};
  Run r;
  const int steps = int((path.duration() + 3) / dt);
  for (int i = 0; i <= steps; ++i) {
    const double t = i * dt;
    if (i % int(period / dt + 0.5) == 0) sp = track(path.at(t), q, gains, caps);
    if (t >= settle && t <= path.duration()) {
      const PathReference ref = path.at(t);
      r.worst_after = std::fmax(r.worst_after, std::hypot(ref.pose.x - q.x, ref.pose.y - q.y));
      r.worst_heading_after = std::fmax(r.worst_heading_after, std::fabs(wrap(ref.pose.th - q.th)));
    }
    v += rho * (sp.a - v) * dt;
    w += rho * (sp.b - w) * dt;
    q.x += v * std::cos(q.th) * dt;
    q.y += v * std::sin(q.th) * dt;
    q.th += w * dt;
  }
  const PathReference end = path.at(path.duration());
  r.end_distance = std::hypot(end.pose.x - q.x, end.pose.y - q.y);
  return r;
}

const double kDeg = kPiD / 180;

}  // namespace

TEST_CASE("the tracking law brings a unicycle onto the path and keeps it there") {
  const Path sq = make(kSquare);
  // 5 cm to the right of the start, heading 10 degrees off.
  const PlanarPose off = {0, -0.05, 10 * kDeg};
  const Run fb = drive(sq, off, kPathGains, 4.0);
  // After 4 s (four time constants of the slowest mode, 1 rad/s) the initial error has died
  // down, through three turns on the spot: what is left is the lag of the inner loop, 1/rho
  // = 0.1 s, which at 0.3 m/s is 3 cm of reference travel and at 1.5 rad/s 8.6 degrees of
  // reference turn; the feedback keeps the error below both.
  MESSAGE("feedback: worst error after 4 s " << fb.worst_after << " m, heading "
                                              << fb.worst_heading_after / kDeg
                                              << " deg, end " << fb.end_distance << " m");
  CHECK(fb.worst_after < 0.03);
  CHECK(fb.worst_heading_after < 1.5 / 10);
  CHECK(fb.end_distance < 0.005);
  // Pure feed-forward keeps the initial error: the robot drives the square turned by 10
  // degrees about its own start, so the first 1 m leg ends sin(10 deg) = 17 cm off to the
  // side, and the end (the square closes) is the start's 5 cm off. The lag leaves that to
  // 1 mm (2 %; scale(0): Approx's default adds 1 to the scale, a 42 % band here): the
  // twist and its derivative vanish at each segment's end. A turn rate 0.5 % off leaves 6 cm.
  const Run ff = drive(sq, off, {0, 0, 0}, 4.0);
  MESSAGE("feed-forward: worst error after 4 s " << ff.worst_after << " m, end "
                                                 << ff.end_distance << " m");
  CHECK(ff.worst_after > 0.1);
  CHECK(ff.end_distance == doctest::Approx(0.05).epsilon(0.02).scale(0));
}

TEST_CASE("the heading feedback acts during a turn on the spot") {
  // One waypoint straight to the left: a 90-degree turn (v_r = 0 throughout), then 1 m.
  const Path left = make({0, 1});
  const double turn_end = left.segment(0).duration;
  const PlanarPose off = {0, 0, -10 * kDeg};
  // With Kanayama's heading term (k v_r sin e) the turn would carry the 10 degrees over;
  // with kth the heading error from the turn's end on is down to half of it.
  const Path turn_only = make({0, 1});
  const Run fb = drive(turn_only, off, kPathGains, turn_end);
  MESSAGE("heading error from the end of the turn on: " << fb.worst_heading_after / kDeg
                                                        << " deg");
  CHECK(fb.worst_heading_after < 5 * kDeg);
  const Run no_kth = drive(turn_only, off, {kPathGains.kx, kPathGains.ky, 0}, turn_end);
  CHECK(no_kth.worst_heading_after > 8 * kDeg);
}
