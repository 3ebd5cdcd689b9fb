// The joystick as the firmware sees it: lib/dwt's streaming HID parser runs over the
// report descriptor during enumeration, its decoder turns each input report into a
// dwt::hid::Report, and lib/dwt's JoystickDriver (the one place for the driving rules:
// dead man, fresh press, 200 ms timeout, asleep report, buttons) turns those into
// actions that the control step takes (joystick::take, commands::apply).
#include "joystick.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <new>

#include <dwt/hid_parser.h>
#include <dwt/hid_report.h>
#include <dwt/joystick_driver.h>
#include <dwt/link.h>

#include "control_task.h"

namespace joystick {
namespace {

namespace hid = dwt::hid;

volatile State g_state;
hid::Layout g_layout;
// The parser is only alive while the report descriptor streams in; reports come after.
union Mem {
  alignas(hid::Parser) uint8_t parser[sizeof(hid::Parser)];
  struct {
    uint8_t rep[kMaxReport];  // being assembled by usb_host.cpp
    hid::Report last;         // the last good report: fed again on a NAK (nothing changed)
  } run;
} g_mem;
hid::Parser* g_parser;  // placement-new'd into g_mem
hid::Report& g_last = g_mem.run.last;

dwt::JoystickDriver g_driver;
bool g_have = false;      // g_last is from the device attached now (never while parsing)
bool g_attached = false;  // usb_state was kRunning at the previous update()
uint16_t g_tick = 0;      // now_us >> 10 at the last timeout check

// Staged for the control step (written here with interrupts off, read by the step).
uint8_t g_taken = 0;  // Taken bits
dwt::JoystickAction g_action;
// Set by the step (disarm()) when the host or a fault took control; until feed() has
// disarmed the driver, take() hands out nothing, so an action the driver worked out
// before cannot restart the motors.
volatile bool g_disarm = false;

__attribute__((noinline)) void stage(const dwt::JoystickAction& a) {
  uint8_t t;
  switch (a.type) {
    case dwt::JoystickAction::Stop: t = kTakeStop; break;
    case dwt::JoystickAction::Manual:
    case dwt::JoystickAction::Start: t = kTakeAction; break;
    default: return;  // None; SetMode: the mode rides on the next Manual or Start
  }
  const uint8_t sreg = SREG;
  cli();
  if (t == kTakeStop) g_taken = kTakeStop;  // drops an action staged before it
  else {
    g_action = a;
    g_taken |= kTakeAction;
  }
  asm volatile("" ::: "memory");  // plain stores: done before interrupts are back on
  SREG = sreg;
}

__attribute__((noinline)) void feed(const hid::Report* r, uint32_t now_us, bool fresh) {
  if (g_disarm) {
    // No interrupts-off section needed: the step only sets the flag and clears g_taken,
    // and while the flag is up take() hands out nothing.
    g_driver.disarm();
    g_taken = 0;  // what was staged before the disarm is void
    asm volatile("" ::: "memory");
    g_disarm = false;
  }
  g_driver.chassis_reverse = control_task::alpha_sensed();
  stage(g_driver.update(r, now_us, fresh));
}

}  // namespace

const volatile State& state() { return g_state; }

uint8_t take(dwt::JoystickAction& a) {
  // The step is not interrupted by loop(): no cli needed.
  const uint8_t t = g_disarm ? 0 : g_taken;
  g_taken = 0;
  if (t & kTakeAction) a = g_action;
  return t;
}

void disarm() {
  g_disarm = true;
  g_taken = 0;
}

void descriptor_begin(uint16_t length) {
  g_have = false;  // the parser overwrites g_last
  g_parser = new (g_mem.parser) hid::Parser(g_layout, length);
}
void descriptor_byte(uint8_t b) { g_parser->feed(b); }
bool descriptor_end() {
  if (g_parser->finish() == hid::Error::Ok && g_layout.report_bytes <= kMaxReport) return true;
  g_layout.report_bytes = 0;
  return false;
}
uint8_t report_size() { return g_layout.report_bytes; }
uint8_t report_id() { return g_layout.report_id; }
uint8_t* report_buffer() { return g_mem.run.rep; }

// A NAK: nothing new, so the last report still holds (JoystickDriver: "feed the previous
// report again on a NAK"). It never proves the link, idle rate or not: a receiver whose
// firmware hung NAKs every poll, and it must not drive on with the last stick and button
// 1 it reported. Only reports do (200 ms); a device that refused SET_IDLE reports on
// change only, so held still it stops the robot 200 ms after its last report.
void alive(uint32_t now_us) {
  if (g_have) feed(&g_last, now_us, false);
}

void report(const uint8_t* data, uint8_t n, uint32_t now_us) {
  // decode() writes nothing when it refuses a report (another report ID, too short):
  // then the device still talks, like a NAK, and the last report holds.
  if (hid::decode(g_layout, data, n, g_last) == hid::Error::Ok) {
    g_have = true;
    feed(&g_last, now_us, true);
  } else {
    alive(now_us);
  }
}

void update(uint8_t usb_state, uint16_t usb_faults, bool attached, uint32_t now_us) {
  if (attached) {
    // The 200 ms no-report timeout, checked once per 1.024 ms tick (not on each of the
    // ~20 task calls in between).
    const uint16_t tick = uint16_t(now_us >> 10);
    if (tick != g_tick) {
      g_tick = tick;
      feed(nullptr, now_us, true);
    }
  } else {
    if (g_attached) stage(g_driver.detach());
    g_have = false;
  }
  g_attached = attached;
  State n;
  n.faults = uint16_t(usb_faults | g_driver.faults());
  n.active = attached && g_have && !(n.faults & dwt::link::kFaultJoystickLost);
  n.usb_state = usb_state;
  n.buttons = n.active ? g_last.buttons : 0;  // nothing is held without a link
  n.x = n.active ? g_last.x : 0;
  n.y = n.active ? g_last.y : 0;
  // The control step (Timer1 ISR) reads State: one atomic block copy, interrupts off
  // for as few cycles as possible (the encoder ISRs must not wait long).
  const uint8_t sreg = SREG;
  cli();
  const_cast<State&>(g_state) = n;  // a plain (non-volatile) copy, hence the barrier
  asm volatile("" ::: "memory");
  SREG = sreg;
}

}  // namespace joystick
