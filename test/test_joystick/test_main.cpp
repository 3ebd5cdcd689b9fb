// Joystick driving rules (issue 4, report §4): dead-man button 1, 200 ms timeout, the
// receiver-asleep report, detach, edge-triggered starts, mode buttons, scaling, dead zone.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <dwt/hid_parser.h>
#include <dwt/hid_report.h>
#include <dwt/joystick_driver.h>
#include <dwt/link.h>

#include "../hex_file.h"

#include <cstdlib>
#include <string>
#include <vector>

using dwt::ControllerMode;
using dwt::JoystickAction;
using dwt::JoystickConfig;
using dwt::JoystickDriver;
using dwt::TrajectoryKind;
using dwt::hid::Report;
namespace lk = dwt::link;

namespace {

const uint16_t B1 = 1u << 0;
uint16_t button(int n) { return uint16_t(1u << (n - 1)); }

Report rep(uint16_t buttons, int8_t x = 0, int8_t y = 0) {
  Report r = {};
  r.x = x;
  r.y = y;
  r.hat = dwt::hid::kHatCentred;
  r.buttons = buttons;
  return r;
}

JoystickConfig no_ramp() {
  JoystickConfig c;
  c.accel_v = 0;
  c.accel_w = 0;
  return c;
}

const uint32_t kPoll = 10000;  // 10 ms between reports [us]

}  // namespace

TEST_CASE("nothing moves without a fresh press of button 1") {
  JoystickDriver d(no_ramp());
  Report r = rep(0, 0, 127);
  CHECK(d.update(&r, 0).type == JoystickAction::None);  // stick forward, no button
  r = rep(B1, 0, 127);                                   // pressed now: an edge
  const JoystickAction a = d.update(&r, kPoll);
  CHECK(a.type == JoystickAction::Manual);
  CHECK(a.v5 == doctest::Approx(1.0));
  CHECK(d.armed());

  JoystickDriver held_at_start(no_ramp());  // held before the first report: no edge
  CHECK(held_at_start.update(&r, 0).type == JoystickAction::None);
  CHECK(held_at_start.update(&r, kPoll).type == JoystickAction::None);
  CHECK(!held_at_start.armed());
}

TEST_CASE("dead-man: releasing button 1 stops manual drive and reference inputs") {
  JoystickDriver d(no_ramp());
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(B1, 40, 60);
  CHECK(d.update(&r, kPoll).type == JoystickAction::Manual);
  r = rep(0, 40, 60);
  CHECK(d.update(&r, 2 * kPoll).type == JoystickAction::Stop);
  CHECK((d.faults() & lk::kFaultDeadman));
  CHECK(d.update(&r, 3 * kPoll).type == JoystickAction::None);  // Stop only once
  r = rep(B1);
  CHECK(d.update(&r, 4 * kPoll).type == JoystickAction::Manual);
  CHECK(!(d.faults() & lk::kFaultDeadman));  // cleared by the next press

  // a running trajectory: stick ignored while held, release stops it
  r = rep(B1 | button(8), 100, 100);
  JoystickAction a = d.update(&r, 5 * kPoll);
  CHECK(a.type == JoystickAction::Start);
  CHECK(a.kind == TrajectoryKind::Rotation);
  CHECK(d.update(&r, 6 * kPoll).type == JoystickAction::None);
  r = rep(0);
  CHECK(d.update(&r, 7 * kPoll).type == JoystickAction::Stop);
  CHECK(!d.moving());

  // releasing while idle is no "dead-man" event
  JoystickDriver e(no_ramp());
  r = rep(0);
  e.update(&r, 0);
  CHECK(e.update(&r, kPoll).type == JoystickAction::None);
  CHECK(e.faults() == 0);
}

TEST_CASE("buttons 6-10 start step, straight, rotation, circle, parking once per press") {
  const TrajectoryKind kinds[] = {TrajectoryKind::Step, TrajectoryKind::Straight,
                                  TrajectoryKind::Rotation, TrajectoryKind::Circle,
                                  TrajectoryKind::Parking};
  for (int b = 6; b <= 10; ++b) {
    CAPTURE(b);
    JoystickDriver d(no_ramp());
    Report r = rep(0);
    d.update(&r, 0);
    r = rep(uint16_t(B1 | button(b)));  // button 1 and the start button in one report
    JoystickAction a = d.update(&r, kPoll);
    CHECK(a.type == JoystickAction::Start);
    CHECK(a.kind == kinds[b - 6]);
    CHECK(a.mode == ControllerMode::Paper);
    CHECK(d.update(&r, 2 * kPoll).type == JoystickAction::None);  // still held: no restart
    r = rep(B1);
    CHECK(d.update(&r, 3 * kPoll).type == JoystickAction::None);  // released: still running
    r = rep(uint16_t(B1 | button(b)));
    CHECK(d.update(&r, 4 * kPoll).type == JoystickAction::Start);  // pressed again
  }
  JoystickDriver d(no_ramp());  // without button 1 a start button does nothing
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(button(7));
  CHECK(d.update(&r, kPoll).type == JoystickAction::None);
  r = rep(uint16_t(B1 | button(7)));  // 7 still held from before: only button 1 is an edge
  CHECK(d.update(&r, 2 * kPoll).type == JoystickAction::Manual);
}

TEST_CASE("buttons 2-4 select the controller mode, carried by later actions") {
  JoystickDriver d(no_ramp());
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(button(4));
  JoystickAction a = d.update(&r, kPoll);
  CHECK(a.type == JoystickAction::SetMode);
  CHECK(a.mode == ControllerMode::ComputedTorque);
  r = rep(0);
  CHECK(d.update(&r, 2 * kPoll).type == JoystickAction::None);
  r = rep(button(3));
  CHECK(d.update(&r, 3 * kPoll).mode == ControllerMode::Feedforward);
  r = rep(uint16_t(B1 | button(3) | button(9)));
  a = d.update(&r, 4 * kPoll);
  CHECK(a.type == JoystickAction::Start);
  CHECK(a.kind == TrajectoryKind::Circle);
  CHECK(a.mode == ControllerMode::Feedforward);
  r = rep(uint16_t(B1 | button(2)));  // during the run: mode changes, the run goes on
  a = d.update(&r, 5 * kPoll);
  CHECK(a.type == JoystickAction::SetMode);
  CHECK(a.mode == ControllerMode::Paper);
  CHECK(d.mode() == ControllerMode::Paper);
}

TEST_CASE("button 5 toggles chassis driving: Manual actions carry it, forward unless alpha is measured") {
  JoystickDriver d(no_ramp());
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(B1, 0, 64);  // press button 1, stick half forward: the planet-carrier
  JoystickAction a = d.update(&r, kPoll);
  CHECK(a.type == JoystickAction::Manual);
  CHECK_FALSE(a.chassis);
  r = rep(uint16_t(B1 | button(5)), 0, 64);  // button 5: the chassis from this report on
  a = d.update(&r, 2 * kPoll);
  CHECK(a.type == JoystickAction::Manual);
  CHECK(a.chassis);
  CHECK(a.v5 == doctest::Approx(64.0 / 127));
  r = rep(uint16_t(B1 | button(5)), 0, 64);  // held: no second toggle
  CHECK(d.update(&r, 3 * kPoll).chassis);
  r = rep(B1, 127, -127);                    // pulled back and right: the chassis stops
  a = d.update(&r, 4 * kPoll);               // going, w6 follows the stick
  CHECK(a.chassis);
  CHECK(a.v5 == 0);
  CHECK(a.w5 == doctest::Approx(-5.0));
  d.chassis_reverse = true;  // alpha measured (ControlLoop::alpha_sensed): it backs
  a = d.update(&r, 4 * kPoll + 1);
  CHECK(a.chassis);
  CHECK(a.v5 == doctest::Approx(-1.0));
  d.chassis_reverse = false;  // the readings stopped: forward only again
  a = d.update(&r, 4 * kPoll + 2);
  CHECK(a.v5 == 0);
  r = rep(B1);  // released and held again across a disarm: the toggle stays, like the mode
  d.update(&r, 5 * kPoll);
  d.disarm();
  CHECK(d.chassis());
  r = rep(0);
  d.update(&r, 6 * kPoll);
  r = rep(uint16_t(B1 | button(5)), 0, -127);  // a fresh press with button 5: back
  a = d.update(&r, 7 * kPoll);
  CHECK(a.type == JoystickAction::Manual);
  CHECK_FALSE(a.chassis);
  CHECK(a.v5 == doctest::Approx(-1.0));  // the planet-carrier may reverse
}

TEST_CASE("scaling endpoints: Y -> v5 +-1 m/s, X right -> negative w5 +-5 rad/s") {
  JoystickDriver d(no_ramp());
  Report r = rep(0);
  d.update(&r, 0);
  struct { int8_t x, y; double v5, w5; } cases[] = {
      {0, 127, 1.0, 0.0}, {0, -127, -1.0, 0.0}, {127, 0, 0.0, -5.0},
      {-127, 0, 0.0, 5.0}, {0, 0, 0.0, 0.0}, {-127, 127, 1.0, 5.0}};
  uint32_t t = 0;
  for (const auto& c : cases) {
    r = rep(B1, c.x, c.y);
    const JoystickAction a = d.update(&r, t += kPoll);
    REQUIRE(a.type == JoystickAction::Manual);
    CHECK(a.v5 == doctest::Approx(c.v5));
    CHECK(a.w5 == doctest::Approx(c.w5));
  }
}

TEST_CASE("rate limiter: v5 ramps at accel_v, w5 at accel_w; the dead-man does not ramp") {
  JoystickDriver d;  // defaults: 3 m/s^2, 10 rad/s^2
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(B1, 127, 127);
  JoystickAction a = d.update(&r, kPoll);
  CHECK(a.v5 == doctest::Approx(0.03));   // 3 m/s^2 * 10 ms
  CHECK(a.w5 == doctest::Approx(-0.1));   // 10 rad/s^2 * 10 ms
  uint32_t t = kPoll;
  for (int i = 0; i < 60; ++i) a = d.update(&r, t += kPoll);
  CHECK(a.v5 == doctest::Approx(1.0));    // reached after 1/3 s
  CHECK(a.w5 == doctest::Approx(-5.0));   // reached after 1/2 s
  r = rep(0, 127, 127);
  CHECK(d.update(&r, t += kPoll).type == JoystickAction::Stop);
}

TEST_CASE("no report for 200 ms: stop once, flag, and re-arm only by a fresh press") {
  JoystickDriver d(no_ramp());
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(B1, 0, 127);
  CHECK(d.update(&r, kPoll).type == JoystickAction::Manual);
  CHECK(d.update(nullptr, kPoll + 200000).type == JoystickAction::None);  // exactly 200 ms
  CHECK(d.update(nullptr, kPoll + 200001).type == JoystickAction::Stop);
  CHECK((d.faults() & lk::kFaultJoystickLost));
  CHECK(d.update(nullptr, kPoll + 300000).type == JoystickAction::None);  // once
  // the link returns with button 1 still held: no motion until it is pressed again
  CHECK(d.update(&r, kPoll + 310000).type == JoystickAction::None);
  CHECK(!(d.faults() & lk::kFaultJoystickLost));
  CHECK(!d.armed());
  r = rep(0);
  CHECK(d.update(&r, kPoll + 320000).type == JoystickAction::None);
  r = rep(B1, 0, 127);
  CHECK(d.update(&r, kPoll + 330000).type == JoystickAction::Manual);

  // a late report (no nullptr polls in between) is a loss too
  const JoystickAction a = d.update(&r, kPoll + 600000);
  CHECK(a.type == JoystickAction::Stop);
  CHECK((d.faults() & lk::kFaultJoystickLost));  // visible at least until the next call
  CHECK(d.update(&r, kPoll + 610000).type == JoystickAction::None);

  // the clock wraps
  JoystickDriver w(no_ramp());
  r = rep(0);
  w.update(&r, 0xFFFFFFF0u);
  r = rep(B1);
  CHECK(w.update(&r, 0x00000100u).type == JoystickAction::Manual);
  CHECK(w.update(nullptr, 0x00000100u + 199000).type == JoystickAction::None);
}

TEST_CASE("detach stops") {
  JoystickDriver d(no_ramp());
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(B1, 0, 50);
  CHECK(d.update(&r, kPoll).type == JoystickAction::Manual);
  CHECK(d.detach().type == JoystickAction::Stop);
  CHECK((d.faults() & lk::kFaultJoystickLost));
  CHECK(d.update(nullptr, 10 * 1000000u).type == JoystickAction::None);  // no timeout armed
}


TEST_CASE("the sleeping receiver's report is a lost link (synthetic Freedom 2.4 layout)") {
  const std::vector<uint8_t> desc = load_hex("freedom24-synthetic.hex");
  dwt::hid::Layout l;
  REQUIRE(dwt::hid::parse(desc.data(), uint16_t(desc.size()), l) == dwt::hid::Error::Ok);
  // X 1023 (full right), Y 512, hat centred, Rz 128, buttons 0 / 1.
  const uint8_t idle[] = {0xFF, 0x03, 0x88, 0x80, 0x00, 0x00, 0x00};
  const uint8_t drive[] = {0xFF, 0x03, 0x88, 0x80, 0x01, 0x00, 0x00};
  const uint8_t asleep[] = {0x00, 0x02, 0x88, 0x80, 0x00, 0x00, 0x00};
  Report r;
  JoystickDriver d(no_ramp());
  REQUIRE(dwt::hid::decode(l, idle, sizeof idle, r) == dwt::hid::Error::Ok);
  CHECK(d.update(&r, 0).type == JoystickAction::None);
  REQUIRE(dwt::hid::decode(l, drive, sizeof drive, r) == dwt::hid::Error::Ok);
  JoystickAction a = d.update(&r, kPoll);
  CHECK(a.type == JoystickAction::Manual);
  CHECK(a.w5 == doctest::Approx(-5.0));
  REQUIRE(dwt::hid::decode(l, asleep, sizeof asleep, r) == dwt::hid::Error::Ok);
  CHECK(r.asleep);
  CHECK(d.update(&r, 2 * kPoll).type == JoystickAction::Stop);
  CHECK((d.faults() & lk::kFaultJoystickLost));
  CHECK(d.update(&r, 3 * kPoll).type == JoystickAction::None);  // still asleep: once
  CHECK(d.update(nullptr, 3 * kPoll + 100000).type == JoystickAction::None);
  // Awake again with button 1 down: it may have been held through the loss, so it has
  // to be seen released and pressed again.
  REQUIRE(dwt::hid::decode(l, drive, sizeof drive, r) == dwt::hid::Error::Ok);
  CHECK(d.update(&r, 4 * kPoll).type == JoystickAction::None);
  CHECK(d.faults() == 0);
  REQUIRE(dwt::hid::decode(l, idle, sizeof idle, r) == dwt::hid::Error::Ok);
  CHECK(d.update(&r, 5 * kPoll).type == JoystickAction::None);
  REQUIRE(dwt::hid::decode(l, drive, sizeof drive, r) == dwt::hid::Error::Ok);
  CHECK(d.update(&r, 6 * kPoll).type == JoystickAction::Manual);

  // Dead zone through the decoder: X = 530 of 0..1023 reads 0, so w5 = 0.
  const uint8_t small[] = {0x12, 0x02, 0x88, 0x80, 0x01, 0x00, 0x00};
  REQUIRE(dwt::hid::decode(l, small, sizeof small, r) == dwt::hid::Error::Ok);
  CHECK(r.raw_x == 530);
  CHECK(r.x == 0);
  CHECK(d.update(&r, 7 * kPoll).w5 == doctest::Approx(0.0));
}

TEST_CASE("disarm: another controller took over; motion needs a fresh press, no fault") {
  JoystickDriver d(no_ramp());
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(uint16_t(B1), 0, 127);
  REQUIRE(d.update(&r, kPoll).type == JoystickAction::Manual);
  d.disarm();  // e.g. the host's Stop
  CHECK(!d.armed());
  CHECK(!d.moving());
  CHECK(d.faults() == 0);
  // Button 1 and the stick still held: nothing, for as long as they stay held.
  for (uint32_t t = 2 * kPoll; t < 10 * kPoll; t += kPoll)
    CHECK(d.update(&r, t).type == JoystickAction::None);
  r = rep(uint16_t(B1 | button(9)));  // a start button held through the disarm is no edge
  CHECK(d.update(&r, 10 * kPoll).type == JoystickAction::None);
  r = rep(0);
  CHECK(d.update(&r, 11 * kPoll).type == JoystickAction::None);  // released: no Stop due
  r = rep(uint16_t(B1), 0, 127);
  CHECK(d.update(&r, 12 * kPoll).type == JoystickAction::Manual);  // the fresh press
}

TEST_CASE("stale reports (fed again on a NAK) keep driving but do not prove the link") {
  const JoystickConfig c = no_ramp();
  JoystickDriver d(c);
  Report r = rep(0);
  d.update(&r, 0);
  r = rep(uint16_t(B1), 0, 127);
  REQUIRE(d.update(&r, kPoll).type == JoystickAction::Manual);  // the last fresh report
  // NAKs every 10 ms: the last report still drives...
  uint32_t t = kPoll;
  JoystickAction a = {};
  while ((t += kPoll) <= kPoll + c.timeout_us) {
    a = d.update(&r, t, false);
    REQUIRE(a.type == JoystickAction::Manual);
  }
  // ...until timeout_us after the last fresh one: lost, whatever the NAKs say.
  a = d.update(&r, t, false);
  CHECK(a.type == JoystickAction::Stop);
  CHECK((d.faults() & lk::kFaultJoystickLost));
  // Further NAKs neither clear the loss nor stop again; a fresh report clears it.
  CHECK(d.update(&r, t + kPoll, false).type == JoystickAction::None);
  CHECK((d.faults() & lk::kFaultJoystickLost));
  CHECK(d.update(&r, t + 2 * kPoll).type == JoystickAction::None);  // held through the loss
  CHECK(!(d.faults() & lk::kFaultJoystickLost));
  // A stale report before any fresh one starts nothing.
  JoystickDriver e(c);
  CHECK(e.update(&r, 0, false).type == JoystickAction::None);
  CHECK(e.update(&r, 10 * c.timeout_us, false).type == JoystickAction::None);
  CHECK(e.faults() == 0);
}
