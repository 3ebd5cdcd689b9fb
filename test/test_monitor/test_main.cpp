#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>

#include "dwt/motor_rig.h"
#include "dwt/feedback_monitor.h"

using namespace dwt;
using dwt::MotorRig;

namespace {

const double kTorqueLimit = 0.1165;  // [N m] per wheel, report §3.6 (Limits::wheel_torque)

// The voltage limit and the no-load rotor speed it gives, from the Params' fields.
double v_lim(const Params& p) { return std::fmin(p.limits.voltage, p.limits.pwm * p.motor.battery); }
double w_top(const Params& p) { return v_lim(p) / p.motor.k_emf; }

LoopOutput drive(double v1, double w1, double v2 = 0, double w2 = 0) {
  LoopOutput o = {};
  o.volts.v = {v1, v2};
  o.phid = {w1, w2};
  return o;
}

// One step of the monitor against the default wheel torque limit.
uint8_t feed(FeedbackMonitor& m, const LoopOutput& o) { return m.update(o, kTorqueLimit); }

FeedbackMonitor monitor(double period) {
  FeedbackMonitor m{Params()};
  m.set_period(period);
  return m;
}

// Steps until the first trip (0: none within n).
int steps_to_trip(FeedbackMonitor& m, int n, LoopOutput (*at)(int)) {
  for (int i = 1; i <= n; ++i)
    if (feed(m, at(i))) return i;
  return 0;
}

}  // namespace

TEST_CASE("thresholds: 20 % and 5 % of the voltage limit, 2 % of its no-load speed") {
  const Params p;
  const FeedbackMonitor m{p};
  CHECK(v_lim(p) == doctest::Approx(21.0));  // 21 V rating below 0.95 x 22.2 V
  CHECK(m.silent_voltage() == doctest::Approx(0.2 * v_lim(p)));
  CHECK(m.reversed_voltage() == doctest::Approx(0.05 * v_lim(p)));
  CHECK(m.min_speed() == doctest::Approx(0.02 * w_top(p)));
  CHECK(m.min_speed() == doctest::Approx(0.02 * 21.0 / 0.019));  // 22.1 rad/s at the rotor
}

TEST_CASE("silent: driven hard with the encoder still trips after 0.25 s, at every period") {
  for (const double T : {0.05, 0.02, 0.005}) {
    CAPTURE(T);
    FeedbackMonitor m = monitor(T);
    const int expected = int(std::lround(0.25 / T));
    for (int i = 1; i < expected; ++i) REQUIRE(feed(m, drive(5.0, 0.0)) == 0);
    CHECK(feed(m, drive(5.0, 0.0)) == kTripSilent1);  // 5 V: above 20 % of 21 V
    // Latched: it stays tripped whatever comes next, until reset().
    CHECK(feed(m, drive(0, 0)) == kTripSilent1);
    m.reset();
    CHECK(feed(m, drive(0, 0)) == 0);
  }
}

TEST_CASE("silent: a count that moves starts it over; a voltage below the threshold pauses it") {
  const Params p;
  FeedbackMonitor m = monitor(0.05);
  const double w_min = 0.02 * w_top(p), v_hard = 0.2 * v_lim(p);
  for (int i = 0; i < 100; ++i) {
    // Four steps still, the fifth turning just past the threshold: never five in a row.
    const bool moving = i % 5 == 4;
    REQUIRE(feed(m, drive(-8.0, moving ? -1.01 * w_min : 0.0)) == 0);
  }
  for (int i = 0; i < 100; ++i)  // just below the voltage that counts as hard
    REQUIRE(feed(m, drive(0.99 * v_hard, 0.0, -0.99 * v_hard, 0.0)) == 0);
  // Motor 2 alone; negative volts count by magnitude. Three steps hard, ten below the
  // threshold (paused, not cleared), then the fifth hard step trips.
  for (int i = 0; i < 3; ++i) REQUIRE(feed(m, drive(0, 0, -1.01 * v_hard, 0.5 * w_min)) == 0);
  for (int i = 0; i < 10; ++i) REQUIRE(feed(m, drive(0, 0, -0.5 * v_hard, 0.5 * w_min)) == 0);
  REQUIRE(feed(m, drive(0, 0, -1.01 * v_hard, 0.5 * w_min)) == 0);
  CHECK(feed(m, drive(0, 0, -1.01 * v_hard, 0.5 * w_min)) == kTripSilent2);
}

TEST_CASE("reversed: speeding up against the drive trips after 0.3 s; holding speed does too") {
  const Params p;
  const double w_min = 0.02 * w_top(p);
  FeedbackMonitor m = monitor(0.05);
  // V > 0 while the measured speed grows negative (UP/DN swapped on a motor driven forward).
  auto growing = [](int i) { return drive(6.0, -30.0 - 10.0 * i); };
  CHECK(steps_to_trip(m, 50, growing) == 6);
  CHECK(feed(m, drive(0, 0)) == kTripReversed1);

  m.reset();
  auto steady = [](int) { return drive(0, 0, -3.0, 200.0); };  // a plateau on motor 2
  CHECK(steps_to_trip(m, 50, steady) == 6);

  m.reset();
  // Below either threshold it is not judged: a small voltage or a slow motor.
  for (int i = 0; i < 100; ++i) REQUIRE(feed(m, drive(0.9 * 0.05 * v_lim(p), -500.0)) == 0);
  // (a slow motor at a hard voltage is the silent signature's, not this one's: 3 V here)
  for (int i = 0; i < 100; ++i) REQUIRE(feed(m, drive(-3.0, 0.9 * w_min)) == 0);
}

TEST_CASE("reversed: braking a motor at full voltage against its motion never trips") {
  // A DC motor plugged at -v_lim from 1,000 rad/s: J dw/dt = K i, i = (V - K w) / R, with a
  // reflected inertia that takes it to rest in about a second. Driven against its motion
  // it slows every step, through zero, and then turns the drive's way (same signs).
  const Params p;
  const double K = p.motor.k_emf, R = p.motor.resistance, V = -v_lim(p);
  const double J = 1.0 * K * (v_lim(p) + K * 1000.0) / R / 1000.0;  // ~1 s to stop
  for (const double T : {0.05, 0.005}) {
    CAPTURE(T);
    FeedbackMonitor m = monitor(T);
    double w = 1000.0;
    bool crossed = false;
    for (int i = 0; i < int(3.0 / T); ++i) {
      // The step measures the mean speed of the period it closes.
      double sum = 0;
      const int sub = 100;
      for (int k = 0; k < sub; ++k) {
        w += (T / sub) * K * (V - K * w) / (R * J);
        sum += w;
      }
      crossed = crossed || w < 0;
      REQUIRE(feed(m, drive(V, sum / sub)) == 0);
    }
    CHECK(crossed);  // it did reverse within the 3 s
  }
}

LoopOutput pushing(double tau1, double thd1, double tau2 = 0, double thd2 = 0) {
  LoopOutput o = drive(0, 0);
  o.cmd.tau = {tau1, tau2};
  o.thd = {thd1, thd2};
  return o;
}

TEST_CASE("stalled: a fifth of the torque limit on a still wheel trips after 1.5 s, every period") {
  for (const double T : {0.05, 0.02, 0.005}) {
    CAPTURE(T);
    FeedbackMonitor m = monitor(T);
    const int expected = int(std::lround(1.5 / T));
    // Either sign; just under 0.5 rad/s of wheel rate is still, just over a fifth of the
    // limit is hard.
    for (int i = 1; i < expected; ++i)
      REQUIRE(feed(m, pushing(i % 2 ? 0.21 * kTorqueLimit : -0.21 * kTorqueLimit,
                              0.49 * (i % 3 - 1))) == 0);
    CHECK(feed(m, pushing(0.21 * kTorqueLimit, 0.0)) == kTripStalled1);
    CHECK(feed(m, pushing(0, 0)) == kTripStalled1);  // latched until reset
    m.reset();
    CHECK(feed(m, pushing(0, 0)) == 0);
  }
}

TEST_CASE("stalled: a turning wheel starts it over; a torque below a fifth of the limit pauses it") {
  FeedbackMonitor m = monitor(0.05);  // 30 steps
  for (int i = 0; i < 29; ++i) REQUIRE(feed(m, pushing(0, 0, kTorqueLimit, 0)) == 0);
  REQUIRE(feed(m, pushing(0, 0, kTorqueLimit, 0.51)) == 0);  // it turned: over
  for (int i = 0; i < 29; ++i) REQUIRE(feed(m, pushing(0, 0, kTorqueLimit, 0)) == 0);
  for (int i = 0; i < 60; ++i) REQUIRE(feed(m, pushing(0, 0, 0.19 * kTorqueLimit, 0)) == 0);
  CHECK(feed(m, pushing(0, 0, kTorqueLimit, 0)) == kTripStalled2);  // the 30th hard step
  // A NaN rate is not still evidence; a NaN torque on a still wheel counts as hard (the
  // loop is broken either way: stopping is the safe side).
  FeedbackMonitor n = monitor(0.05);
  for (int i = 0; i < 100; ++i) REQUIRE(feed(n, pushing(kTorqueLimit, NAN)) == 0);
  for (int i = 0; i < 29; ++i) REQUIRE(feed(n, pushing(0, 0, NAN, 0)) == 0);
  CHECK(feed(n, pushing(0, 0, NAN, 0)) == kTripStalled2);
}

TEST_CASE("NaN volts or speeds do not count as still or reversed evidence of a fault") {
  FeedbackMonitor m = monitor(0.05);
  for (int i = 0; i < 100; ++i) REQUIRE(feed(m, drive(NAN, NAN, 5.0, NAN)) == 0);
}

namespace {

// One closed-loop run of the ControlLoop on the MotorRig, the monitor fed like the
// firmware feeds it (every step that drives; reset while Idle). Returns the first trip's
// bits and when (s, from the start); the run's end if none.
struct Run {
  uint8_t trip = 0;
  double t = 0;
  bool finished = false;
  double travel = 0;  // planet-carrier distance from the start when it ended [m]
};

// kind None: a Manual `manual` (v5, w5) held for the 20 s instead of a reference input.
Run run(TrajectoryKind kind, ControllerMode mode, double T, MotorRig& rig,
        double cut_at = -1, int cut = 0, int block = 0, Vec2 manual = {0, 0}) {
  ControlLoop loop;
  REQUIRE(loop.configure(rig.p, T) == Status::Ok);
  FeedbackMonitor m{rig.p};
  m.set_period(T);
  if (kind == TrajectoryKind::None)
    REQUIRE(loop.manual(manual, mode, 10) == Status::Ok);
  else
    REQUIRE(loop.start(kind, mode, kind == TrajectoryKind::Step ? 2.78 : 10) == Status::Ok);
  const double x0 = rig.plant.x5, y0 = rig.plant.y5;
  std::pair<int16_t, int16_t> c = {0, 0};
  Run r;
  for (int i = 0; i < int(20.0 / T); ++i) {
    if (cut_at >= 0 && i * T >= cut_at) rig.cut = cut, rig.blocked = block;
    const LoopOutput o = loop.step(c.first, c.second, rig.p.motor.battery);
    r.t = (i + 1) * T;
    if (loop.state() == LoopState::Idle) {
      r.finished = o.finished;
      break;
    }
    r.trip = m.update(o, rig.p.limits.wheel_torque);
    if (r.trip) break;
    rig.duty = o.duty;
    c = rig.advance(T);
  }
  r.travel = std::hypot(rig.plant.x5 - x0, rig.plant.y5 - y0);
  return r;
}

}  // namespace

TEST_CASE("healthy closed loop: no trip on any trajectory, mode or period") {
  for (const double T : {0.05, 0.005})
    for (uint8_t k = 1; k < kTrajectoryCount; ++k)
      for (uint8_t mode = 0; mode < kControllerModeCount; ++mode) {
        CAPTURE(T);
        CAPTURE(int(k));
        CAPTURE(int(mode));
        MotorRig rig;
        const Run r = run(TrajectoryKind(k), ControllerMode(mode), T, rig);
        CHECK(r.trip == 0);
        CHECK(r.finished);
      }
}

TEST_CASE("a reversed encoder trips its motor's bit within a second, the robot barely moved") {
  for (const int motor : {1, 2})
    for (const double T : {0.05, 0.005}) {
      CAPTURE(motor);
      CAPTURE(T);
      MotorRig rig;
      rig.reversed = motor;
      const Run r = run(TrajectoryKind::Straight, ControllerMode::Paper, T, rig);
      CHECK(r.trip == (motor == 1 ? kTripReversed1 : kTripReversed2));
      CHECK(r.t < 1.0);
      // The straight run's reference covers 2 m; the trip comes after a few cm.
      CHECK(r.travel < 0.1);
    }
}

TEST_CASE("an encoder unplugged mid-run trips silent within half a second of the cut") {
  for (const int motor : {1, 2})
    for (const double T : {0.05, 0.005}) {
      CAPTURE(motor);
      CAPTURE(T);
      MotorRig rig;
      const double cut_at = 1.5;  // mid-run, at speed
      const Run r = run(TrajectoryKind::Straight, ControllerMode::Paper, T, rig, cut_at, motor);
      CHECK(r.trip == (motor == 1 ? kTripSilent1 : kTripSilent2));
      // Once cut, the count of the period after it is 0: at least 0.25 s of those while
      // driven hard. The loop's voltage on that motor dips below the threshold now and
      // then (at 5 ms), which pauses the count: half a second is the requirement.
      CHECK(r.t >= cut_at + 0.25);
      CHECK(r.t <= cut_at + 0.5);
    }
}

TEST_CASE("a wheel blocked on the floor while driving trips its stall bit, not an encoder's") {
  // A Manual at 0.3 m/s (7.5 rad/s per wheel): the loop's torque on the blocked wheel is
  // rho I (7.5 rad/s - 0) plus the coupling, about a quarter of the limit; healthy, the
  // same drive runs its 20 s without a trip.
  const Vec2 drive_at = {0.3, 0};
  for (const double T : {0.05, 0.005}) {
    CAPTURE(T);
    MotorRig healthy;
    const Run h = run(TrajectoryKind::None, ControllerMode::Paper, T, healthy, -1, 0, 0,
                      drive_at);
    CHECK(h.trip == 0);
    CHECK(h.t == doctest::Approx(20.0));
    for (const int wheel : {1, 2}) {
      CAPTURE(wheel);
      MotorRig rig;
      const double block_at = 2.0;
      const Run r = run(TrajectoryKind::None, ControllerMode::Paper, T, rig, block_at, 0,
                        wheel, drive_at);
      MESSAGE("wheel " << wheel << " blocked at " << block_at << " s, " << T * 1000
                       << " ms: tripped at " << r.t << " s");
      CHECK(r.trip == (wheel == 1 ? kTripStalled1 : kTripStalled2));
      // 1.5 s of it, and the steps where the torque dips below a fifth of the limit (at
      // 5 ms it took 2.6 s in all when this was written): within 3 s.
      CHECK(r.t >= block_at + 1.5);
      CHECK(r.t <= block_at + 3.0);
    }
  }
}
