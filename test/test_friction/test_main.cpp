// Friction compensation (control.h, Friction): the law itself, its ranges, and the loop
// against a rig whose rotors have the friction that the simulated robot's have.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <limits>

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

TEST_CASE("set_friction: motors 1 and 2 only, refused values change nothing, kept over runs") {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  CHECK(loop.friction(1).coulomb == 0.0);
  CHECK(loop.set_friction(0, {0.001, 0}) == Status::BadFriction);
  CHECK(loop.set_friction(3, {0.001, 0}) == Status::BadFriction);
  CHECK(loop.set_friction(1, {0.002, 2e-6}) == Status::Ok);
  CHECK(loop.set_friction(2, {0.003, 1e-6}) == Status::Ok);
  CHECK(loop.set_friction(2, {0.006, 0}) == Status::BadFriction);
  CHECK(loop.friction(2).coulomb == 0.003);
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
