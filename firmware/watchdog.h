// The watchdog, fed by loop() only after a completed control step, so a hung step, a hung
// loop() or a dead Timer1 resets the chip (and .init3 keeps the motors off after). Its
// time-out follows the control period: 32 ms up to 22 ms periods, 64 ms above
// (watchdog.cpp).
#pragma once
#include <stdint.h>

namespace watchdog {

void start(uint16_t period_us);  // interrupt-and-reset mode, the time-out for the period
// A WDR; then the time-out for the period, if the period changed since the last feed.
void feed(uint16_t period_us);

// This boot followed a watchdog reset: MCUSR.WDRF (kept by boot.cpp) or the mark the
// watchdog ISR leaves in .noinit. The mark is needed on a stock Uno: its Optiboot clears
// MCUSR before starting the sketch (and after an external reset it leaves through a
// watchdog reset of its own, so WDRF alone would not mean "our watchdog" anyway).
bool caused_reset();

}  // namespace watchdog
