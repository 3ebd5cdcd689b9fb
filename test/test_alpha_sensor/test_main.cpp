// The alpha sensor (dwt/alpha_sensor.h): the AS5047P's frames against the datasheet's
// layout (even parity over bits 0-14 in bit 15, bit 14 read / error flag, 14 bits of
// address or data), the angle it reads as alpha, and the loop taking a measured alpha.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <cmath>

#include "dwt/alpha_sensor.h"
#include "dwt/control_loop.h"

using namespace dwt;

namespace {
int ones(unsigned v) { return __builtin_popcount(v); }
const double kCount = 2 * M_PI / 16384;  // one count of the sensor [rad]
}  // namespace

TEST_CASE("read commands: read bit and even parity, worked out by hand for four") {
  // ANGLECOM 0x3FFF: 14 ones + the read bit = 15, odd, so the parity bit is set.
  CHECK(as5047::read_command(as5047::kAngleCom) == 0xFFFF);
  // DIAAGC 0x3FFC: 12 + 1 = 13, odd.
  CHECK(as5047::read_command(as5047::kDiaagc) == 0xFFFC);
  // ERRFL 0x0001: 1 + 1 = 2, even: no parity bit.
  CHECK(as5047::read_command(as5047::kErrfl) == 0x4001);
  CHECK(as5047::read_command(as5047::kNop) == 0xC000);
  for (unsigned a = 0; a < 0x4000; ++a) {
    const uint16_t c = as5047::read_command(uint16_t(a));
    CHECK((c & 0x7FFF) == (0x4000 | a));
    CHECK(ones(c) % 2 == 0);
  }
}

TEST_CASE("answers: the data unless the parity is odd or the error flag is set") {
  for (unsigned f = 0; f < 0x10000; ++f) {
    const bool good = ones(f) % 2 == 0 && !(f & 0x4000);
    CHECK(as5047::data_of(uint16_t(f)) == (good ? int(f & 0x3FFF) : -1));
  }
}

TEST_CASE("diagnostics: LF set, COF, MAGH and MAGL clear") {
  CHECK(as5047::diag_ok(0x0180));   // the power-up value: LF, AGC 0x80
  CHECK(as5047::diag_ok(0x01FF));
  CHECK(!as5047::diag_ok(0x0000));  // MISO held low (no sensor): LF clear
  CHECK(!as5047::diag_ok(0x0080));  // offset loop not finished
  CHECK(!as5047::diag_ok(0x0380));  // CORDIC overflow
  CHECK(!as5047::diag_ok(0x0580));  // magnet too strong
  CHECK(!as5047::diag_ok(0x09FF));  // magnet too weak
}

TEST_CASE("alpha from the angle: zero, a quarter turn either sense, the wrap") {
  CHECK(alpha_of_reading(5000, 5000, false) == 0);
  CHECK(alpha_of_reading(5000 + 4096, 5000, false) == doctest::Approx(M_PI / 2));
  CHECK(alpha_of_reading(5000 + 4096, 5000, true) == doctest::Approx(-M_PI / 2));
  CHECK(alpha_of_reading(100, 16000, false) == doctest::Approx(484 * kCount));  // 384 + 100
  CHECK(alpha_of_reading(100, 16000, true) == doctest::Approx(-484 * kCount));
  CHECK(alpha_of_reading(5000 + 8192, 5000, false) == doctest::Approx(-M_PI));  // [-pi, pi)
  for (unsigned angle = 0; angle < 16384; angle += 7) {
    const real a = alpha_of_reading(uint16_t(angle), 3333, false);
    CHECK(a >= -M_PI);
    CHECK(a < M_PI);
    // The counts ahead of zero, mod a turn.
    const long counts = std::lround(a / kCount);
    CHECK(((counts % 16384) + 16384) % 16384 == (long(angle) - 3333 + 16384) % 16384);
  }
}

TEST_CASE("AlphaCounter: alpha continuous over turns, either sense, from any zero") {
  for (const bool reversed : {false, true})
    for (const uint16_t zero : {uint16_t(0), uint16_t(5000), uint16_t(16383)}) {
      CAPTURE(reversed);
      CAPTURE(zero);
      AlphaCounter c;
      // alpha from -0.5 rad up through three turns and back down past its start, in steps
      // of 0.3 rad (about 782 counts: far less than half a turn).
      double truth = -0.5;
      for (int i = 0; i < 140; ++i) {
        truth += (i < 70 ? 0.3 : -0.3);
        const double turn = truth / (2 * M_PI) - std::floor(truth / (2 * M_PI));
        const long counts = long(std::floor(turn * 16384));  // what the sensor reads
        const uint16_t angle =
            uint16_t(((reversed ? -counts : counts) + zero + 4 * 16384) % 16384);
        const real got = c.update(angle, zero, reversed);
        if (i == 0)  // the first on alpha_of_reading's branch, here truth's own
          CHECK(got == doctest::Approx(alpha_of_reading(angle, zero, reversed)));
        // Within the one count that floor() drops (more for the reversed sense's rounding).
        CHECK(std::fabs(got - truth) <= 1.01 * kCount);
      }
      c.restart();  // a new zero or sense: starts over on the first reading's branch
      CHECK(c.update(zero, zero, reversed) == 0);
    }
}

TEST_CASE("the loop takes the measured alpha, and dead-reckons between readings") {
  ControlLoop loop;
  REQUIRE(loop.configure(Params(), 0.05) == Status::Ok);
  loop.reset_pose({0, 0, 0, 2.9});
  CHECK(!loop.alpha_sensed());
  const double battery = Params().motor.battery;
  for (const double a : {3.0, 3.1, 3.2, 3.3, 3.4}) {
    loop.measure_alpha(real(a));
    const LoopOutput o = loop.step(0, 0, battery);
    CHECK(o.pose.alpha == a);
    CHECK(loop.alpha_sensed());
  }
  // No reading: eq. 103 with the robot standing still keeps alpha where it was.
  CHECK(loop.step(0, 0, battery).pose.alpha == 3.4);
  // kAlphaFreshTime: 5 steps at 50 ms after the last reading, then no longer sensed.
  for (int i = 0; i < 3; ++i) {
    loop.step(0, 0, battery);
    CHECK(loop.alpha_sensed());
  }
  loop.step(0, 0, battery);
  CHECK(!loop.alpha_sensed());
  // A reading is for one step only.
  loop.measure_alpha(1.0);
  CHECK(loop.step(0, 0, battery).pose.alpha == 1.0);
  CHECK(loop.step(0, 0, battery).pose.alpha == 1.0);
  // At 5 ms: 50 steps.
  REQUIRE(loop.set_period(0.005) == Status::Ok);
  loop.measure_alpha(1.0);
  loop.step(0, 0, battery);
  for (int i = 1; i < 50; ++i) loop.step(0, 0, battery);
  CHECK(loop.alpha_sensed());
  loop.step(0, 0, battery);
  CHECK(!loop.alpha_sensed());
}
