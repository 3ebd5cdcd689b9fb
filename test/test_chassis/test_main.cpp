#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>

#include "dwt/alpha_sensor.h"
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

// The plant's alpha as the AS5047P reads it (14 bits a turn, zero at alpha = 0) and the
// firmware passes it on (AlphaCounter).
// reversed: mounted the other way round than configured (it counts alpha backwards).
struct Sensor {
  AlphaCounter counter;
  bool reversed = false;
  real operator()(double alpha) {
    if (reversed) alpha = -alpha;
    const double turn = alpha / (2 * M_PI) - std::floor(alpha / (2 * M_PI));
    return counter.update(uint16_t(int(turn * 16384) & 0x3FFF), 0, false);
  }
};

// Chassis velocity control of the MotorRig for `seconds`, from the plant's Fig. 22 pose
// (alpha = alpha0), refreshing the reference each step as the host would; `sensed`: the
// loop is given the plant's alpha as the alpha sensor reads it, every step.
Outcome drive(Vec2 chassis, double seconds, double T = 0.05, double alpha0 = 0,
              ControllerMode mode = ControllerMode::Paper, bool sensed = false) {
  MotorRig rig;
  rig.plant.alpha = alpha0;
  ControlLoop loop;
  REQUIRE(loop.configure(rig.p, T) == Status::Ok);
  Pose start = {0, 0, kHalfPi, alpha0};
  loop.reset_pose(start);
  std::pair<int16_t, int16_t> c = {0, 0};
  Outcome out = {{0, 0}, 0, 0};
  Sensor sensor_alpha;
  if (sensed) {  // one Idle step with a reading: the loop has alpha measured from the start
    loop.measure_alpha(sensor_alpha(rig.plant.alpha));
    loop.step(0, 0, rig.p.motor.battery);
  }
  for (int i = 0; i < int(seconds / T); ++i) {
    REQUIRE(loop.manual_chassis(chassis, mode, 10) == Status::Ok);
    if (sensed) loop.measure_alpha(sensor_alpha(rig.plant.alpha));
    const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
    REQUIRE(!o.alpha_lost);
    REQUIRE(!loop.alpha_refused());  // the robot's own sensor agrees with its wheels
    rig.duty = o.duty;
    c = rig.advance(T);
    out.worst_alpha = std::fmax(out.worst_alpha, std::fabs(rig.plant.alpha));
  }
  out.alpha = rig.plant.alpha;
  out.chassis = chassis_of(rig.v5(), rig.plant.alpha, rig.p.geometry.l0);
  return out;
}

// Within 3 % of the speed asked, v6 against the carrier speed the twist needs,
// v5 = hypot(v6, l0 w6) (chassis_setpoint): v6 itself on a straight, 5 mm/s spinning on the
// spot (v6 = 0, w6 = 1 rad/s); w6 within 3 % and 0.03 rad/s. (Not doctest's Approx: its
// epsilon is relative to 1 + |v6|, which made 3 % of 0.2 m/s an 18 % band.)
void check_twist(const Outcome& o, Vec2 want) {
  const double l0 = Params().geometry.l0;
  CHECK(std::fabs(o.chassis.a - want.a) <= 0.03 * std::hypot(want.a, l0 * want.b));
  CHECK(std::fabs(o.chassis.b - want.b) <= 0.03 * std::fabs(want.b) + 0.03);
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
      check_twist(o, k.chassis);  // after 4 s
      CHECK(o.worst_alpha < M_PI / 2 + 0.01);  // at most sideways (spinning the chassis)
    }
}

// The report's §5 encoder on alpha: with the plant's alpha measured (as the AS5047P reads
// it), carrier_reference cancels the true v5 sin(alpha) / l0 term, so alpha settles on
// alpha_d reversing too: the chassis backs along its curve (the same 3 % as forward).
TEST_CASE("with alpha measured the chassis reverses: curves, straight") {
  struct Case {
    Vec2 chassis;
    double alpha0;
  };
  const Case cases[] = {{{-0.3, 0.8}, 0}, {{-0.5, -1.0}, 0.3}, {{-0.4, 0}, -0.4},
                        {{-0.2, 1.5}, 0}};
  for (const double T : {0.05, 0.005})
    for (const ControllerMode mode : {ControllerMode::Paper, ControllerMode::ComputedTorque})
      for (const Case& k : cases) {
        CAPTURE(T);
        CAPTURE(int(mode));
        CAPTURE(k.chassis.a);
        CAPTURE(k.chassis.b);
        CAPTURE(k.alpha0);
        const Outcome o = drive(k.chassis, 4.0, T, k.alpha0, mode, true);
        MESSAGE("v6 " << o.chassis.a << " w6 " << o.chassis.b << " alpha " << o.alpha
                      << " worst |alpha| " << o.worst_alpha);
        check_twist(o, k.chassis);
        CHECK(o.worst_alpha < M_PI / 2 + 0.01);  // no jackknife
      }
}

// Reverses the chassis at (-0.3, 0.5) m/s, rad/s from Fig. 22 at period T for up to 3 s,
// with alpha read by `sensor` on the steps where reading(step) says so, until the loop
// stops it (alpha_lost: then Idle, duty 0). Returns that step (-1: never) and the plant's
// |alpha| then; `loop` and `rig` are left as they were at the stop.
struct Stopped {
  int at;
  double plant_alpha;
};
template <class Reading>
Stopped reverse_until_lost(ControlLoop& loop, MotorRig& rig, Sensor& sensor, double T,
                           Reading reading) {
  REQUIRE(loop.configure(rig.p, T) == Status::Ok);
  loop.reset_pose({0, 0, kHalfPi, 0});
  loop.measure_alpha(sensor(0));
  loop.step(0, 0, rig.p.motor.battery);
  std::pair<int16_t, int16_t> c = {0, 0};
  for (int i = 0; i < int(3.0 / T); ++i) {
    if (loop.state() != LoopState::Idle || i == 0)
      REQUIRE(loop.manual_chassis({-0.3, 0.5}, ControllerMode::Paper, 10) == Status::Ok);
    if (reading(i)) loop.measure_alpha(sensor(rig.plant.alpha));
    const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
    if (o.alpha_lost) {
      CHECK(loop.state() == LoopState::Idle);
      CHECK(o.duty.a == 0);
      CHECK(o.duty.b == 0);
      return {i, std::fabs(rig.plant.alpha)};
    }
    rig.duty = o.duty;
    c = rig.advance(T);
  }
  return {-1, std::fabs(rig.plant.alpha)};
}

// Reversing needs the readings to go on: kAlphaFreshTime (0.25 s) after the last one the
// loop stops the chassis (alpha_lost) rather than reverse on a dead-reckoned alpha.
TEST_CASE("a reversing chassis stops kAlphaFreshTime after the alpha readings stop") {
  for (const double T : {0.05, 0.005}) {
    CAPTURE(T);
    MotorRig rig;
    ControlLoop loop;
    Sensor sensor_alpha;
    const Stopped stop = reverse_until_lost(loop, rig, sensor_alpha, T,
                                            [T](int i) { return i * T < 1.0; });  // fails at 1 s
    // The last reading came at step 1.0 / T - 1; the step `fresh` after it is no longer
    // sensed.
    const int fresh = int(std::lround(0.25 / T));
    CHECK(stop.at == int(std::lround(1.0 / T)) - 1 + fresh);
    CHECK(!loop.alpha_refused());  // not refused: it stopped reading
    // Refused again while nothing reads; forward still drives on the dead-reckoned alpha.
    CHECK(loop.manual_chassis({-0.3, 0.5}, ControllerMode::Paper, 10) == Status::BadReference);
    CHECK(loop.manual_chassis({0.3, 0.5}, ControllerMode::Paper, 10) == Status::Ok);
  }
}

// The plausibility check (kAlphaDriftLimit, 0.1 rad): a sensor that counts alpha the
// wrong way makes the change it reads the opposite of the wheels' (eq. 103), so the sum
// of their differences is twice alpha's true change; it passes 0.1 rad once the true
// alpha has moved 0.05 rad (less the leak). Reversing, the loop then stops the chassis
// at once (alpha_lost), not after kAlphaFreshTime: a reversed sensor left in charge
// turned the simulated robot round (alpha -3.09 rad, the chassis driving forward).
TEST_CASE("a sensor counting alpha the wrong way is refused and the reversing chassis stops") {
  for (const double T : {0.05, 0.005}) {
    CAPTURE(T);
    MotorRig rig;
    ControlLoop loop;
    Sensor sensor_alpha;
    sensor_alpha.reversed = true;
    const Stopped stop = reverse_until_lost(loop, rig, sensor_alpha, T, [](int) { return true; });
    REQUIRE(stop.at >= 0);
    CHECK(loop.alpha_refused());
    MESSAGE("stopped with the true alpha at " << stop.plant_alpha << " rad");
    CHECK(stop.plant_alpha > 0.01);  // it had to move for the two to disagree
    CHECK(stop.plant_alpha < 0.1);   // 0.05 rad and what one period more adds
    // Refused from then on: no reversing on it, and a reading changes nothing.
    CHECK(!loop.alpha_sensed());
    CHECK(loop.manual_chassis({-0.3, 0.5}, ControllerMode::Paper, 10) == Status::BadReference);
    const real before = loop.step(0, 0, rig.p.motor.battery).pose.alpha;
    loop.measure_alpha(before + 1);
    CHECK(loop.step(0, 0, rig.p.motor.battery).pose.alpha == before);
    // trust_alpha() takes the next reading as it is.
    loop.trust_alpha();
    CHECK(!loop.alpha_refused());
    loop.measure_alpha(before + 1);
    CHECK(loop.step(0, 0, rig.p.motor.battery).pose.alpha == before + 1);
    CHECK(loop.alpha_sensed());
  }
}

// A magnet that slips on its shaft by 0.2 rad adds 0.2 rad to one reading's change: past
// the limit at once (the step of the slip is dead-reckoned). By 0.03 rad it stays under
// it and is taken (the sum leaks away). Driving forward a refusal stops nothing: alpha
// is then dead-reckoned, which is stable forward (the test below).
TEST_CASE("a magnet slipped on its shaft is refused at the reading that shows it") {
  for (const double slip : {0.2, 0.03})
    for (const double T : {0.05, 0.005}) {
      CAPTURE(slip);
      CAPTURE(T);
      MotorRig rig;
      ControlLoop loop;
      REQUIRE(loop.configure(rig.p, T) == Status::Ok);
      loop.reset_pose({0, 0, kHalfPi, 0});
      Sensor sensor_alpha;
      loop.measure_alpha(sensor_alpha(0));
      loop.step(0, 0, rig.p.motor.battery);
      std::pair<int16_t, int16_t> c = {0, 0};
      const int slip_at = int(std::lround(1.0 / T));
      int refused_at = -1;
      for (int i = 0; i < int(2.0 / T); ++i) {
        REQUIRE(loop.manual_chassis({0.3, 0.8}, ControllerMode::Paper, 10) == Status::Ok);
        loop.measure_alpha(sensor_alpha(rig.plant.alpha + (i >= slip_at ? slip : 0)));
        const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
        if (refused_at < 0 && loop.alpha_refused()) {
          refused_at = i;
          // The slip's reading is not taken: alpha stays near the robot's.
          CHECK(std::fabs(o.pose.alpha - rig.plant.alpha) < 0.02);
        }
        REQUIRE(loop.state() == LoopState::Manual);
        rig.duty = o.duty;
        c = rig.advance(T);
      }
      if (slip > 0.1)
        CHECK(refused_at == slip_at);
      else
        CHECK(refused_at == -1);
    }
}

// While Idle the motors are off and a hand may turn the carrier (dwt alpha asks for it):
// readings are taken as they are, however far the wheels say alpha went.
TEST_CASE("readings are not checked while the loop is idle") {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  for (int i = 0; i < 20; ++i) {
    loop.measure_alpha(real(0.1 * i));
    CHECK(loop.step(0, 0, Params().motor.battery).pose.alpha == real(0.1 * i));
  }
  CHECK(!loop.alpha_refused());
  loop.trust_alpha();  // nothing to take again: the readings stay fresh
  CHECK(loop.alpha_sensed());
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
  // Reversing: alpha is dead-reckoned, and backwards its estimate diverges (below); with a
  // reading of alpha it is taken, and 0 (the sign bit alone) is not reversing.
  CHECK(loop.manual_chassis({-0.1, 0}, ControllerMode::Paper, 10) == Status::BadReference);
  CHECK(loop.manual_chassis({-0.0, 0}, ControllerMode::Paper, 10) == Status::Ok);
  loop.stop();
  loop.measure_alpha(0);
  loop.step(0, 0, Params().motor.battery);
  CHECK(loop.manual_chassis({-0.1, 0}, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(loop.manual_chassis({-1.01 * v_max, 0}, ControllerMode::Paper, 10) ==
        Status::BadReference);
  loop.stop();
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

// Why manual_chassis refuses v6 < 0. The loop dead-reckons alpha from the motor counts,
// and its estimate a^ enters twice: eq. 103, alpha_dot = w5 - (v5 / l0) sin(alpha), and
// the alpha-aware solve for the wheel rates. With 1:1 gears eqs. 41 and 72 give the motor
// speeds w_m1 = -thd1 - alpha_dot and w_m2 = thd2 - alpha_dot, so their difference gives
// thd1 + thd2 (so v5) whatever alpha is, while their sum, (thd2 - thd1)(1 - 2 r/l5) +
// (r / l0)(thd1 + thd2) sin(alpha), is solved at a^. Subtracting the true rates, an error
// e = a^ - alpha obeys
//   de/dt = -(v5 / l0) (sin(alpha + e) - sin(alpha)) / (1 - 2 r/l5):
// it shrinks driving forward and grows reversing, 1 / (1 - 2 r/l5) = 1.67 times faster
// than eq. 103 alone would make it (x 0.07 forward, x 14 reversing over 1 s at 0.3 m/s).
// The loop's own estimate in the MotorRig, started 0.03 rad off, must follow that
// equation, integrated here along the plant's v5 and alpha; the drift a run started
// without an error has (the counts' quantization) is taken off first.
namespace {
struct AlphaDrift {
  double error;      // a^ - alpha after 1 s
  double predicted;  // e after 1 s from the equation above
};
AlphaDrift dead_reckoned_alpha(double v5, double e0) {
  const double T = 0.01, dt = 1e-3;  // the loop's period, the rig's integration step
  MotorRig rig;
  rig.plant.alpha = 0.05;
  ControlLoop loop;
  REQUIRE(loop.configure(rig.p, T) == Status::Ok);
  loop.reset_pose({0, 0, kHalfPi, real(rig.plant.alpha + e0)});
  const double rate = 1 / (rig.p.geometry.l0 * (1 - 2 * rig.p.geometry.r / rig.p.geometry.l5));
  double e = e0;
  real estimate = 0;
  std::pair<int16_t, int16_t> c = {0, 0};
  for (int i = 0; i < int(1.0 / T + 0.5); ++i) {
    REQUIRE(loop.manual({v5, 0}, ControllerMode::Paper, 10) == Status::Ok);
    const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
    estimate = o.pose.alpha;
    rig.duty = o.duty;
    c = {0, 0};
    for (int j = 0; j < int(T / dt + 0.5); ++j) {
      const double a = rig.plant.alpha;
      e -= dt * rig.v5() * rate * (std::sin(a + e) - std::sin(a));
      const auto d = rig.advance(dt, dt);
      c = {int16_t(c.first + d.first), int16_t(c.second + d.second)};
    }
  }
  return {estimate - rig.plant.alpha, e};
}
}  // namespace

TEST_CASE("the loop's dead-reckoned alpha is stable forward and diverges reversing") {
  const double e0 = 0.03;
  for (const double v5 : {0.3, -0.3}) {
    const AlphaDrift drift = dead_reckoned_alpha(v5, 0);
    const AlphaDrift off = dead_reckoned_alpha(v5, e0);
    const double ratio = (off.error - drift.error) / e0, want = off.predicted / e0;
    CAPTURE(v5);
    CAPTURE(ratio);
    CAPTURE(want);
    CAPTURE(drift.error);
    CHECK(std::fabs(ratio - want) <= 0.05 * std::fabs(want));
    CHECK((v5 > 0 ? ratio < 0.1 : ratio > 10));
  }
}
