// Timer1, CTC mode 4, clk/64 = 4 us per tick: the control period. Its compare-A interrupt
// runs the control step (control_task::step) with interrupts re-enabled.
#pragma once
#include <stdint.h>

#include <avr/io.h>

namespace time_base {

const uint16_t kDefaultPeriodUs = 50000;  // report §4
const uint16_t kMinPeriodUs = 5000;       // design.md: Config 5..50 ms
const uint16_t kMaxPeriodUs = 50000;
const uint8_t kCyclesPerTick = 64;

void init(uint16_t period_us);
// Only from within the control step (the step has just started, TCNT1 is small).
void set_period(uint16_t period_us);
uint16_t period_us();

// Microseconds since boot (wraps after 71 minutes; compare with unsigned differences).
uint32_t now_us();
uint16_t ticks();  // TCNT1, 4 us units since the current period began

uint16_t overruns();  // periods whose step could not start (the previous one still ran)
                      // or started more than 200 us late; saturates at 65535
// Ticks skipped while the previous step ran (0 normally): the counts the running step
// takes span that many periods more. Only from within the step.
uint8_t skipped_before();
// An overrun was counted since the last call (also once overruns() has saturated).
bool take_overrun();

// The control step reads the alpha sensor on the SPI bus that the USB task shares: the
// task holds the tick back (masks the compare interrupt; a tick that comes meanwhile runs
// at release) while it has the MAX3421E selected, so the step never finds the bus taken.
// Only the USB task's bus accesses call these, and only after init().
__attribute__((always_inline)) inline void hold_tick() { TIMSK1 = 0; }
__attribute__((always_inline)) inline void release_tick() { TIMSK1 = _BV(OCIE1A); }

// loop() sleeps between interrupts (main.cpp). Before it does, it arms the wake-up, which
// ends the sleep within kWakeUs however quiet the robot is: the USB host's waits, the
// joystick's time-out and the EEPROM writes are polled in loop() and counted in
// milliseconds. Timer2 (free: its pins D3 and D11 are INT1 and MOSI here) counts the
// milliseconds from init() on, compare A in CTC mode, and is never written again: simavr
// reconfigures a timer whose compare value is written in CTC mode, and a wake-up from
// Timer1's compare B, moved on each time, lost control ticks there (a watchdog reset in
// test_usb.py's low-speed NAK run). One-shot: its ISR disarms it, and so does the
// control step (loop() does not run then; a wake-up inside the step would only cost it
// cycles). Interrupts off.
const uint16_t kWakeUs = 1000;
__attribute__((always_inline)) inline void arm_wake() {
  TIFR2 = _BV(OCF2A);  // a match while disarmed would end the sleep at once
  TIMSK2 = _BV(OCIE2A);
}

}  // namespace time_base

namespace control_task {
void step();  // defined by the control glue; called from the Timer1 ISR
// Also the glue's: called from the Timer1 ISR, nested in a step that has let two ticks go
// by (interrupts on). Must be short and safe to run in the middle of the step.
void hung();
}
