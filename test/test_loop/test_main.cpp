#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>
#include <utility>

#include "../unequal_gears.h"
#include "dwt/control_loop.h"
#include "dwt/motor_rig.h"
#include "dwt/validate.h"

using namespace dwt;
using dwt::MotorRig;

namespace {

// Encoder counts per period for a wheel-rate pair held at alpha (eqs. 41, 72, gearhead).
Vec2 exact_counts(const Params& p, double alpha, Vec2 thd, double period) {
  const Vec2 wm = motor_speeds(p, std::sin(alpha), thd);
  const double counts_per_rad = p.encoder.counts_per_turn * p.encoder.ls7184_mode / (2 * M_PI);
  return (p.gears.gearhead * counts_per_rad * period) * wm;
}

ControlLoop configured() {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  return loop;
}

}  // namespace

// The encoder counts of a robot whose wheel rates are held while alpha moves, from a fine
// integration of the pose with eq. 103 written out here; the rotor angles accumulate the
// motor speeds of eqs. 41, 72 at the alpha of each substep, and whole counts go out per
// period (the rest carries over, as on the LS7184).
struct CountedRun {
  Params p;
  Pose pose;
  double phi1 = 0, phi2 = 0;     // rotor angles not yet counted, in counts
  std::pair<int16_t, int16_t> period(Vec2 thd, double T) {
    const Geometry& g = p.geometry;
    const double counts_per_rad = p.encoder.counts_per_turn * p.encoder.ls7184_mode / (2 * M_PI);
    const int n = 20000;
    const double h = T / n;
    for (int i = 0; i < n; ++i) {
      const double v = 0.5 * g.r * (thd.a + thd.b), w = (g.r / g.l5) * (thd.b - thd.a);
      auto alpha_dot = [&](double a) {
        return (g.r / g.l5) * (thd.b - thd.a) - (g.r / (2 * g.l0)) * (thd.a + thd.b) * std::sin(a);
      };
      const double a_mid = pose.alpha + 0.5 * h * alpha_dot(pose.alpha);
      const Vec2 wm = motor_speeds(p, std::sin(a_mid), thd);
      phi1 += p.gears.gearhead * counts_per_rad * h * wm.a;
      phi2 += p.gears.gearhead * counts_per_rad * h * wm.b;
      const double th_mid = pose.th5 + 0.5 * h * w;
      pose.x5 += h * v * std::cos(th_mid);
      pose.y5 += h * v * std::sin(th_mid);
      pose.th5 += h * w;
      pose.alpha += h * alpha_dot(a_mid);
    }
    const double n1 = std::trunc(phi1), n2 = std::trunc(phi2);
    phi1 -= n1;
    phi2 -= n2;
    return {int16_t(n1), int16_t(n2)};
  }
};

TEST_CASE("straight trajectory with zero counts: runs, drives both motors, ends Idle") {
  ControlLoop loop = configured();
  REQUIRE(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(loop.state() == LoopState::Trajectory);
  const double T = 35.0 / 16 * 2.0;
  int finished_at = -1, steps = 0;
  bool saw_drive = false;
  for (int i = 0; i < 200 && finished_at < 0; ++i, ++steps) {
    const LoopOutput o = loop.step(0, 0, 22.2);
    if (o.finished) {
      finished_at = i;
      CHECK(loop.state() == LoopState::Idle);
      CHECK(o.duty.a == 0);
      CHECK(o.duty.b == 0);
      break;
    }
    CHECK(o.t == doctest::Approx(i * 0.05));
    if (i > 0 && i * 0.05 < T) {
      // Forward: both wheel torques positive; eqs. 91-92 flip motor 1 (tau1 = -N1 tau'1).
      CHECK(o.cmd.tau.a > 0);
      CHECK(o.cmd.tau.b > 0);
      CHECK(o.tau_rotor.a < 0);
      CHECK(o.tau_rotor.b > 0);
      CHECK(o.duty.a < 0);
      CHECK(o.duty.b > 0);
      saw_drive = true;
    }
  }
  CHECK(saw_drive);
  MESSAGE("finished at step " << finished_at << " (t = " << finished_at * 0.05 << " s), T = " << T);
  // The reference ends after T; the Hold phase then regulates y_d = 0 until the wheel rates
  // have been still for 0.5 s (10 steps, the first after T included): nothing moves here.
  CHECK(finished_at == int(std::floor(T / 0.05)) + 1 + 9);
  // Idle afterwards: duty 0, finished reported once.
  const LoopOutput after = loop.step(0, 0, 22.2);
  CHECK(!after.finished);
  CHECK(after.duty.a == 0);
  CHECK(after.duty.b == 0);
  CHECK(loop.state() == LoopState::Idle);
}

TEST_CASE("the reference pose follows y_d: the straight run ends 2 m ahead") {
  ControlLoop loop = configured();
  REQUIRE(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 10) == Status::Ok);
  LoopOutput o;
  do o = loop.step(0, 0, 22.2); while (!o.finished);
  CHECK(std::fabs(o.ref_pose.y5 - 2.0) < 1e-3);
  CHECK(std::fabs(o.ref_pose.x5) < 1e-9);
  CHECK(o.pose.y5 == 0);  // nothing moved
}

TEST_CASE("measured wheel rates from counts of a known wheel-rate pair at alpha = 0") {
  const Params p;
  const double resolution =
      2 * M_PI / (p.encoder.counts_per_turn * 0.05 * p.gears.gearhead);  // wheel rad/s per count
  for (const Vec2 thd : {Vec2{20, 22}, Vec2{-10, 15}, Vec2{25, 25}, Vec2{-5, -24}}) {
    ControlLoop loop = configured();
    const Vec2 c = exact_counts(p, 0, thd, 0.05);
    const LoopOutput o = loop.step(int16_t(std::lround(c.a)), int16_t(std::lround(c.b)), 22.2);
    CAPTURE(thd.a);
    CAPTURE(thd.b);
    CHECK(std::fabs(o.thd.a - thd.a) < resolution);
    CHECK(std::fabs(o.thd.b - thd.b) < resolution);
    const double rad_per_count = 2 * M_PI / p.encoder.counts_per_turn;
    CHECK(o.phid.a == doctest::Approx(std::lround(c.a) * rad_per_count / 0.05));
    CHECK(o.duty.a == 0);  // Idle
  }
  // Forward motion turns motor 1 backwards (eq. 41): counts of opposite signs.
  const Vec2 fwd = exact_counts(p, 0, {25, 25}, 0.05);
  CHECK(fwd.a < 0);
  CHECK(fwd.b > 0);
  MESSAGE("1 m/s straight = " << fwd.a << ", " << fwd.b << " counts per 50 ms");
}

TEST_CASE("dead reckoning from counts: 1 s straight at 1 m/s from Fig. 22") {
  const Params p;
  ControlLoop loop = configured();
  const Vec2 c = exact_counts(p, 0, {25, 25}, 0.05);
  LoopOutput o;
  for (int i = 0; i < 20; ++i) o = loop.step(int16_t(std::lround(c.a)), int16_t(std::lround(c.b)), 22.2);
  // Whole counts each period: the wheels turn by lround(c) / c of 25 rad/s, so the run is
  // that fraction of 1 m (1958 of 1958.23 counts). A count scale off by 0.1 % is 1 mm.
  REQUIRE(std::lround(c.b) == -std::lround(c.a));
  CHECK(o.pose.y5 == doctest::Approx(std::lround(c.b) / c.b).epsilon(1e-9).scale(0));
  CHECK(std::fabs(o.pose.x5) < 1e-4);
  CHECK(std::fabs(o.pose.alpha) < 1e-4);
}

TEST_CASE("closed loop with the plant model: the straight run tracks") {
  const Params p;
  ControlLoop loop = configured();
  REQUIRE(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 10) == Status::Ok);
  PlantState plant;
  const double counts_per_rad = p.encoder.counts_per_turn * p.encoder.ls7184_mode / (2 * M_PI);
  double carry1 = 0, carry2 = 0;  // encoder phase not yet counted
  Vec2 tau = {0, 0};
  LoopOutput o;
  double worst_v_error = 0;
  for (int step = 0; step < 200; ++step) {
    // 50 ms of plant at 1 ms with the loop's wheel torques held; count rotor turns.
    for (int k = 0; k < 50; ++k) {
      const Vec2 before = {plant.thd1, plant.thd2};
      const double a0 = plant.alpha;
      plant_step(p.geometry, Dynamics::Full, plant, tau, 1e-3);
      const Vec2 mid = 0.5 * (before + Vec2{plant.thd1, plant.thd2});
      const Vec2 wm = motor_speeds(p, std::sin(0.5 * (a0 + plant.alpha)), mid);
      carry1 += wm.a * p.gears.gearhead * counts_per_rad * 1e-3;
      carry2 += wm.b * p.gears.gearhead * counts_per_rad * 1e-3;
    }
    const double n1 = std::trunc(carry1), n2 = std::trunc(carry2);
    carry1 -= n1;
    carry2 -= n2;
    o = loop.step(int16_t(n1), int16_t(n2), 22.2);
    tau = o.cmd.tau;
    const double v5 = 0.02 * (plant.thd1 + plant.thd2);
    worst_v_error = std::fmax(worst_v_error, std::fabs(v5 - o.ref.yd.a));
    if (o.finished) break;
  }
  MESSAGE("plant y5 " << plant.y5 << " m, estimated " << o.pose.y5 << " m, worst |v5 - v5_d| "
                      << worst_v_error << " m/s");
  CHECK(o.finished);
  // The Paper law makes the speed a lag of unit DC gain: the integral of its error vanishes
  // once the robot is at rest, so the plant travels the reference's 2 m (B.2), up to the
  // counts and V_f; 1 mm (a count scale off by 1 % leaves 2 cm). The estimate integrates
  // the plant's counts less the fraction still carried: under one count of wheel travel.
  const double count_travel = p.geometry.r * 2 * M_PI /
                              (p.encoder.counts_per_turn * p.encoder.ls7184_mode * p.gears.gearhead);
  CHECK(std::fabs(plant.y5 - 2.0) < 1e-3);
  CHECK(std::fabs(o.pose.y5 - plant.y5) < count_travel);
  // The Paper law makes the speed error a first-order lag of time constant 1/rho: it
  // stays below a / rho for a reference whose acceleration stays below a, the straight
  // run's peak 84 sqrt(5) / 25 x 2 m / T^2 = 0.785 m/s^2 (s''(u) of the 4-5-6-7
  // polynomial, T = 4.375 s); the measurement, half a period old, adds a T / 2.
  const double T_run = 35.0 / 16 * 2.0, a_max = 84 * std::sqrt(5.0) / 25 * 2.0 / (T_run * T_run);
  CHECK(worst_v_error < a_max / 10 + a_max * 0.05 / 2);
}

TEST_CASE("an unconfigured loop refuses to run and measures nothing") {
  ControlLoop loop;
  CHECK(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 10) == Status::BadPeriod);
  CHECK(loop.manual({0.1, 0}, ControllerMode::Paper, 10) == Status::BadPeriod);
  const LoopOutput o = loop.step(100, 100, 22.2);
  CHECK(o.thd.a == 0);
  CHECK(o.duty.a == 0);
  CHECK(loop.state() == LoopState::Idle);
}

TEST_CASE("duty follows the battery voltage it is given") {
  ControlLoop loop = configured();
  REQUIRE(loop.manual({0.5, 0}, ControllerMode::Paper, 10) == Status::Ok);
  const LoopOutput full = loop.step(0, 0, 22.2);
  ControlLoop other = configured();
  REQUIRE(other.manual({0.5, 0}, ControllerMode::Paper, 10) == Status::Ok);
  const LoopOutput half = other.step(0, 0, 11.1);
  CHECK(half.duty.b == doctest::Approx(2 * full.duty.b));
  CHECK(full.duty.b == doctest::Approx(full.volts.v.b / 22.2));
  const LoopOutput none = other.step(0, 0, 0);
  CHECK(none.duty.b == 0);
}

TEST_CASE("start, manual and configure refuse bad requests and change nothing") {
  ControlLoop loop = configured();
  CHECK(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 20) == Status::BadGain);  // 20 * 0.05 = 1
  CHECK(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 0) == Status::BadGain);
  // A gain that is feedback in name only: a denormal, and just under kRhoMin (0.1 1/s).
  CHECK(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 1.4e-45) == Status::BadGain);
  CHECK(loop.manual({0.1, 0}, ControllerMode::Paper, 0.0999) == Status::BadGain);
  CHECK(loop.state() == LoopState::Idle);
  CHECK(loop.start(TrajectoryKind::None, ControllerMode::Paper, 10) == Status::BadTrajectory);
  CHECK(loop.start(static_cast<TrajectoryKind>(6), ControllerMode::Paper, 10) == Status::BadTrajectory);
  CHECK(loop.start(TrajectoryKind::Straight, static_cast<ControllerMode>(3), 10) == Status::BadMode);
  CHECK(loop.manual({1.5, 0}, ControllerMode::Paper, 10) == Status::BadReference);
  CHECK(loop.manual({0, 10.5}, ControllerMode::Paper, 10) == Status::BadReference);
  CHECK(loop.manual({1.0, 0}, ControllerMode::Paper, 10) == Status::Ok);  // the limits pass
  CHECK(loop.manual({0, -10.0}, ControllerMode::Paper, 10) == Status::Ok);
  loop.stop();
  CHECK(loop.state() == LoopState::Idle);
  CHECK(loop.configure(Params(), 0.5) == Status::BadPeriod);
  Params bad;
  bad.geometry.r = -1;
  CHECK(loop.configure(bad, 0.05) == Status::BadGeometry);
  CHECK(loop.period() == doctest::Approx(0.05));
  CHECK(loop.manual({1.0, 0}, ControllerMode::Paper, 10) == Status::Ok);  // r still 0.04
  loop.stop();
  bad = Params();
  bad.limits.pwm = 0;
  CHECK(loop.configure(bad, 0.05) == Status::BadLimit);
  CHECK(loop.limits().pwm == doctest::Approx(0.95));
  CHECK(loop.configure(Params(), 0.02) == Status::Ok);
  CHECK(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 20) == Status::Ok);  // 0.4 < 1
}

TEST_CASE("manual reference: runs until stop; repeated calls only update y_d") {
  ControlLoop loop = configured();
  REQUIRE(loop.manual({0.5, 0}, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(loop.state() == LoopState::Manual);
  LoopOutput o = loop.step(0, 0, 22.2);
  o = loop.step(0, 0, 22.2);
  CHECK(o.ref.yd.a == doctest::Approx(0.5));
  CHECK(o.duty.a < 0);
  CHECK(o.duty.b > 0);
  REQUIRE(loop.manual({0.2, 1.0}, ControllerMode::Paper, 10) == Status::Ok);
  o = loop.step(0, 0, 22.2);
  CHECK(o.t == doctest::Approx(0.1));  // the run goes on
  CHECK(o.ref.yd.b == doctest::Approx(1.0));
  loop.stop();
  o = loop.step(0, 0, 22.2);
  CHECK(loop.state() == LoopState::Idle);
  CHECK(o.duty.a == 0);
  CHECK(o.volts.v_f.a == 0);
}

// A long Manual run (a joystick or `dwt drive` session of hours): t is the run's step count
// times the period, not a running sum. On the AVR `real` is binary32, and t += T rounds
// each step to the grid of ulp(t): at T = 5 ms ulp(t) is 2^-12 s from t = 2048 s (34 min),
// so a step adds 20 ulps = 4.88 ms (-2.3 %); from 2^17 s (36 h) half an ulp exceeds T and t
// stops. Natively (double) the sum only drifts by rounding, but the same rule shows: after
// n steps t must be exactly n x T, whatever n (here 2^20 steps, 87 min at 5 ms).
TEST_CASE("a long manual run: t is the step count times the period, exactly") {
  const real T = real(0.005);
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), T) == Status::Ok);
  REQUIRE(loop.manual({0, 0}, ControllerMode::Paper, 10) == Status::Ok);
  const uint32_t n = uint32_t(1) << 20;
  uint32_t wrong = 0;
  LoopOutput o = {};
  for (uint32_t i = 0; i <= n; ++i) {
    o = loop.step(0, 0, 22.2);  // the step's t is that of its start: i periods in
    if (o.t != real(i) * T) ++wrong;
  }
  CHECK(wrong == 0);
  CHECK(o.t == real(n) * T);
  // The same run after a stop and a new manual: t starts again from 0.
  loop.stop();
  REQUIRE(loop.manual({0, 0}, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(loop.step(0, 0, 22.2).t == 0);
  CHECK(loop.step(0, 0, 22.2).t == T);
}

// Each input's reference pose at its end against the displacement Appendix B states for it,
// from Fig. 22's pose (the origin, heading +y): the step and straight 2.0 m along the
// heading; rotation and circle a whole turn (2 pi more heading, back to the start); parking
// dy = 1.0 m along and dx = 1.0 m to the right of the heading (+x), which ends as it
// started. With no counts the robot itself stays put, so every run ends in the Hold phase
// (its time-out). Tolerances, at 50 ms and at 5 ms:
// - the step input's rate jumps, so its end is known to one sample, v T;
// - the 4-5-6-7 laws' rate and acceleration vanish at both ends, so the trapezoid of the
//   samples integrates them to far below 0.1 mm (0.1 mrad);
// - parking turns while it accelerates, so the arc steps of the reference pose make an
//   error of second order in T: from 50 ms to 5 ms it must fall at least 50-fold (a first-
//   order error would fall 10-fold) to below 0.1 mm.
TEST_CASE("every trajectory and mode runs to its end, where Appendix B puts it") {
  struct End {
    TrajectoryKind kind;
    double dx, dy, dth;
  };
  const End ends[] = {{TrajectoryKind::Step, 0, 2, 0},
                      {TrajectoryKind::Straight, 0, 2, 0},
                      {TrajectoryKind::Rotation, 0, 0, 2 * M_PI},
                      {TrajectoryKind::Circle, 0, 0, 2 * M_PI},
                      {TrajectoryKind::Parking, 1, 1, 0}};
  static_assert(sizeof(ends) / sizeof(ends[0]) == kTrajectoryCount - 1, "one end per input");
  const double periods[] = {0.05, 0.005};
  double parking_error[2][kControllerModeCount] = {};
  for (int pi = 0; pi < 2; ++pi)
    for (const End& e : ends)
      for (uint8_t m = 0; m < kControllerModeCount; ++m) {
        const double T = periods[pi];
        ControlLoop loop;
        REQUIRE(loop.configure(Params(), T) == Status::Ok);
        const double rho = e.kind == TrajectoryKind::Step ? 2.78 : 10;
        REQUIRE(loop.start(e.kind, static_cast<ControllerMode>(m), rho) == Status::Ok);
        int n = 0;
        LoopOutput o;
        do o = loop.step(0, 0, 22.2); while (!o.finished && ++n < 10000);
        CAPTURE(int(e.kind));
        CAPTURE(int(m));
        CAPTURE(T);
        CHECK(o.finished);
        CHECK(loop.state() == LoopState::Idle);
        CHECK(o.pose.x5 == 0);  // no counts: the robot did not move
        CHECK(o.pose.y5 == 0);
        const double err = std::fmax(std::fabs(o.ref_pose.x5 - e.dx),
                                     std::fmax(std::fabs(o.ref_pose.y5 - e.dy),
                                               std::fabs(o.ref_pose.th5 - (M_PI / 2 + e.dth))));
        if (e.kind == TrajectoryKind::Step) {
          CHECK(err <= default_spec(e.kind).v_max * T + 1e-9);
        } else if (e.kind == TrajectoryKind::Parking) {
          parking_error[pi][m] = err;
          if (pi == 1) {
            CHECK(err <= 1e-4);
            CHECK(err * 50 <= parking_error[0][m]);
          }
        } else {
          CHECK(err <= 1e-4);
        }
      }
}

TEST_CASE("reset_pose puts the loop back to Fig. 22 or any pose") {
  ControlLoop loop = configured();
  Pose p;
  p.x5 = 1;
  p.th5 = 0;
  p.alpha = 0.5;
  loop.reset_pose(p);
  const LoopOutput o = loop.step(0, 0, 22.2);
  CHECK(o.pose.x5 == doctest::Approx(1));
  CHECK(o.pose.alpha == doctest::Approx(0.5));
  CHECK(o.pose.th5 == doctest::Approx(0));
}


TEST_CASE("Hold: at the end of the step input the loop brakes the robot to rest, then stops") {
  ControlLoop loop = configured();
  REQUIRE(loop.start(TrajectoryKind::Step, ControllerMode::Paper, 2.78) == Status::Ok);
  MotorRig rig;
  const double T = 2.0;  // 2 m at 1 m/s
  LoopOutput o;
  int hold_steps = 0, driven_hold_steps = 0;
  double v5_at_end = 0, last_t = -1;
  for (int i = 0; i < 200; ++i) {
    const auto c = rig.advance(0.05);
    o = loop.step(c.first, c.second, rig.p.motor.battery);
    rig.duty = o.duty;
    if (o.finished) break;
    CHECK(o.t > last_t);  // t keeps advancing through the Hold phase
    last_t = o.t;
    if (o.t > T) {
      if (hold_steps == 0) v5_at_end = rig.v5();
      ++hold_steps;
      CHECK(loop.state() == LoopState::Trajectory);
      CHECK(loop.holding());
      CHECK(o.ref.yd.a == 0);
      CHECK(o.ref.yd.b == 0);
      const bool moving = std::fabs(o.thd.a) > 0.2 || std::fabs(o.thd.b) > 0.2;
      if (moving) CHECK((o.duty.a != 0 && o.duty.b != 0));  // still regulated, not cut
      if (o.duty.a != 0) ++driven_hold_steps;
    } else {
      CHECK(!loop.holding());
    }
  }
  MESSAGE("v5 at the end of the reference " << v5_at_end << " m/s, held " << hold_steps
                                            << " steps, v5 when finished " << rig.v5() << " m/s");
  CHECK(o.finished);
  CHECK(loop.state() == LoopState::Idle);
  CHECK(!loop.holding());
  CHECK(o.duty.a == 0);
  CHECK(o.duty.b == 0);
  CHECK(v5_at_end > 0.5);               // the robot was still moving when y_d dropped to 0
  CHECK(hold_steps >= 10);              // at least the 0.5 s of standing still
  CHECK(hold_steps <= 40);              // at most 2 s
  CHECK(driven_hold_steps > 5);         // and it was braked, not left to coast
  CHECK(std::fabs(rig.v5()) < 0.1 * v5_at_end);  // braked near rest when the motors are cut
}

TEST_CASE("Hold: ends after 2 s even while the wheels keep turning") {
  ControlLoop loop = configured();
  REQUIRE(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 10) == Status::Ok);
  const double T = 35.0 / 16 * 2.0;
  const int first_hold = int(std::floor(T / 0.05)) + 1;
  int finished_at = -1;
  for (int i = 0; i < 400; ++i) {
    // A wheel pushed by hand: ~2 rad/s on both motors, whatever the duty.
    const LoopOutput o = loop.step(-150, 150, 22.2);
    if (i >= first_hold && !o.finished) {
      CHECK(loop.holding());
      CHECK(o.duty.a != 0);
    }
    if (o.finished) {
      finished_at = i;
      break;
    }
  }
  CHECK(finished_at == first_hold + 40);  // 40 held steps = 2 s, then Idle
  CHECK(loop.state() == LoopState::Idle);
}

TEST_CASE("Hold: a new start or a manual reference during Hold ends it") {
  ControlLoop loop = configured();
  REQUIRE(loop.start(TrajectoryKind::Straight, ControllerMode::Paper, 10) == Status::Ok);
  LoopOutput o;
  do o = loop.step(-150, 150, 22.2); while (!loop.holding());
  REQUIRE(loop.start(TrajectoryKind::Rotation, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(!loop.holding());
  o = loop.step(0, 0, 22.2);
  CHECK(o.t == 0);
  do o = loop.step(-150, 150, 22.2); while (!loop.holding());
  REQUIRE(loop.manual({0.2, 0}, ControllerMode::Paper, 10) == Status::Ok);
  CHECK(!loop.holding());
  CHECK(loop.state() == LoopState::Manual);
}

TEST_CASE("V_f does not wind up while the torque is saturated: no overshoot on the step input") {
  // rho = 5: u = K e saturates the wheel torque for the first ~second of the step input.
  ControlLoop loop = configured();
  REQUIRE(loop.start(TrajectoryKind::Step, ControllerMode::Paper, 5) == Status::Ok);
  MotorRig rig;
  double max_v5 = 0, max_vf = 0;
  int saturated_steps = 0;
  LoopOutput o;
  for (int i = 0; i < 80; ++i) {
    const auto c = rig.advance(0.05);
    o = loop.step(c.first, c.second, rig.p.motor.battery);
    rig.duty = o.duty;
    max_v5 = std::fmax(max_v5, rig.v5());
    const bool saturated = std::fmax(std::fabs(o.cmd.tau.a), std::fabs(o.cmd.tau.b)) >=
                           0.999 * rig.p.limits.wheel_torque;
    if (saturated && o.t < 1.5) {  // the start of the step (its end saturates again)
      ++saturated_steps;
      // Held: V_f only as large as it was when the saturation began (zero here).
      max_vf = std::fmax(max_vf, std::fmax(std::fabs(o.volts.v_f.a), std::fabs(o.volts.v_f.b)));
    }
  }
  MESSAGE("torque saturated " << saturated_steps << " steps, max |V_f| then " << max_vf
                              << " V, max v5 " << max_v5 << " m/s");
  CHECK(saturated_steps >= 3);
  CHECK(max_vf == 0);
  // 1 m/s asked. With V_f integrating through the saturation (1.6 V by its end) this rig
  // overshot to 1.19 m/s (the simulated robot to 1.3); the PI tail after it leaves ~1.07.
  CHECK(max_v5 < 1.1);
}

// The firmware's loop is constant-initialized from its Params (LoopConstants folded by the
// compiler) and only given its period at run time; it must run exactly like a loop that
// configure() set up at run time.
constexpr Params kParams{};
constexpr LoopConstants kConstants(kParams);
static_assert(kConstants.rad_per_count > 0 && kConstants.rotor_map.det0 != 0,
              "LoopConstants fold at compile time");

TEST_CASE("a constant-initialized loop with set_period() equals a configured one") {
  static ControlLoop fixed(kParams);  // static: constant initialization, as in the firmware
  ControlLoop runtime;
  CHECK(fixed.start(TrajectoryKind::Circle, ControllerMode::Paper, 10) == Status::BadPeriod);
  REQUIRE(fixed.set_period(0.05) == Status::Ok);
  REQUIRE(runtime.configure(kParams, 0.05) == Status::Ok);
  for (int mode = 0; mode < 3; ++mode) {
    for (int kind = 1; kind <= 5; ++kind) {
      CAPTURE(mode);
      CAPTURE(kind);
      REQUIRE(fixed.start(TrajectoryKind(kind), ControllerMode(mode), 10) == Status::Ok);
      REQUIRE(runtime.start(TrajectoryKind(kind), ControllerMode(mode), 10) == Status::Ok);
      for (int i = 0; i < 60; ++i) {
        const int16_t c1 = int16_t(40 * i % 700 - 300), c2 = int16_t(25 * i % 500 - 200);
        const LoopOutput a = fixed.step(c1, c2, 22.2), b = runtime.step(c1, c2, 22.2);
        CHECK(a.duty.a == b.duty.a);
        CHECK(a.duty.b == b.duty.b);
        CHECK(a.volts.v_emf.a == b.volts.v_emf.a);
        CHECK(a.pose.x5 == b.pose.x5);
      }
    }
  }
  CHECK(fixed.set_period(0.5) == Status::BadPeriod);
  ControlLoop unset;
  CHECK(unset.set_period(0.05) == Status::BadPeriod);  // no Params: nothing to run
}

// The loop integrates th5 in [-pi, pi) and counts turns apart (float resolution on the
// AVR); what it reports must still be the continuous heading: each step's change equals
// the turn the measured wheel rates give, r/l5 (thd2 - thd1) T, with no 2 pi jump, over
// many turns either way.
TEST_CASE("spinning on the spot for many turns: th5 reported continuous") {
  for (const double w5 : {5.0, -5.0}) {
    CAPTURE(w5);
    const Params p;
    ControlLoop loop = configured();
    REQUIRE(loop.manual({0, w5}, ControllerMode::Paper, 10) == Status::Ok);
    const double k = p.geometry.l5 / (2 * p.geometry.r);
    const Vec2 c = exact_counts(p, 0, {-k * w5, k * w5}, 0.05);
    double prev = M_PI / 2, worst = 0;
    for (int i = 0; i < 2000; ++i) {
      if (i % 4 == 0) loop.manual({0, w5}, ControllerMode::Paper, 10);  // keep it alive
      const LoopOutput o = loop.step(int16_t(std::lround(c.a)), int16_t(std::lround(c.b)), 22.2);
      const double turn = p.geometry.r / p.geometry.l5 * (o.thd.b - o.thd.a) * 0.05;
      worst = std::fmax(worst, std::fabs(o.pose.th5 - prev - turn));
      prev = o.pose.th5;
    }
    CHECK(worst < 1e-9);
    CHECK(std::fabs(prev - M_PI / 2) > 400);  // more than 60 turns
    CHECK(std::fabs(prev - M_PI / 2) < 600);
  }
}

TEST_CASE("reset_pose keeps a heading of many turns") {
  ControlLoop loop = configured();
  Pose start;
  start.th5 = 100.0;
  loop.reset_pose(start);
  const LoopOutput o = loop.step(0, 0, 22.2);
  CHECK(o.pose.th5 == doctest::Approx(100.0).epsilon(1e-12));
}

// The voltage law's V_emf uses the mean speed the coming period will have (the measured
// mean of the last one carried by half a period of each period's commanded acceleration).
// Then the motors, driven through R and K_emf (MotorRig), give the torque the law asked
// for: over a period the wheel torque's mean is the commanded one, also in the first
// period of a start from rest. What is left is the speed's curvature within a period (the
// back-EMF lowers the current as the rotor speeds up). V_f is off here (k_i = 0): it adds
// torque on purpose, to take out a steady speed error.
TEST_CASE("V_emf: the motors give the commanded torque over each period, from rest on") {
  Params no_vf;
  no_vf.motor.k_i = 0;
  ControlLoop loop;
  REQUIRE(loop.configure(no_vf, 0.05) == Status::Ok);
  REQUIRE(loop.start(TrajectoryKind::Step, ControllerMode::Paper, 2.78) == Status::Ok);
  MotorRig rig;
  const double limit = rig.p.limits.wheel_torque;
  std::pair<int16_t, int16_t> c = {0, 0};
  double worst = 0;
  for (int i = 0; i < 30; ++i) {  // 1.5 s of the step input's 2 s
    const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
    rig.duty = o.duty;
    c = rig.advance(0.05);
    const Vec2 err = rig.mean_tau - o.cmd.tau;
    worst = std::fmax(worst, std::fmax(std::fabs(err.a), std::fabs(err.b)) / limit);
    if (i == 0) {  // the start: the step input asks for nearly the whole torque limit
      CHECK(std::fabs(o.cmd.tau.a) > 0.9 * limit);
      CHECK(std::fabs(err.a) <= 0.03 * std::fabs(o.cmd.tau.a));
      CHECK(std::fabs(err.b) <= 0.03 * std::fabs(o.cmd.tau.b));
      CHECK(std::fabs(rig.mean_tau.a) <= 1.01 * limit);  // not beyond the motors' limit
    }
  }
  MESSAGE("largest torque error over a period " << worst << " of the limit");
  CHECK(worst < 0.03);
}

// The torque map both ways round (kinematics.h): the rotor torques the loop asks for by
// virtual work give back, through wheel_torques_virtual_work, the wheel torques it wanted.
// Also with unequal gear trains, where det M(alpha) depends on alpha (test_kinematics).
TEST_CASE("torques_for inverts wheel_torques_virtual_work at any alpha") {
  const Params unequal = unequal_gears();
  REQUIRE(validate(unequal) == Status::Ok);
  for (const Params& p : {Params(), unequal})
  for (const double a : {0.0, 0.4, -1.1, 2.5}) {
    const MotorMap rotor(p, p.gears.gearhead);
    CAPTURE(a);
    CAPTURE(p.gears.n911);
    const Vec2 want = {0.03, -0.05};
    const Vec2 back =
        wheel_torques_virtual_work(p, std::sin(a), p.gears.gearhead * rotor.torques_for(std::sin(a), want));
    CHECK(back.a == doctest::Approx(want.a).epsilon(1e-12));
    CHECK(back.b == doctest::Approx(want.b).epsilon(1e-12));
  }
}

// A robot turning in place, its gear trains carrying torque either by eqs. 91-92 or by
// virtual work (MotorRig::virtual_work), the loop mapping it either way (Gears::virtual_work).
// When the two maps agree the motors give the torque asked, up to what the voltage law
// leaves (the same few per cent either way); a loop with eqs. 91-92 on the virtual-work
// robot gets 1 - 2 r/l5 = 0.6 of the turn it asks for, a 40 % error, as the energy
// balance says (test_model).
namespace {
double turn_torque_error(bool loop_vw, bool robot_vw) {
  Params lp;
  lp.motor.k_i = 0;
  lp.gears.virtual_work = loop_vw;
  ControlLoop loop;
  REQUIRE(loop.configure(lp, 0.05) == Status::Ok);
  REQUIRE(loop.start(TrajectoryKind::Rotation, ControllerMode::Paper, 10) == Status::Ok);
  MotorRig rig;
  rig.virtual_work = robot_vw;
  std::pair<int16_t, int16_t> c = {0, 0};
  double worst = 0, peak = 0;
  for (int i = 0; i < 40; ++i) {  // 2 s of the rotation's 2.75 s
    const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
    rig.duty = o.duty;
    c = rig.advance(0.05);
    const Vec2 err = rig.mean_tau - o.cmd.tau;
    peak = std::fmax(peak, std::fmax(std::fabs(o.cmd.tau.a), std::fabs(o.cmd.tau.b)));
    worst = std::fmax(worst, std::fmax(std::fabs(err.a), std::fabs(err.b)));
  }
  return worst / peak;
}
}  // namespace

TEST_CASE("a loop mapping torques by virtual work drives a virtual-work robot's turn") {
  const double report = turn_torque_error(false, false), vw = turn_torque_error(true, true);
  const double mismatched = turn_torque_error(false, true);
  MESSAGE("largest torque error over a period, of the peak asked: eqs. 91-92 both "
          << report << ", virtual work both " << vw << ", eqs. 91-92 on virtual work "
          << mismatched);
  CHECK(report < 0.05);
  CHECK(vw < 0.05);
  CHECK(std::fabs(vw - report) < 0.01);
  CHECK(mismatched > 0.3);
}

// alpha is estimated from the counts (eq. 103 with the loop's second-order step): a run
// from alpha = 0.5, where the v5 sin(alpha) / l0 term matters, against the fine
// integration that made the counts. The wheel rates come from a solve at the interval's
// mean sin(alpha), predicted from the last interval's change of alpha; the first interval
// has no prediction yet (alpha moves ~0.1 rad in it here), which leaves a few mrad of
// heading. Tolerances: 3 mrad of alpha, 5 mrad of heading, 5 mm. With the sin(alpha) of
// each interval's start the heading is 0.03-0.04 rad off after 1 s.
TEST_CASE("dead reckoning from counts while alpha moves: turning from alpha = 0.5") {
  for (const Vec2 thd : {Vec2{20, 10}, Vec2{-8, 16}, Vec2{24, 24}}) {
    CAPTURE(thd.a);
    CAPTURE(thd.b);
    CountedRun run;
    run.pose.alpha = 0.5;
    ControlLoop loop = configured();
    loop.reset_pose(run.pose);
    LoopOutput o;
    for (int i = 0; i < 20; ++i) {
      const auto c = run.period(thd, 0.05);
      o = loop.step(c.first, c.second, 22.2);
    }
    MESSAGE("alpha " << o.pose.alpha << " vs " << run.pose.alpha);
    CHECK(std::fabs(run.pose.alpha - 0.5) > 0.05);  // alpha did move
    CHECK(std::fabs(o.pose.alpha - run.pose.alpha) < 3e-3);
    CHECK(std::fabs(o.pose.th5 - run.pose.th5) < 5e-3);
    CHECK(std::fabs(o.pose.x5 - run.pose.x5) < 5e-3);
    CHECK(std::fabs(o.pose.y5 - run.pose.y5) < 5e-3);
  }
}

// The LS7184 count mode multiplies the counts; the loop divides them out again.
TEST_CASE("count mode x4: four times the counts, the same wheel rates") {
  Params p4;
  p4.encoder.ls7184_mode = 4;
  ControlLoop l1 = configured(), l4;
  REQUIRE(l4.configure(p4, 0.05) == Status::Ok);
  const Params p1;
  const Vec2 thd = {-10, 15};
  const Vec2 c1 = exact_counts(p1, 0, thd, 0.05), c4 = exact_counts(p4, 0, thd, 0.05);
  CHECK(c4.a == doctest::Approx(4 * c1.a));
  const LoopOutput o1 = l1.step(int16_t(std::lround(c1.a)), int16_t(std::lround(c1.b)), 22.2);
  const LoopOutput o4 = l4.step(int16_t(std::lround(c4.a)), int16_t(std::lround(c4.b)), 22.2);
  const double resolution = 2 * M_PI / (512 * 0.05 * p1.gears.gearhead);  // x1, per count
  CHECK(std::fabs(o4.thd.a - thd.a) < resolution / 4);
  CHECK(std::fabs(o4.thd.b - thd.b) < resolution / 4);
  CHECK(std::fabs(o1.thd.a - thd.a) < resolution);
}
