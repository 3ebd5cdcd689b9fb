#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>


#include <cmath>

#include "dwt/kinematics.h"
#include "dwt/trajectory.h"

using namespace dwt;

namespace {

Trajectory make(TrajectoryKind kind) {
  Trajectory t;
  REQUIRE(t.configure(default_spec(kind)) == Status::Ok);
  return t;
}

struct Sweep {
  double max_v = 0, max_w = 0, max_dv = 0, max_dw = 0;  // |y_d| and |yd_dot| maxima
  double max_jump = 0;                                   // largest |y_d(t + h) - y_d(t)|
  double max_deriv_error = 0;  // |yd_dot - central difference of y_d| / scale
  Pose end;                    // reference pose integrated from y_d (Fig. 22 start)
};

// Samples y_d every h over [0, T], integrates the reference pose with the midpoint sample.
Sweep sweep(const Trajectory& tr, double h, double deriv_scale) {
  Sweep s;
  const double T = tr.duration();
  const int n = int(std::ceil(T / h));
  Reference prev = tr.at(0);
  for (int i = 1; i <= n; ++i) {
    const double t = std::fmin(i * h, T);
    const Reference r = tr.at(t);
    s.max_v = std::fmax(s.max_v, std::fabs(r.yd.a));
    s.max_w = std::fmax(s.max_w, std::fabs(r.yd.b));
    s.max_dv = std::fmax(s.max_dv, std::fabs(r.yd_dot.a));
    s.max_dw = std::fmax(s.max_dw, std::fabs(r.yd_dot.b));
    s.max_jump = std::fmax(s.max_jump, std::fabs(r.yd.a - prev.yd.a));
    s.max_jump = std::fmax(s.max_jump, std::fabs(r.yd.b - prev.yd.b));
    if (t > 1e-3 && t < T - 1e-3) {
      const double e = 1e-6;
      const Reference lo = tr.at(t - e), hi = tr.at(t + e);
      const double dv = (hi.yd.a - lo.yd.a) / (2 * e), dw = (hi.yd.b - lo.yd.b) / (2 * e);
      s.max_deriv_error = std::fmax(s.max_deriv_error, std::fabs(dv - r.yd_dot.a) / deriv_scale);
      s.max_deriv_error = std::fmax(s.max_deriv_error, std::fabs(dw - r.yd_dot.b) / deriv_scale);
    }
    const double dt = t - (i - 1) * h;
    integrate_carrier(s.end, tr.at(t - 0.5 * dt).yd, dt);
    prev = r;
  }
  return s;
}

void at_rest_at_both_ends(const Trajectory& tr) {
  for (double t : {0.0, tr.duration()}) {
    const Reference r = tr.at(t);
    CHECK(std::fabs(r.yd.a) < 1e-12);
    CHECK(std::fabs(r.yd.b) < 1e-12);
    CHECK(std::fabs(r.yd_dot.a) < 1e-9);
    CHECK(std::fabs(r.yd_dot.b) < 1e-9);
  }
  const Reference after = tr.at(tr.duration() + 0.1), before = tr.at(-0.1);
  CHECK(after.yd.a == 0);
  CHECK(after.yd.b == 0);
  CHECK(before.yd.a == 0);
  CHECK(before.yd.b == 0);
}

}  // namespace

TEST_CASE("4-5-6-7 polynomial: s(0)=0, s(1)=1, peaks 35/16 and 84 sqrt5/25") {
  CHECK(poly4567(0) == 0);
  CHECK(poly4567(1) == doctest::Approx(1));
  CHECK(poly4567_d1(0.5) == doctest::Approx(35.0 / 16));
  CHECK(poly4567_d2((5 - std::sqrt(5.0)) / 10) == doctest::Approx(84 * std::sqrt(5.0) / 25));
  for (double u = 0.01; u < 1; u += 0.01) {
    const double e = 1e-6;
    CHECK(poly4567_d1(u) == doctest::Approx((poly4567(u + e) - poly4567(u - e)) / (2 * e)));
    CHECK(poly4567_d2(u) ==
          doctest::Approx((poly4567_d1(u + e) - poly4567_d1(u - e)) / (2 * e)).epsilon(1e-6));
  }
}

TEST_CASE("durations") {
  const double straight = make(TrajectoryKind::Straight).duration();
  const double rotation = make(TrajectoryKind::Rotation).duration();
  const double circle = make(TrajectoryKind::Circle).duration();
  MESSAGE("T step " << make(TrajectoryKind::Step).duration() << " s, straight " << straight
                    << " s, rotation " << rotation << " s, circle " << circle << " s, parking "
                    << make(TrajectoryKind::Parking).duration() << " s");
  CHECK(make(TrajectoryKind::Step).duration() == doctest::Approx(2.0));
  CHECK(straight == doctest::Approx(35.0 / 16 * 2.0 / 1.0));            // velocity-bound
  CHECK(rotation == doctest::Approx(35.0 / 16 * 2 * M_PI / 5.0));       // velocity-bound
  CHECK(circle == doctest::Approx(35.0 / 16 * 2 * M_PI * 0.5 / 0.8));   // velocity-bound
  CHECK(make(TrajectoryKind::Parking).duration() == doctest::Approx(4.0));
  // The acceleration bound decides when it is the tighter one.
  CHECK(poly4567_duration(2.0, 10.0, 3.0) == doctest::Approx(std::sqrt(84 * std::sqrt(5.0) / 25 * 2 / 3)));
}

TEST_CASE("step: v_max from t = 0 until the amplitude is covered, then 0") {
  const Trajectory tr = make(TrajectoryKind::Step);
  CHECK(tr.at(0).yd.a == doctest::Approx(1.0));
  CHECK(tr.at(1.999).yd.a == doctest::Approx(1.0));
  CHECK(tr.at(2.0).yd.a == 0);
  CHECK(tr.at(2.5).yd.a == 0);
  CHECK(tr.at(1.0).yd.b == 0);
  Pose p;
  for (int i = 0; i < 3000; ++i) integrate_carrier(p, tr.at(i * 1e-3 + 0.5e-3).yd, 1e-3);
  CHECK(p.y5 == doctest::Approx(2.0).epsilon(1e-9));
  CHECK(std::fabs(p.x5) < 1e-12);
}

TEST_CASE("straight: continuous, at rest at the ends, 1 m/s and 3 m/s^2 respected, 2 m") {
  const Trajectory tr = make(TrajectoryKind::Straight);
  at_rest_at_both_ends(tr);
  const Sweep s = sweep(tr, 1e-4, 3.0);
  CHECK(s.max_jump < 3.0 * 1e-4 * 1.01);
  CHECK(s.max_v <= 1.0 + 1e-12);
  CHECK(s.max_v >= 0.99);  // the velocity limit binds
  CHECK(s.max_dv <= 3.0);
  CHECK(s.max_w == 0);
  CHECK(s.max_deriv_error < 1e-6);
  CHECK(s.end.y5 == doctest::Approx(2.0).epsilon(1e-9));
  CHECK(std::fabs(s.end.x5) < 1e-9);
}

TEST_CASE("rotation: on the spot, 5 rad/s and 10 rad/s^2 respected, 2 pi") {
  const Trajectory tr = make(TrajectoryKind::Rotation);
  at_rest_at_both_ends(tr);
  const Sweep s = sweep(tr, 1e-4, 10.0);
  CHECK(s.max_jump < 10.0 * 1e-4 * 1.01);
  CHECK(s.max_w <= 5.0 + 1e-12);
  CHECK(s.max_w >= 5.0 * 0.99);
  CHECK(s.max_dw <= 10.0);
  CHECK(s.max_v == 0);
  CHECK(s.max_deriv_error < 1e-6);
  CHECK(s.end.th5 == doctest::Approx(M_PI / 2 + 2 * M_PI).epsilon(1e-9));
  CHECK(std::fabs(s.end.x5) + std::fabs(s.end.y5) < 1e-12);
}

TEST_CASE("circle: left circle, 0.8 m/s and 3 m/s^2 respected, closes within 1 mm") {
  const Trajectory tr = make(TrajectoryKind::Circle);
  at_rest_at_both_ends(tr);
  const Sweep s = sweep(tr, 1e-4, 3.0);
  CHECK(s.max_jump < 3.0 * 1e-4 * 1.01);
  CHECK(s.max_v <= 0.8 + 1e-12);
  CHECK(s.max_v >= 0.8 * 0.99);
  CHECK(s.max_dv <= 3.0);  // tangential; not binding here
  CHECK(s.max_w == doctest::Approx(s.max_v / 0.5));
  CHECK(s.max_deriv_error < 1e-6);
  CHECK(std::hypot(s.end.x5, s.end.y5) < 1e-3);
  CHECK(s.end.th5 == doctest::Approx(M_PI / 2 + 2 * M_PI).epsilon(1e-9));
  // A left circle from heading pi/2 goes through x = -2R at half time.
  Pose p;
  const int n = 40000;
  const double h = tr.duration() / 2 / n;
  for (int i = 0; i < n; ++i) integrate_carrier(p, tr.at((i + 0.5) * h).yd, h);
  CHECK(p.x5 == doctest::Approx(-1.0).epsilon(1e-6));
  CHECK(std::fabs(p.y5) < 1e-6);
}

TEST_CASE("parking: cycloidal S path to (dx, dy) with heading pi/2 at both ends") {
  const Trajectory tr = make(TrajectoryKind::Parking);
  at_rest_at_both_ends(tr);
  const Sweep s = sweep(tr, 1e-4, 1.0);
  MESSAGE("parking max v5 " << s.max_v << " m/s, max w5 " << s.max_w << " rad/s, max dv5 "
                            << s.max_dv << " m/s^2, max dw5 " << s.max_dw << " rad/s^2");
  CHECK(s.max_jump < 1e-3);
  CHECK(s.max_deriv_error < 1e-5);
  CHECK(s.end.x5 == doctest::Approx(1.0).epsilon(1e-3).scale(1));
  CHECK(std::fabs(s.end.x5 - 1.0) < 1e-3);
  CHECK(std::fabs(s.end.y5 - 1.0) < 1e-3);
  CHECK(std::fabs(s.end.th5 - M_PI / 2) < 1e-3);
  // Halfway the path crosses (dx/2, dy/2), heading away from +y towards +x.
  Pose p;
  for (double t = 0; t < 2.0 - 1e-12; t += 1e-4) integrate_carrier(p, tr.at(t + 0.5e-4).yd, 1e-4);
  CHECK(std::fabs(p.x5 - 0.5) < 1e-3);
  CHECK(std::fabs(p.y5 - 0.5) < 1e-3);
  CHECK(p.th5 < M_PI / 2);
  // Mirrored (dx < 0) parks to the left.
  TrajectorySpec left = default_spec(TrajectoryKind::Parking);
  left.dx = -0.5;
  Trajectory tl;
  REQUIRE(tl.configure(left) == Status::Ok);
  const Sweep sl = sweep(tl, 1e-4, 1.0);
  CHECK(std::fabs(sl.end.x5 + 0.5) < 1e-3);
  CHECK(std::fabs(sl.end.y5 - 1.0) < 1e-3);
}

TEST_CASE("configure refuses non-positive parameters and unknown kinds") {
  Trajectory t;
  TrajectorySpec s = default_spec(TrajectoryKind::Straight);
  s.a_max = 0;
  CHECK(t.configure(s) == Status::BadTrajectory);
  CHECK(t.kind() == TrajectoryKind::None);
  CHECK(t.at(1.0).yd.a == 0);
  s = default_spec(TrajectoryKind::Circle);
  s.radius = -1;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s = default_spec(TrajectoryKind::Step);
  s.v_max = 0;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s = default_spec(TrajectoryKind::Rotation);
  s.amplitude = NAN;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s = default_spec(TrajectoryKind::Parking);
  s.duration = 0;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s = default_spec(TrajectoryKind::Parking);
  s.dy = 0;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s.kind = static_cast<TrajectoryKind>(9);
  CHECK(t.configure(s) == Status::BadTrajectory);
  // An infinite parameter would give NaN references (inf * 0): refused like a bad one.
  s = default_spec(TrajectoryKind::Straight);
  s.amplitude = INFINITY;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s = default_spec(TrajectoryKind::Circle);
  s.v_max = INFINITY;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s = default_spec(TrajectoryKind::Parking);
  s.dx = -INFINITY;
  CHECK(t.configure(s) == Status::BadTrajectory);
  s = default_spec(TrajectoryKind::Parking);
  s.dx = -1;  // to the left: finite, of either sign
  CHECK(t.configure(s) == Status::Ok);
  CHECK(t.configure(default_spec(TrajectoryKind::None)) == Status::Ok);
  CHECK(t.duration() == 0);
}

// The firmware keeps its trajectories configured by the compiler: the constexpr constructor
// must give what configure() gives at run time, member for member, for all five.
constexpr Trajectory kCompiled[5] = {
    Trajectory(default_spec(TrajectoryKind::Step)), Trajectory(default_spec(TrajectoryKind::Straight)),
    Trajectory(default_spec(TrajectoryKind::Rotation)), Trajectory(default_spec(TrajectoryKind::Circle)),
    Trajectory(default_spec(TrajectoryKind::Parking))};
static_assert(kCompiled[1].duration() == 35.0 / 16 * 2.0, "B.2: the velocity limit binds");

TEST_CASE("a trajectory configured at compile time equals the run-time one") {
  for (int k = 1; k <= 5; ++k) {
    CAPTURE(k);
    Trajectory t;
    REQUIRE(t.configure(default_spec(TrajectoryKind(k))) == Status::Ok);
    CHECK(t == kCompiled[k - 1]);
    for (double time = 0; time <= t.duration(); time += 0.037) {
      const Reference a = t.at(time), b = kCompiled[k - 1].at(time);
      CHECK(a.yd.a == b.yd.a);
      CHECK(a.yd_dot.b == b.yd_dot.b);
    }
  }
}
