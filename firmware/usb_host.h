// The firmware's USB side: a MAX3421E host (max3421e.cpp), HID enumeration of one device
// (usb_host.cpp) and the joystick it yields (joystick.cpp). Everything is a non-blocking
// state machine: usb_task() returns within a few hundred microseconds.
#pragma once
#include <dwt/joystick_driver.h>
#include <stdint.h>

namespace usb {

// joystick::State::usb_state values (also in telemetry). Enumeration steps are
// kEnumerating | step (usb_host.cpp, enum Step), so a stuck enumeration shows where.
enum UsbState : uint8_t {
  kDetached = 0,       // chip running, nothing plugged in
  kChipInit = 1,       // chip reset, waiting for the oscillator
  kNoChip = 2,         // REVISION or oscillator check failed; retried every second
  kSettle = 3,         // device seen (J/K), 200 ms settle time
  kBusReset = 4,       // 50 ms bus reset and 20 ms recovery
  kRunning = 6,        // enumerated, interrupt-IN polled at bInterval
  kError = 7,          // a transfer failed; re-enumerates after 1 s (kFaultUsb)
  kNotHid = 8,         // no HID interface with an interrupt-IN endpoint; waits for unplug
  kHidRefused = 9,     // report descriptor unusable (kFaultHidLayout); waits for unplug
  kEnumerating = 0x10  // | step 0..7
};

void init();                   // pins, SPI, chip reset; never blocks for long
void task(uint32_t now_us);    // call from every pass of the main loop
// A transaction is in flight (or its data waits in the FIFO): task() polls for its end,
// so loop() must not sleep. Between transactions the host only waits for deadlines.
bool busy();

}  // namespace usb

namespace joystick {

struct State {
  uint8_t usb_state;     // 0 = no device; see usb_host.cpp for the other values
  uint16_t faults;       // dwt::link fault bits owned by the USB side
  uint16_t buttons;      // bit n = button n+1, after decoding
  int8_t x, y;           // normalized stick, -127..127, y forward positive, dead zone applied
  bool active;           // a parsed joystick is attached and reporting
};

// Snapshot for the control step (copied with interrupts off by the caller).
const volatile State& state();

// What lib/dwt's JoystickDriver (run by joystick.cpp on every report, NAK and task call)
// asked for since the last call; the control step (commands::apply) takes it.
enum Taken : uint8_t { kTakeStop = 1, kTakeAction = 2 };
// Returns kTakeStop if a Stop came (applied first), kTakeAction if `a` holds the latest
// Manual or Start (a Stop drops the ones staged before it). Control step only.
uint8_t take(dwt::JoystickAction& a);
// The host or a fault took control: the joystick drives again only after a fresh press
// of button 1 (JoystickDriver::disarm). From the control step.
void disarm();

}  // namespace joystick
