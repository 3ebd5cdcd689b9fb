// Host commands (dwt/link.h: Start, Manual, Stop, Config, Friction) and the joystick's actions
// (lib/dwt dwt::JoystickDriver, run by joystick.cpp: its rules live there only; here
// only who drives: a host command takes over, the joystick acts while the host does not
// drive, and its Stop stops only the joystick's own motion).
//
// Two halves, because the control step runs in the Timer1 ISR and preempts loop():
//  - on_frame() (loop()) checks a decoded frame completely and stages it; a Stop also
//    acts at once (motors off without waiting for the next step);
//  - apply() (control step) hands the staged command to the ControlLoop, whose Status may
//    still refuse it, and runs the manual-reference timeout; apply_joystick() then applies
//    the joystick's action.
// One command is staged per step (the latest wins; a Stop is never lost: it is a flag).
// A refused frame is counted (rx_rejects) and flagged (kFaultBadFrame); it moves nothing.
#pragma once
#include <dwt/control_loop.h>
#include <stddef.h>
#include <stdint.h>

#include "usb_host.h"

namespace commands {

void on_frame(const uint8_t* payload, size_t n);  // loop() only
void reject();                                    // count one refused frame (any context)

struct Applied {
  uint16_t faults;         // kFaultCommandTimeout raised this step
  bool started;            // a run was accepted (clears the latched boot/timeout faults)
  uint16_t new_period_us;  // != 0: a Config was accepted; the caller reconfigures
};
// At the start of every control step, before ControlLoop::step.
Applied apply(dwt::FixedControlLoop& loop, uint16_t period_us);
// Then, once the caller has set a new period (a Config: set_period() stops the loop, so a
// joystick Start applied before it was cancelled at once, the press lost), the joystick's
// action from joystick::take. Adds to r.started.
void apply_joystick(dwt::FixedControlLoop& loop, Applied& r);

// After a fault stopped the robot: forget the motion source (nothing resumes by itself,
// the joystick not either: it needs a fresh press of button 1).
void forget_source();

uint8_t rx_rejects();
bool take_bad_frame();  // a refusal happened since the last call
// Refuse host Start/Manual (Status NotArmed) until a Stop arrives (so from boot on; a
// command time-out, a monitor stop and a hung step set it again).
void require_stop();
uint8_t last_status();  // the last dwt::Status a command was refused with (0 = none)

}  // namespace commands
