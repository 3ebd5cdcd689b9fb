#include "commands.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <dwt/link.h>
#include <string.h>

#include "atomic.h"
#include "control_task.h"
#include "motor_driver.h"
#include "settings.h"
#include "time_base.h"
#include "usb_host.h"

namespace commands {
namespace {
using namespace dwt::link;

// design.md command ranges.
const float kMaxV5 = 1.0f;   // [m/s]
const float kMaxW5 = 10.0f;  // [rad/s]
const float kMaxW6 = 5.8f;   // [rad/s] chassis: 1.0 m/s / l0 (0.172 m)
const uint32_t kManualTimeoutUs = 200000;

// Joystick actions (lib/dwt JoystickDriver, run by joystick.cpp) use the report's rho:
// 10 for driving and the inputs (rho x period = 0.5 at 50 ms), 2.78 for the step input,
// which at 10 would ask for 3.6 times the wheel torque limit from its first step.
const float kJoyRho = dwt::paper_rho(dwt::TrajectoryKind::None);

enum class Source : uint8_t { None, Host, HostManual, Joystick };

// Staged by loop(), consumed by the step, which cannot be interrupted by loop(): loop()
// takes the flag down, writes, and raises it again, so the step sees either no command or
// a whole one, without an interrupts-off copy (the encoder ISRs must not wait for one).
uint8_t g_cmd[sizeof(ManualCommand)];
uint32_t g_cmd_us = 0;  // when it arrived (now_us clock)
volatile bool g_has_cmd = false;
volatile bool g_stop = false;

volatile uint8_t g_rejects = 0;
volatile bool g_bad = false;
uint8_t g_last_status = 0;

// Step-side state.
Source g_source = Source::None;
// Host motion (Start, Manual) needs a Stop first: at every boot, after a command time-out
// and after a stop by the feedback monitor; cleared by a Stop. Otherwise the next
// keep-alive of a host that stalled, or that did not notice a reset, would set the stopped
// robot going by itself (the joystick's equivalent is its fresh press of button 1). At
// every boot, not only after a watchdog reset: on a stock Uno, Optiboot clears MCUSR
// before the firmware runs, so a watchdog reset (a hang with interrupts off), a brown-out
// (stall current sagging the battery) or an external one look like a power-on.
bool g_need_stop = true;
// Arrival of the Manual in force. The 200 ms run from there in real time, not from the
// step that applied it nor in steps (skipped ones would not count).
uint32_t g_manual_us = 0;

bool mode_ok(uint8_t m) { return m < dwt::kControllerModeCount; }
// Written so that NaN fails every test.
bool rho_ok(float rho, uint16_t period_us) {
  return rho >= dwt::kRhoMin && rho * (float(period_us) * 1e-6f) < 1.0f;
}
// |x| <= limit (limit >= 0), false for NaN: the magnitude's bits against the limit's (IEEE
// order), without the two float compare calls of x >= -limit && x <= limit.
bool within(float x, float limit) {
  uint32_t bits, top;
  memcpy(&bits, &x, 4);
  memcpy(&top, &limit, 4);
  return (bits & 0x7fffffffUL) <= top;
}

// The record an AlphaSensor command asks for.
AlphaSensorRecord alpha_record_of(const uint8_t* p) {
  AlphaSensorCommand c;
  memcpy(&c, p, sizeof c);
  return {c.zero, c.flags, 0};
}

bool valid(const uint8_t* p, size_t n) {
  const uint16_t period = time_base::period_us();
  switch (p[0]) {
    case kStart: {
      StartCommand c;
      if (n != sizeof c) return false;
      memcpy(&c, p, sizeof c);
      return c.kind >= 1 && c.kind <= 5 && mode_ok(c.mode) && rho_ok(c.rho, period);
    }
    case kManual:
    case kChassis: {
      ManualCommand c;
      if (n != sizeof c) return false;
      memcpy(&c, p, sizeof c);
      const bool chassis = p[0] == kChassis;
      // The chassis reverses only while alpha is measured: the loop refuses it otherwise.
      return mode_ok(c.mode) && rho_ok(c.rho, period) && within(c.v5, kMaxV5) &&
             within(c.w5, chassis ? kMaxW6 : kMaxW5);
    }
    case kStop:
      return n == sizeof(StopCommand);
    case kConfig: {
      ConfigCommand c;
      if (n != sizeof c) return false;
      memcpy(&c, p, sizeof c);
      return c.period_ms >= time_base::kMinPeriodUs / 1000 &&
             c.period_ms <= time_base::kMaxPeriodUs / 1000 && control_task::idle();
    }
    case kFriction: {  // while idle: it changes what the motors are asked for
      FrictionCommand c;
      if (n != sizeof c) return false;
      memcpy(&c, p, sizeof c);
      return dwt::friction_ok_at(c.motor, {c.coulomb, c.viscous}) && control_task::idle();
    }
    case kAlphaSensor:  // while idle: alpha jumps to the sensor's
      return n == sizeof(AlphaSensorCommand) && alpha_record_ok(alpha_record_of(p)) &&
             control_task::idle();
    default:
      return false;  // unknown type (including a Telemetry frame echoed back)
  }
}

void refuse(dwt::Status s) {
  g_last_status = uint8_t(s);
  reject();
}

void stop(dwt::FixedControlLoop& loop) {
  loop.stop();
  g_source = Source::None;
}

// The host or a fault takes control: the joystick must not drive on by itself after it,
// even with button 1 still held (it needs a fresh press).
void take_from_joystick(dwt::FixedControlLoop& loop) {
  stop(loop);
  joystick::disarm();
}

// One call site each for the two ControlLoop requests (host and joystick share them):
// Vec2/float arguments cost many moves per call on the AVR.
__attribute__((noinline)) dwt::Status run_manual(dwt::FixedControlLoop& loop, float v5, float w5,
                                                 uint8_t mode, float rho, bool chassis) {
  const dwt::ControllerMode m = dwt::ControllerMode(mode);
  return chassis ? loop.manual_chassis({v5, w5}, m, rho) : loop.manual({v5, w5}, m, rho);
}
// The five reference inputs of Appendix B, configured by the compiler (no trajectory
// arithmetic in the firmware): index kind - 1.
using dwt::Trajectory;
using dwt::TrajectoryKind;
const Trajectory kTrajectories[5] PROGMEM = {
    Trajectory(dwt::default_spec(TrajectoryKind::Step)),
    Trajectory(dwt::default_spec(TrajectoryKind::Straight)),
    Trajectory(dwt::default_spec(TrajectoryKind::Rotation)),
    Trajectory(dwt::default_spec(TrajectoryKind::Circle)),
    Trajectory(dwt::default_spec(TrajectoryKind::Parking)),
};

__attribute__((noinline)) dwt::Status run_start(dwt::FixedControlLoop& loop, uint8_t kind,
                                                uint8_t mode, float rho) {
  Trajectory t;  // kind None unless kind is one of the five
  if (kind >= 1 && kind <= 5) memcpy_P(&t, &kTrajectories[kind - 1], sizeof t);
  return loop.start(t, dwt::ControllerMode(mode), rho);
}

// The staged host command, in the step.
void apply_host(dwt::FixedControlLoop& loop, Applied& r, uint16_t period_us) {
  switch (g_cmd[0]) {
    case kStart: {
      if (g_need_stop) return refuse(dwt::Status::NotArmed);
      StartCommand c;
      memcpy(&c, g_cmd, sizeof c);
      const dwt::Status s = run_start(loop, c.kind, c.mode, c.rho);
      if (s != dwt::Status::Ok) return refuse(s);
      joystick::disarm();
      g_source = Source::Host;
      r.started = true;
      break;
    }
    case kManual:
    case kChassis: {
      if (g_need_stop) return refuse(dwt::Status::NotArmed);
      ManualCommand c;
      memcpy(&c, g_cmd, sizeof c);
      const dwt::Status s = run_manual(loop, c.v5, c.w5, c.mode, c.rho, c.type == kChassis);
      if (s != dwt::Status::Ok) return refuse(s);
      joystick::disarm();
      if (g_source != Source::HostManual) r.started = true;
      g_source = Source::HostManual;
      g_manual_us = g_cmd_us;
      break;
    }
    case kConfig: {
      ConfigCommand c;
      memcpy(&c, g_cmd, sizeof c);
      // Checked again here: a run may have started since loop() looked.
      if (loop.state() != dwt::LoopState::Idle) return refuse(dwt::Status::BadPeriod);
      const uint16_t us = uint16_t(c.period_ms * 1000u);
      if (us != period_us) r.new_period_us = us;
      break;
    }
    case kFriction: {
      FrictionCommand c;
      memcpy(&c, g_cmd, sizeof c);
      if (loop.state() != dwt::LoopState::Idle) return refuse(dwt::Status::BadFriction);
      const dwt::Status s = loop.set_friction(c.motor, {c.coulomb, c.viscous});
      if (s != dwt::Status::Ok) return refuse(s);
      settings::mark_dirty();
      break;
    }
    case kAlphaSensor: {
      const AlphaSensorRecord rec = alpha_record_of(g_cmd);
      if (loop.state() != dwt::LoopState::Idle ||
          !control_task::use_alpha(reinterpret_cast<const uint8_t*>(&rec)))
        return refuse(dwt::Status::BadSensor);
      settings::mark_dirty();
      break;
    }
  }
}

}  // namespace

// The joystick's rules are all in dwt::JoystickDriver; here only who may drive: the
// joystick acts while the host is not driving, and its Stop stops only its own motion.
void apply_joystick(dwt::FixedControlLoop& loop, Applied& r) {
  if (loop.state() == dwt::LoopState::Idle) g_source = Source::None;  // a run finished
  dwt::JoystickAction a;
  const uint8_t t = joystick::take(a);
  if ((t & joystick::kTakeStop) && g_source == Source::Joystick) stop(loop);
  if (!(t & joystick::kTakeAction) || g_source == Source::Host ||
      g_source == Source::HostManual)
    return;
  // Taking over (a fresh press of button 1 after a stop): a refused alpha sensor is read
  // again, as after the host's Stop.
  if (g_source != Source::Joystick) loop.trust_alpha();
  const uint8_t mode = uint8_t(a.mode);
  const dwt::Status s = a.type == dwt::JoystickAction::Start
                            ? run_start(loop, uint8_t(a.kind), mode, dwt::paper_rho(a.kind))
                            : run_manual(loop, a.v5, a.w5, mode, kJoyRho, a.chassis);
  if (s != dwt::Status::Ok) {
    g_last_status = uint8_t(s);
    return;
  }
  if (g_source != Source::Joystick) r.started = true;
  g_source = Source::Joystick;
}

void reject() {
  const uint8_t sreg = SREG;
  cli();
  ++g_rejects;  // wraps (link.h)
  g_bad = true;
  SREG = sreg;
}

void on_frame(const uint8_t* p, size_t n) {
  if (n == 0 || !valid(p, n)) return reject();
  if (p[0] == kStop) {
    cli();
    g_stop = true;
    g_has_cmd = false;  // a command staged before the Stop is dropped
    sei();
    motor::safe_stop();  // now; the step then makes the loop Idle
    return;
  }
  const uint32_t now = time_base::now_us();
  g_has_cmd = false;  // an older one not yet applied: replaced (the latest wins)
  asm volatile("" ::: "memory");
  memcpy(g_cmd, p, n);
  g_cmd_us = now;
  asm volatile("" ::: "memory");
  g_has_cmd = true;
}

Applied apply(dwt::FixedControlLoop& loop, uint16_t period_us) {
  Applied r = {0, false, 0};
  if (g_stop) {
    g_stop = false;
    g_need_stop = false;
    loop.trust_alpha();  // the host in charge again: a refused alpha sensor is read again
    take_from_joystick(loop);
  }
  if (g_has_cmd) {
    g_has_cmd = false;
    apply_host(loop, r, period_us);
  }
  // Only an accepted Manual moves g_manual_us, so a stream of other (or refused) commands
  // cannot keep an old one driving. The first step after the 200 ms stops: within one
  // period of the deadline.
  if (g_source == Source::HostManual &&
      uint32_t(time_base::now_us() - g_manual_us) > kManualTimeoutUs) {
    r.faults |= kFaultCommandTimeout;
    g_need_stop = true;
    take_from_joystick(loop);
  }
  return r;
}

void require_stop() { g_need_stop = true; }

void forget_source() {
  g_source = Source::None;
  joystick::disarm();
}

uint8_t rx_rejects() { return g_rejects; }
bool take_bad_frame() { return atomic_take(g_bad); }
uint8_t last_status() { return g_last_status; }

}  // namespace commands
