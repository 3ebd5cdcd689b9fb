#include "watchdog.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <stdint.h>

#include "boot.h"
#include "motor_driver.h"

namespace watchdog {
namespace {
// .noinit survives every reset but power-on (where it is random: 32 bits make a false
// match negligible).
const uint32_t kMark = 0xD3A7C0DEUL;
uint32_t g_mark __attribute__((section(".noinit")));
}  // namespace

void start() {
  const uint8_t sreg = SREG;
  cli();
  wdt_reset();
  // Interrupt-and-reset mode: the first time-out runs WDT_vect (below). If interrupts are
  // off for good and the vector cannot run, the next time-out resets anyway (datasheet
  // §10.9.2), so the mode is as safe as plain reset mode.
  // 64 ms (8K cycles of the ~128 kHz oscillator, WDTO_60MS = WDP1): the shortest
  // setting above the longest feeding interval, one 50 ms period plus the spread of the
  // step's duration and of loop()'s latency: 51.6 ms measured in simavr
  // (watchdog_feed_max_us, bench/results.json), which test_safety.py holds under 90 % of
  // 64 ms, as the datasheet's time-out is only typical. From a hang to
  // motors off: <= 64 ms with interrupts on (WDT_vect brakes; a hung control step is
  // stopped sooner at short periods, two ticks after its own: time_base.cpp), <= 128 ms with
  // interrupts off (the second time-out resets; the pins go high-Z, the DRV8801
  // pull-downs take ENABLE and nSLEEP low). Was 120 ms (125 ms / 250 ms).
  WDTCSR = _BV(WDCE) | _BV(WDE);
  WDTCSR = _BV(WDIE) | _BV(WDE) | WDTO_60MS;
  SREG = sreg;
}

void feed() { wdt_reset(); }

bool caused_reset() {
  const bool by_mark = g_mark == kMark;
  g_mark = 0;
  return by_mark || (boot::reset_flags() & _BV(WDRF));
}

}  // namespace watchdog

// Time-out: motors off (braking), leave the mark, and reset now rather than at the next
// time-out (a hung loop() with the control step still running would otherwise drive the
// motors for another 64 ms).
ISR(WDT_vect) {
  motor::safe_stop();
  watchdog::g_mark = watchdog::kMark;
  wdt_enable(WDTO_15MS);  // reset mode only (WDIE cleared)
  for (;;) {
  }
}
