// Friction compensation (control.h, Friction): the law itself, its ranges, and the loop
// against a rig whose rotors have the friction that the simulated robot's have.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "dwt/control_loop.h"
#include "dwt/motor_rig.h"

using namespace dwt;
using dwt::MotorRig;

TEST_CASE("friction_torque: c sat(phid / 5 rad/s) + b phid, nothing when both are zero") {
  const Friction f = {0.002, 3e-6};
  for (double w : {-1000.0, -7.0, -5.0, -2.5, -0.1, 0.0, 1.0, 2.5, 4.9, 5.0, 12.0, 480.0}) {
    const double ramp = std::fmax(-1.0, std::fmin(1.0, w / 5.0));
    CHECK(friction_torque(f, w) == doctest::Approx(0.002 * ramp + 3e-6 * w).epsilon(1e-12));
  }
  CHECK(friction_torque({0, 0}, 300.0) == 0.0);
  CHECK(friction_torque({0, 1e-6}, 300.0) == doctest::Approx(3e-4));  // viscous alone
  CHECK(friction_torque({0.001, 0}, -300.0) == doctest::Approx(-0.001));
}

TEST_CASE("friction_ok: 0 <= c < 5 mN m and 0 <= b < 1e-5 N m s/rad, NaN and -0 refused") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  CHECK(friction_ok({0, 0}));
  CHECK(friction_ok({0.00499, 9.99e-6}));
  CHECK_FALSE(friction_ok({0.005, 0}));
  CHECK_FALSE(friction_ok({0, 1e-5}));
  CHECK_FALSE(friction_ok({-1e-6, 0}));
  CHECK_FALSE(friction_ok({0, -1e-9}));
  CHECK_FALSE(friction_ok({-0.0, 0}));
  CHECK_FALSE(friction_ok({nan, 0}));
  CHECK_FALSE(friction_ok({0, nan}));
  CHECK_FALSE(friction_ok({inf, 0}));
}

TEST_CASE("set_friction: motors 1 and 2 and the joint, refused values change nothing, kept") {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  CHECK(loop.friction(1).coulomb == 0.0);
  CHECK(loop.set_friction(0, {0.001, 0}) == Status::BadFriction);
  CHECK(loop.set_friction(4, {0.001, 0}) == Status::BadFriction);
  CHECK(loop.set_friction(1, {0.002, 2e-6}) == Status::Ok);
  CHECK(loop.set_friction(2, {0.003, 1e-6}) == Status::Ok);
  CHECK(loop.set_friction(2, {0.006, 0}) == Status::BadFriction);
  CHECK(loop.friction(2).coulomb == 0.003);
  // The joint takes its own, larger ranges, and not the motors' alone.
  CHECK(loop.set_friction(kJointFriction, {0.05, 0.02}) == Status::Ok);
  CHECK(loop.set_friction(kJointFriction, {0.1, 0}) == Status::BadFriction);
  CHECK(loop.set_friction(1, {0.05, 0}) == Status::BadFriction);
  CHECK(loop.friction(kJointFriction).viscous == doctest::Approx(0.02));
  CHECK(loop.frictions()[2].coulomb == doctest::Approx(0.05));
  REQUIRE(loop.start(TrajectoryKind::Circle, ControllerMode::Paper, 10) == Status::Ok);
  loop.stop();
  REQUIRE(loop.set_period(0.005) == Status::Ok);
  CHECK(loop.friction(1).coulomb == 0.002);
  CHECK(loop.friction(1).viscous == 2e-6);
  CHECK(loop.frictions()[1].viscous == 1e-6);
}

TEST_CASE("the voltage law asks for R tau_f / K_tau more, in V_tau and the current only") {
  const Params p;
  const VoltageCoeffs k = voltage_coeffs(p, 0.05, p.motor.battery);
  VoltageLaw plain, with;
  const Vec2 tau = {0.001, -0.0005}, tau_f = {0.002, -0.0015};
  const Vec2 phid = {120.0, -80.0}, desired = {125.0, -82.0};
  for (int i = 0; i < 3; ++i) {
    const VoltageTerms a = plain.step(k, tau, phid, phid, desired, false);
    const VoltageTerms b = with.step(k, tau, tau_f, phid, phid, desired, false);
    CHECK(b.v_tau.a - a.v_tau.a == doctest::Approx(p.motor.resistance * 0.002 / p.motor.k_tau));
    CHECK(b.v_tau.b - a.v_tau.b == doctest::Approx(p.motor.resistance * -0.0015 / p.motor.k_tau));
    CHECK(b.current.a - a.current.a == doctest::Approx(0.002 / p.motor.k_tau));
    CHECK(b.v_emf.a == a.v_emf.a);
    CHECK(b.v_f.a == a.v_f.a);  // the integral sees the same speed error
    CHECK(b.v_f.b == a.v_f.b);
  }
}

namespace {
// 6 s of Manual (0.3 m/s, 0.5 rad/s) at 50 ms under the paper law: the planet-carrier's
// speed at each step.
struct Run {
  double v5[120];
  double vf_end;  // |V_f| of motor 1 at the end [V]
};
Run drive(double rig_c, double rig_b, Friction compensation) {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  REQUIRE(loop.set_friction(1, compensation) == Status::Ok);
  REQUIRE(loop.set_friction(2, compensation) == Status::Ok);
  REQUIRE(loop.manual({0.3, 0.5}, ControllerMode::Paper, 10) == Status::Ok);
  MotorRig rig;
  rig.p.motor.coulomb = rig_c;
  rig.p.motor.viscous = rig_b;
  Run r = {};
  LoopOutput o = {};
  for (int i = 0; i < 120; ++i) {
    const auto c = rig.advance(0.05);
    o = loop.step(c.first, c.second, rig.p.motor.battery);
    rig.duty = o.duty;
    r.v5[i] = rig.v5();
  }
  r.vf_end = std::fabs(o.volts.v_f.a);
  return r;
}
}  // namespace

// The oracle is the robot without friction: compensating exactly what the rotors lose
// makes the robot with friction run as that one does (tanh and the ramp differ only below
// 5 rad/s of rotor speed, which this drive passes in its first step).
TEST_CASE("compensating the rotors' friction gives the frictionless robot's run back") {
  const double c = 0.002, b = 2e-6;
  const Run none = drive(0, 0, {0, 0});
  const Run lossy = drive(c, b, {0, 0});
  const Run compensated = drive(c, b, {c, b});
  double worst_comp = 0, worst_lossy = 0;
  for (int i = 10; i < 120; ++i) {  // from 0.5 s on
    worst_comp = std::fmax(worst_comp, std::fabs(compensated.v5[i] - none.v5[i]));
    worst_lossy = std::fmax(worst_lossy, std::fabs(lossy.v5[i] - none.v5[i]));
  }
  MESSAGE("v5 off the frictionless run: uncompensated ", worst_lossy, " m/s, compensated ",
          worst_comp, " m/s");
  CHECK(worst_comp < 0.002);             // 2 mm/s
  CHECK(worst_lossy > 10 * worst_comp);  // friction alone costs far more
  // The speed loop's integral V_f no longer has to carry the friction: it stays near the
  // frictionless run's, while uncompensated it grows towards R (c + b phid) / K_tau.
  CHECK(compensated.vf_end < 0.2 * lossy.vf_end);
}

TEST_CASE("joint_friction_ok: 0 <= c < 0.1 N m and 0 <= b < 0.1 N m s/rad, NaN and -0 refused") {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  CHECK(joint_friction_ok({0, 0}));
  CHECK(joint_friction_ok({0.0999, 0.0999}));
  CHECK_FALSE(joint_friction_ok({0.1, 0}));
  CHECK_FALSE(joint_friction_ok({0, 0.1}));
  CHECK_FALSE(joint_friction_ok({-0.0, 0}));
  CHECK_FALSE(joint_friction_ok({0, nan}));
  // The bound's reason (control.h): |J| <= r/l5 + r/(2 l0), so c_J costs at most that
  // times c_J of wheel torque: below 30 % of the limit.
  const Geometry g;
  const double j_max = g.r / g.l5 + g.r / (2 * g.l0);
  CHECK(j_max * kJointCoulombMax < 0.3 * Limits().wheel_torque);
}

// The oracle is the model's joint friction (dynamics.h joint_friction_torques, J^T tau_J
// from alpha_rate): compensation is its negative at the same rates once |alphadot| is past
// both smoothings (tanh over 0.01 rad/s, the ramp over 0.05 rad/s: tanh(5/0.01) = 1 in
// double precision), and exactly proportional to b alone at any rate.
TEST_CASE("joint_compensation: the negative of the model's joint friction at the wheels") {
  const Params p;
  const GeometryRatios k(p.geometry);
  const Friction f = {0.004, 0.015};
  const JointFriction model = {0.015, 0.004};
  for (double alpha : {-2.0, -0.4, 0.0, 0.7, 1.5}) {
    for (Vec2 xd : {Vec2{3.0, 5.0}, Vec2{-4.0, 2.0}, Vec2{6.0, -6.0}, Vec2{-1.0, -8.0}}) {
      const double rate = alpha_rate(p.geometry, std::sin(alpha), xd);
      REQUIRE(std::fabs(rate) > 0.05);
      const Vec2 comp = joint_compensation(k, f, std::sin(alpha), xd);
      const Vec2 lost = joint_friction_torques(p.geometry, model, std::sin(alpha), xd);
      CHECK(comp.a == doctest::Approx(-lost.a).epsilon(1e-9));
      CHECK(comp.b == doctest::Approx(-lost.b).epsilon(1e-9));
    }
  }
  // Viscous alone, at a rate inside the ramp; and the ramp's linear part for c.
  const Vec2 slow = {1.0, 1.001};  // alphadot = 0.2 x 0.001 at alpha = 0
  const double rate = alpha_rate(p.geometry, 0.0, slow);
  const Vec2 jac = {alpha_rate(p.geometry, 0.0, {1, 0}), alpha_rate(p.geometry, 0.0, {0, 1})};
  const Vec2 v = joint_compensation(k, {0, 0.015}, 0.0, slow);
  CHECK(v.a == doctest::Approx(0.015 * rate * jac.a).epsilon(1e-9));
  const Vec2 c = joint_compensation(k, {0.004, 0}, 0.0, slow);
  CHECK(c.b == doctest::Approx(0.004 * (rate / kJointRamp) * jac.b).epsilon(1e-9));
  const Vec2 none = joint_compensation(k, {0, 0}, 0.5, {3.0, 5.0});
  CHECK(none.a == 0.0);
  CHECK(none.b == 0.0);
}

namespace {
// The parking input at 50 ms under computed torque against a rig whose alpha joint has
// `joint` friction: the rig's planet-carrier position at each step.
struct Path {
  std::vector<Vec2> xy;
};
Path park(const JointFriction& joint, Friction compensation) {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  REQUIRE(loop.set_friction(kJointFriction, compensation) == Status::Ok);
  REQUIRE(loop.start(TrajectoryKind::Parking, ControllerMode::ComputedTorque, 10) == Status::Ok);
  MotorRig rig;
  rig.friction.joint = joint;
  Path out;
  for (int i = 0; i < 400 && loop.state() != LoopState::Idle; ++i) {
    const auto c = rig.advance(0.05);
    rig.duty = loop.step(c.first, c.second, rig.p.motor.battery).duty;
    out.xy.push_back({rig.plant.x5, rig.plant.y5});
  }
  return out;
}
double worst_gap(const Path& a, const Path& b) {
  double worst = 0;
  for (size_t i = 0; i < a.xy.size() && i < b.xy.size(); ++i)
    worst = std::fmax(worst, std::hypot(a.xy[i].a - b.xy[i].a, a.xy[i].b - b.xy[i].b));
  return worst;
}
}  // namespace

// As for the rotors: compensating what the joint loses gives the frictionless robot's run
// back, up to where the two smoothings differ (alphadot below 0.05 rad/s, where parking's
// alpha turns round) and where the robot's alphadot is not the desired one (the law's
// tracking error; computed torque keeps that small). Most of the friction's effect goes.
TEST_CASE("compensating the joint's friction gives the frictionless robot's parking back") {
  const JointFriction joint = {0.02, 0.005};  // b, c: a study value (dynamics.h)
  const Path none = park({}, {0, 0});
  const Path lossy = park(joint, {0, 0});
  const Path compensated = park(joint, {joint.coulomb, joint.viscous});
  const double off_lossy = worst_gap(lossy, none), off_comp = worst_gap(compensated, none);
  MESSAGE("parking, carrier off the frictionless run: uncompensated ", off_lossy * 1e3,
          " mm, compensated ", off_comp * 1e3, " mm");
  CHECK(off_comp < 0.1 * off_lossy);
}
