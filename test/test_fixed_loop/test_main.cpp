// FixedControlLoop (the firmware's: params.h's constants folded in at compile time) against
// ControlLoop (constants in the object, the one every other test and the host run): the
// same source, so step for step the same outputs, bit for bit, on the motor rig.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cstring>

#include "dwt/control_loop.h"
#include "dwt/motor_rig.h"

using namespace dwt;

static_assert(sizeof(ControlLoop) == sizeof(FixedControlLoop) + sizeof(LoopConstants),
              "the fixed loop keeps no constants of its own");

namespace {
bool same(const LoopOutput& a, const LoopOutput& b) {
  // As bytes: both loops zero-initialize their LoopOutput (its padding after the bool too).
  return std::memcmp(&a, &b, sizeof a) == 0;
}

// Runs both loops on two identical rigs; returns the steps until the first difference
// (n if none).
template <class Setup>
int steps_alike(int n, double period, Setup setup) {
  ControlLoop stored(Params{});
  FixedControlLoop fixed;
  REQUIRE(stored.set_period(period) == Status::Ok);
  REQUIRE(fixed.set_period(period) == Status::Ok);
  setup(stored);
  setup(fixed);
  MotorRig rig_s, rig_f;
  rig_s.p.motor.coulomb = rig_f.p.motor.coulomb = 0.002;
  rig_s.friction.joint = rig_f.friction.joint = {0.02, 0.005};
  for (int i = 0; i < n; ++i) {
    const auto cs = rig_s.advance(period), cf = rig_f.advance(period);
    const LoopOutput a = stored.step(cs.first, cs.second, rig_s.p.motor.battery);
    const LoopOutput b = fixed.step(cf.first, cf.second, rig_f.p.motor.battery);
    if (!same(a, b)) return i;
    rig_s.duty = a.duty;
    rig_f.duty = b.duty;
  }
  return n;
}
}  // namespace

TEST_CASE("the fixed loop steps as the stored one: every input and law, compensation set") {
  for (TrajectoryKind kind : {TrajectoryKind::Step, TrajectoryKind::Straight,
                              TrajectoryKind::Rotation, TrajectoryKind::Circle,
                              TrajectoryKind::Parking}) {
    for (ControllerMode mode : {ControllerMode::Paper, ControllerMode::Feedforward,
                                ControllerMode::ComputedTorque}) {
      CAPTURE(int(kind));
      CAPTURE(int(mode));
      CHECK(steps_alike(200, 0.02, [&](auto& loop) {
        REQUIRE(loop.set_friction(1, {0.002, 2e-6}) == Status::Ok);
        REQUIRE(loop.set_friction(kJointFriction, {0.005, 0.02}) == Status::Ok);
        REQUIRE(loop.start(kind, mode, kind == TrajectoryKind::Step ? real(2.78) : real(10))
                == Status::Ok);
      }) == 200);
    }
  }
}

TEST_CASE("the fixed loop steps as the stored one: Manual and chassis, refusals alike") {
  CHECK(steps_alike(100, 0.05, [](auto& loop) {
    REQUIRE(loop.manual({0.3, 0.5}, ControllerMode::Paper, 10) == Status::Ok);
  }) == 100);
  CHECK(steps_alike(100, 0.005, [](auto& loop) {
    REQUIRE(loop.manual_chassis({0.2, 0.3}, ControllerMode::ComputedTorque, 10) == Status::Ok);
  }) == 100);
  FixedControlLoop fixed;
  CHECK(fixed.start(TrajectoryKind::Circle, ControllerMode::Paper, 10) == Status::BadPeriod);
  REQUIRE(fixed.set_period(0.05) == Status::Ok);
  CHECK(fixed.manual({1.5, 0}, ControllerMode::Paper, 10) == Status::BadReference);
  CHECK(fixed.set_period(0.2) == Status::BadPeriod);
  CHECK(fixed.limits().wheel_rate == Limits().wheel_rate);
}
