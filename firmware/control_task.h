// The control step (report §4): encoder counts in, ControlLoop::step, duty out to the
// DRV8801s, one telemetry frame out. Runs from the Timer1 ISR (time_base.cpp).
#pragma once
#include <stdint.h>

namespace control_task {

// Constructs the FixedControlLoop (params.h's Params, which a static_assert validates) and
// gives it its period; before anything else uses it. False: refused, the robot stays in the
// safe state for good (telemetry still runs and reports the Status).
bool init(uint16_t period_us, uint16_t boot_faults);

void step();          // from the Timer1 ISR only
// The low byte of the count of control steps completed since boot: one load, so loop()
// asks whether a step completed without an interrupts-off section (a 32-bit read needs
// one, and it delays an encoder interrupt; the rest of the count is in the telemetry).
uint8_t steps_low();
bool idle();          // the loop is Idle (read by loop() to check a Config command)

// The friction compensation in force, as a link::FrictionRecord's 24 bytes. Read by loop()
// (settings.cpp) while the step may change it: a read may be torn, which settings.cpp
// allows for.
const uint8_t* friction();
// At boot, before the time base starts: the stored compensation (24 bytes as above). A
// value out of range (dwt::friction_ok_at) leaves all three uncompensated.
void use_friction(const uint8_t* record);
// The alpha sensor's configuration in force, as a link::AlphaSensorRecord's 4 bytes (read
// by loop() like friction()).
const uint8_t* alpha_record();
// The alpha sensor's configuration, a link::AlphaSensorRecord's 4 bytes (boot: stored;
// the AlphaSensor command, while idle): false, nothing changed, unless alpha_record_ok.
bool use_alpha(const uint8_t* record);
// ControlLoop::alpha_sensed as of the last step (read by loop(): the joystick's chassis
// may reverse).
bool alpha_sensed();

}  // namespace control_task
