#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>

#include "dwt/motor_rig.h"
#include "dwt/control_loop.h"

using namespace dwt;
using dwt::MotorRig;

namespace {

// The chassis twist (v6, w6) of a planet-carrier moving at v5 with the chassis at alpha,
// written out here from the report's eqs. 13-14 (body 6 trails the carrier at l0).
Vec2 chassis_of(double v5, double alpha, double l0) {
  return {v5 * std::cos(alpha), v5 * std::sin(alpha) / l0};
}

struct Outcome {
  Vec2 chassis;      // the plant's chassis twist at the end
  double alpha;      // the plant's alpha at the end
  double worst_alpha;  // largest |alpha| on the way [rad]
};

// Chassis velocity control of the MotorRig for `seconds`, from the plant's Fig. 22 pose
// (alpha = alpha0), refreshing the reference each step as the host would.
Outcome drive(Vec2 chassis, double seconds, double T = 0.05, double alpha0 = 0,
              ControllerMode mode = ControllerMode::Paper) {
  MotorRig rig;
  rig.plant.alpha = alpha0;
  ControlLoop loop;
  REQUIRE(loop.configure(rig.p, T) == Status::Ok);
  Pose start = {0, 0, kHalfPi, alpha0};
  loop.reset_pose(start);
  std::pair<int16_t, int16_t> c = {0, 0};
  Outcome out = {{0, 0}, 0, 0};
  for (int i = 0; i < int(seconds / T); ++i) {
    REQUIRE(loop.manual_chassis(chassis, mode, 10) == Status::Ok);
    const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
    rig.duty = o.duty;
    c = rig.advance(T);
    out.worst_alpha = std::fmax(out.worst_alpha, std::fabs(rig.plant.alpha));
  }
  out.alpha = rig.plant.alpha;
  out.chassis = chassis_of(rig.v5(), rig.plant.alpha, rig.p.geometry.l0);
  return out;
}

}  // namespace

TEST_CASE("chassis set-point: the carrier's v5 and alpha_d give back the chassis twist") {
  const double l0 = Params().geometry.l0;
  for (const Vec2 want : {Vec2{0.5, 1.0}, Vec2{0.5, -2.0}, Vec2{-0.3, 0.8}, Vec2{0, 1.5},
                          Vec2{-0.4, 0}}) {
    CAPTURE(want.a);
    CAPTURE(want.b);
    const ChassisSetpoint c = chassis_setpoint(l0, want, 1.0);
    const double alpha_d = std::atan2(c.alpha_d.s, c.alpha_d.c);
    CHECK(std::fabs(alpha_d) <= M_PI / 2 + 1e-12);  // the chassis never turned round
    const Vec2 got = chassis_of(c.v5, alpha_d, l0);
    CHECK(got.a == doctest::Approx(want.a).epsilon(1e-12));
    CHECK(got.b == doctest::Approx(want.b).epsilon(1e-12));
    // At alpha = alpha_d the carrier turns exactly as the chassis must (eq. 103: alpha
    // stays), w5 = (v5 / l0) sin(alpha_d) = w6.
    const Vec2 y = carrier_reference(c, 1 / l0, {std::sin(alpha_d), std::cos(alpha_d)}, 2.0);
    CHECK(y.a == doctest::Approx(c.v5));
    CHECK(y.b == doctest::Approx(want.b));
  }
  // Held to v_max on the same curve; nothing asked, nothing commanded.
  const ChassisSetpoint fast = chassis_setpoint(l0, {1.0, 5.0}, 1.0);
  CHECK(fast.v5 == doctest::Approx(1.0));
  const ChassisSetpoint none = chassis_setpoint(l0, {0, 0}, 1.0);
  const Vec2 y = carrier_reference(none, 1 / l0, {std::sin(0.3), std::cos(0.3)}, 2.0);
  CHECK(y.a == 0);
  CHECK(y.b == 0);
}

TEST_CASE("chassis velocity control drives the chassis: curves, straight, spinning in place") {
  struct Case {
    Vec2 chassis;
    double alpha0;
  };
  const Case cases[] = {{{0.5, 1.0}, 0}, {{0.5, -1.5}, 0.3}, {{0.4, 0}, -0.4},
                        {{0.2, 2.0}, 0}, {{0.9, 0.5}, 0}, {{0.0, 1.0}, 0.2}};
  for (const double T : {0.05, 0.005})
    for (const Case& k : cases) {
      CAPTURE(T);
      CAPTURE(k.chassis.a);
      CAPTURE(k.chassis.b);
      CAPTURE(k.alpha0);
      const Outcome o = drive(k.chassis, 4.0, T, k.alpha0);
      MESSAGE("v6 " << o.chassis.a << " w6 " << o.chassis.b << " alpha " << o.alpha
                    << " worst |alpha| " << o.worst_alpha);
      // Within 3 % of the speed asked (and 0.03 rad/s) after 4 s.
      CHECK(o.chassis.a == doctest::Approx(k.chassis.a).epsilon(0.03));
      CHECK(std::fabs(o.chassis.b - k.chassis.b) <= 0.03 * std::fabs(k.chassis.b) + 0.03);
      CHECK(o.worst_alpha < M_PI / 2 + 0.01);  // at most sideways (spinning the chassis)
    }
}

TEST_CASE("manual_chassis refuses what the chassis cannot do and what manual refuses") {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  const double v_max = 0.04 * 25, w_max = v_max / 0.172;
  CHECK(loop.manual_chassis({1.01 * v_max, 0}, ControllerMode::Paper, 10) ==
        Status::BadReference);
  CHECK(loop.manual_chassis({0, 1.01 * w_max}, ControllerMode::Paper, 10) ==
        Status::BadReference);
  CHECK(loop.manual_chassis({NAN, 0}, ControllerMode::Paper, 10) == Status::BadReference);
  // Reversing: alpha is dead-reckoned, and backwards its estimate diverges (below).
  CHECK(loop.manual_chassis({-0.1, 0}, ControllerMode::Paper, 10) == Status::BadReference);
  CHECK(loop.manual_chassis({0.1, 0}, ControllerMode::Paper, 0.05) == Status::BadGain);
  CHECK(loop.state() == LoopState::Idle);
  CHECK(loop.manual_chassis({0.99 * v_max, 0.99 * w_max}, ControllerMode::Paper, 10) ==
        Status::Ok);
  CHECK(loop.state() == LoopState::Manual);
  CHECK(loop.chassis());
  CHECK(loop.manual({0.1, 0}, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(!loop.chassis());  // a carrier Manual takes over
  loop.stop();
  CHECK(!loop.chassis());
  // A reference input started straight from a chassis Manual is not the chassis'.
  REQUIRE(loop.manual_chassis({0.1, 0}, ControllerMode::Paper, 10) == Status::Ok);
  REQUIRE(loop.start(TrajectoryKind::Circle, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(loop.state() == LoopState::Trajectory);
  CHECK(!loop.chassis());
}

// Why manual_chassis refuses v6 < 0: eq. 103 reversing, alpha_dot = w5 + (|v5| / l0)
// sin(alpha), makes an error of the dead-reckoned alpha grow like exp(|v5| t / l0) near
// alpha = 0 (x 5.7 in 1 s at 0.3 m/s), and forward shrink like exp(-|v5| t / l0) (x 0.18).
// Integrated here from the same (v5, w5 = 0) with a 0.01 rad start error.
TEST_CASE("the dead-reckoned alpha is stable forward and diverges reversing") {
  const Params p;
  const GeometryRatios k(p.geometry);
  for (const double v5 : {0.3, -0.3}) {
    double alpha = 0.05, estimate = 0.06;
    const double dt = 1e-4;
    for (int i = 0; i < 10000; ++i) {  // 1 s
      alpha += dt * (-v5 * k.inv_l0 * std::sin(alpha));
      estimate += dt * (-v5 * k.inv_l0 * std::sin(estimate));
    }
    const double ratio = std::fabs(estimate - alpha) / 0.01;
    CAPTURE(v5);
    CAPTURE(ratio);
    if (v5 > 0)
      CHECK(ratio < 0.25);
    else
      CHECK(ratio > 4.0);
  }
}
