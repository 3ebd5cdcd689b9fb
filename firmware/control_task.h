// The control step (report §4): encoder counts in, ControlLoop::step, duty out to the
// DRV8801s, one telemetry frame out. Runs from the Timer1 ISR (time_base.cpp).
#pragma once
#include <stdint.h>

namespace control_task {

// Gives the ControlLoop (constant-initialized from the default Params, which a
// static_assert validates) its period. False: refused, the robot stays in the safe state
// for good (telemetry still runs and reports the Status).
bool init(uint16_t period_us, uint16_t boot_faults);

void step();          // from the Timer1 ISR only
uint32_t steps();     // control steps completed since boot
bool idle();          // the loop is Idle (read by loop() to check a Config command)

}  // namespace control_task
