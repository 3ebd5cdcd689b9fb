#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "../unequal_gears.h"
#include "dwt/kinematics.h"
#include "dwt/validate.h"

using namespace dwt;

TEST_CASE("H H^-1 = identity, and H is eq. 114") {
  const Geometry g;
  const Mat2 h = output_matrix(g), hi = output_matrix_inverse(g);
  CHECK(h.m11 == doctest::Approx(0.02));
  CHECK(h.m12 == doctest::Approx(0.02));
  CHECK(h.m21 == doctest::Approx(-0.2));
  CHECK(h.m22 == doctest::Approx(0.2));
  for (const Mat2& m : {h * hi, hi * h}) {
    CHECK(m.m11 == doctest::Approx(1));
    CHECK(m.m12 == doctest::Approx(0).epsilon(1e-15));
    CHECK(m.m21 == doctest::Approx(0).epsilon(1e-15));
    CHECK(m.m22 == doctest::Approx(1));
  }
  const GeometryRatios k(g);
  const Vec2 y = k.output({10, 30}), x = k.wheel_rates(y);
  CHECK(y.a == doctest::Approx(0.8));  // v5 = r/2 (thd1 + thd2), eq. 7
  CHECK(y.b == doctest::Approx(4.0));  // w5 = r/l5 (thd2 - thd1), eq. 8
  CHECK(x.a == doctest::Approx(10));
  CHECK(x.b == doctest::Approx(30));
}

TEST_CASE("v6, w6 (eqs. 13-14) and alpha_dot (eq. 103)") {
  const Geometry g;
  const double a = 0.4;
  const Vec2 thd = {12, 18};
  const Vec2 t6 = chassis_twist(g, std::sin(a), std::cos(a), thd);
  CHECK(t6.a == doctest::Approx(0.02 * std::cos(a) * 30));
  CHECK(t6.b == doctest::Approx(0.04 / (2 * 0.172) * std::sin(a) * 30));
  // alpha_dot = w5 - w6 (eq. 103)
  CHECK(alpha_rate(g, std::sin(a), thd) == doctest::Approx(0.2 * 6 - t6.b));
}

TEST_CASE("chassis pose follows eq. 15") {
  const Geometry g;
  Pose p;
  p.x5 = 1;
  p.y5 = 2;
  p.th5 = 0.5;
  p.alpha = 0.2;
  const ChassisPose c = chassis_pose(g, p);
  CHECK(c.th6 == doctest::Approx(0.3));
  CHECK(c.x6 == doctest::Approx(1 - 0.172 * std::cos(0.3)));
  CHECK(c.y6 == doctest::Approx(2 - 0.172 * std::sin(0.3)));
}

TEST_CASE("motor speeds: eqs. 41 and 72, and the round trip at any alpha") {
  const Params p;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> angle(-M_PI, M_PI), rate(-25, 25);
  for (int i = 0; i < 200; ++i) {
    const double a = angle(rng);
    const Vec2 thd = {rate(rng), rate(rng)};
    const Vec2 wm = motor_speeds(p, std::sin(a), thd);
    // eq. 41 / 72 with every N = 1 (the report's 1:1 DWT)
    const double alpha_dot = alpha_rate(p.geometry, std::sin(a), thd);
    CHECK(wm.a == doctest::Approx(-thd.a - alpha_dot));
    CHECK(wm.b == doctest::Approx(thd.b - alpha_dot));
    const Vec2 back = wheel_rates(p, std::sin(a), wm);
    CHECK(back.a == doctest::Approx(thd.a).epsilon(1e-12));
    CHECK(back.b == doctest::Approx(thd.b).epsilon(1e-12));
    // The matrix form agrees, and its determinant is the constant 2 r/l5 - 1.
    const Mat2 m = motor_speed_matrix(p, std::sin(a));
    const Vec2 wm2 = m * thd;
    CHECK(wm2.a == doctest::Approx(wm.a));
    CHECK(det(m) == doctest::Approx(-0.6));
  }
}

TEST_CASE("motor speeds with unequal gear trains: round trip through the folded MotorMap") {
  const Params p = unequal_gears();
  REQUIRE(validate(p) == Status::Ok);
  MotorMap rotor;
  rotor.configure(p, p.gears.gearhead);
  CHECK(rotor.det_ratio != 0);  // det M now depends on alpha
  for (double a : {-2.0, -0.5, 0.0, 0.9, 2.8}) {
    const Vec2 thd = {7, -13};
    const Vec2 wm = motor_speed_matrix(p, std::sin(a)) * thd;
    const double alpha_dot = alpha_rate(p.geometry, std::sin(a), thd);
    CHECK(wm.a == doctest::Approx(-thd.a / p.gears.n1() - alpha_dot / p.gears.n911));
    CHECK(wm.b == doctest::Approx(thd.b / p.gears.n2() - alpha_dot / p.gears.n1012));
    const Vec2 phid = rotor.motor_speeds(std::sin(a), thd);
    CHECK(phid.a == doctest::Approx(p.gears.gearhead * wm.a));
    CHECK(phid.b == doctest::Approx(p.gears.gearhead * wm.b));
    const Vec2 back = rotor.wheel_rates(std::sin(a), phid);
    CHECK(back.a == doctest::Approx(thd.a).epsilon(1e-12));
    CHECK(back.b == doctest::Approx(thd.b).epsilon(1e-12));
  }
}

TEST_CASE("torques: eqs. 91-92 and back") {
  Params p;
  p.gears.n911 = 2;
  const Vec2 tm = motor_torques(p.gears, {0.1, 0.05});
  CHECK(tm.a == doctest::Approx(-0.05));  // tau1 = -N1 tau'1: opposite sign
  CHECK(tm.b == doctest::Approx(0.05));
  const Vec2 tw = wheel_torques(p.gears, tm);
  CHECK(tw.a == doctest::Approx(0.1));
  CHECK(tw.b == doctest::Approx(0.05));
}

namespace {
// Reference integration of eqs. 9 and 103 with small Euler steps.
Pose fine_integration(const Geometry& g, Pose p, Vec2 thd, double dt) {
  const int n = 200000;
  const double h = dt / n;
  for (int i = 0; i < n; ++i) {
    const double v = 0.02 * (thd.a + thd.b), w = 0.2 * (thd.b - thd.a);
    const double th_mid = p.th5 + 0.5 * h * w;
    p.x5 += h * v * std::cos(th_mid);
    p.y5 += h * v * std::sin(th_mid);
    p.th5 += h * w;
    const double a_mid = p.alpha + 0.5 * h * alpha_rate(g, std::sin(p.alpha), thd);
    p.alpha += h * alpha_rate(g, std::sin(a_mid), thd);
  }
  return p;
}
}  // namespace

TEST_CASE("integrate_pose over one 50 ms step: carrier exact, alpha second order") {
  const Geometry g;
  // The last two turn faster than 10 rad/s: h = w5 dt / 2 >= 0.25 takes the direct chord.
  const Vec2 cases[] = {{25, 25}, {10, 24}, {-12.5, 12.5}, {20, 16}, {5, -25}, {-23, 27}, {25, -20}};
  for (const Vec2& thd : cases) {
    Pose start;
    start.alpha = 0.3;
    Pose p = start;
    integrate_pose(g, p, thd, 0.05);
    const Pose want = fine_integration(g, start, thd, 0.05);
    CAPTURE(thd.a);
    CAPTURE(thd.b);
    CHECK(p.x5 == doctest::Approx(want.x5).epsilon(1e-9).scale(1));
    CHECK(p.y5 == doctest::Approx(want.y5).epsilon(1e-9).scale(1));
    CHECK(p.th5 == doctest::Approx(want.th5).epsilon(1e-9));
    CHECK(std::fabs(p.alpha - want.alpha) < 2e-3);  // 0.05 s is ~1/3 of the alpha time constant
  }
}

TEST_CASE("integrate_carrier: a full turn on a circle comes back") {
  Pose p;
  const double w = 1.6, v = 0.8, T = 2 * M_PI / w;
  const int n = 100;
  for (int i = 0; i < n; ++i) integrate_carrier(p, {v, w}, T / n);
  CHECK(std::fabs(p.x5) < 1e-12);
  CHECK(std::fabs(p.y5) < 1e-12);
  CHECK(p.th5 == doctest::Approx(M_PI / 2 + 2 * M_PI));
}

TEST_CASE("advance_carrier keeps sin/cos of th5 with the angle over many steps") {
  Pose p;
  SinCos heading = sincos_of(p.th5);
  for (int i = 0; i < 20000; ++i) advance_carrier(p, heading, {0.3, 4.0 * std::sin(i * 0.01)}, 0.05);
  CHECK(heading.s == doctest::Approx(std::sin(p.th5)).epsilon(1e-12));
  CHECK(heading.c == doctest::Approx(std::cos(p.th5)).epsilon(1e-12));
}

TEST_CASE("validate refuses each bad parameter kind, and accepts the defaults") {
  CHECK(validate(Params()) == Status::Ok);
  auto with = [](auto change) {
    Params p;
    change(p);
    return validate(p);
  };
  CHECK(with([](Params& p) { p.geometry.r = 0; }) == Status::BadGeometry);
  CHECK(with([](Params& p) { p.geometry.l5 = -0.2; }) == Status::BadGeometry);
  CHECK(with([](Params& p) { p.geometry.l0 = NAN; }) == Status::BadGeometry);
  CHECK(with([](Params& p) { p.gears.n911 = 0; }) == Status::BadGear);
  CHECK(with([](Params& p) { p.gears.gearhead = -19; }) == Status::BadGear);
  // r/l5 = 0.5 makes det M = 2 r/l5 - 1 = 0: wheel rates not recoverable from the motors.
  CHECK(with([](Params& p) { p.geometry.l5 = 0.08; }) == Status::BadGear);
  CHECK(with([](Params& p) { p.limits.wheel_rate = -25; }) == Status::BadLimit);
  CHECK(with([](Params& p) { p.limits.wheel_torque = 0; }) == Status::BadLimit);
  CHECK(with([](Params& p) { p.limits.current = -1; }) == Status::BadLimit);
  CHECK(with([](Params& p) { p.limits.voltage = 0; }) == Status::BadLimit);
  CHECK(with([](Params& p) { p.limits.pwm = 1.5; }) == Status::BadLimit);
  CHECK(with([](Params& p) { p.motor.resistance = 0; }) == Status::BadMotor);
  CHECK(with([](Params& p) { p.motor.k_tau = -0.019; }) == Status::BadMotor);
  CHECK(with([](Params& p) { p.motor.k_emf = 0; }) == Status::BadMotor);
  CHECK(with([](Params& p) { p.motor.coulomb = -0.001; }) == Status::BadMotor);
  CHECK(with([](Params& p) { p.motor.k_i = -1; }) == Status::BadMotor);
  CHECK(with([](Params& p) { p.motor.battery = 0; }) == Status::BadMotor);
  CHECK(with([](Params& p) { p.encoder.counts_per_turn = 0; }) == Status::BadEncoder);
  CHECK(with([](Params& p) { p.encoder.ls7184_mode = 3; }) == Status::BadEncoder);
  // Refused, not clamped: the values are left as they were.
  Params p;
  p.limits.wheel_rate = -25;
  validate(p);
  CHECK(p.limits.wheel_rate == -25);
}

TEST_CASE("sincos_table (the AVR's sincos_fast): |error| < 6e-5 at any angle") {
  double worst = 0;
  for (int i = -200000; i <= 200000; ++i) {
    const double a = i * 1.37e-4;  // about +-27 rad, both signs, every table step
    const SinCos t = sincos_table(a);
    worst = std::fmax(worst, std::fmax(std::fabs(t.s - std::sin(a)), std::fabs(t.c - std::cos(a))));
  }
  MESSAGE("worst table error " << worst);
  CHECK(worst < 6e-5);
  for (double a : {1000.5, -5432.1, 2.0e5, -3.0e6}) {  // reduced before the table
    const SinCos t = sincos_table(a);
    CHECK(std::fabs(t.s - std::sin(a)) < 1e-4);
    CHECK(std::fabs(t.c - std::cos(a)) < 1e-4);
  }
  CHECK(std::isnan(sincos_table(NAN).s));
  const SinCos f = sincos_fast(0.3);  // natively: libm
  CHECK(f.s == std::sin(0.3));
}
