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

// The time-out: 32 or 64 ms (4K or 8K cycles of the ~128 kHz oscillator), the shorter if
// 90 % of it covers the longest feeding interval, one period plus kSpreadUs. The 90 %:
// the datasheet's time-outs are only typical (Table 10-3), and simavr's oscillator is
// exact. The spread bounds how much later than one period after the last feed the next
// one can come: the step after it may run longer than the one before (3.5 ms at most,
// make bench) and loop() may be inside its longest pass (the USB task, 2.5 ms) when it
// ends. Measured in simavr: at most 1.56 ms over the period, in runs at 50 and at 5 ms
// (watchdog_feed_late_max_us, bench/results.json).
// From a hang to motors off: one time-out with interrupts on (WDT_vect brakes; a hung
// control step is stopped sooner, two ticks after its own: time_base.cpp), two with
// interrupts off (the second time-out resets; the pins go high-Z, the DRV8801 pull-downs
// take ENABLE and nSLEEP low): at 5 ms, 32 and 64 ms (they were 64 and 128 ms with one
// time-out for every period).
// Not 16 ms, which periods up to 8 ms would allow: a step held up with interrupts on has
// its motors stopped by the Timer1 ISR two periods over (10 ms at 5 ms), and may then end
// and stop the run with kFaultOverrun; 16 ms after the last feed left it about 3 ms for
// that, and a step held 20 ms at 5 ms reset the chip instead (test_run_real.py). The
// watchdog is for a chip or a loop() that hangs; 32 ms still halves their time to motors
// off at short periods.
const uint16_t kSpreadUs = 6000;
constexpr uint16_t longest_period_for(uint16_t timeout_us) {
  return uint16_t(uint32_t(timeout_us) * 9 / 10 - kSpreadUs);
}
static_assert(longest_period_for(64000) >= 50000, "the longest period (time_base.h) fits");

uint8_t g_timeout = 0xFF;  // the WDP bits set now

void set(uint8_t timeout) {
  const uint8_t sreg = SREG;
  cli();
  wdt_reset();  // the counter from 0: a shorter time-out must not expire at once
  // Interrupt-and-reset mode: the first time-out runs WDT_vect (below). If interrupts are
  // off for good and the vector cannot run, the next time-out resets anyway (datasheet
  // §10.9.2), so the mode is as safe as plain reset mode.
  // The timed sequence in assembly: written in C, the OR of a run-time time-out may be
  // scheduled between the two stores, and the second then comes too late (4 cycles after
  // the first: simavr kept the 16 ms that the boot leaves, and reset the chip every 33 ms).
  asm volatile(
      "sts %[wdtcsr], %[change]\n\t"
      "sts %[wdtcsr], %[value]\n\t" ::[wdtcsr] "n"(_SFR_MEM_ADDR(WDTCSR)),
      [change] "r"(uint8_t(_BV(WDCE) | _BV(WDE))),
      [value] "r"(uint8_t(_BV(WDIE) | _BV(WDE) | timeout)));
  // Again: on the chip the new setting selects the prescaler's output at once, but simavr
  // (1.6) schedules the time-out at each WDR with the setting of that moment, and kept the
  // short one for the first 50 ms period after 5 ms (test_safety.py found the resets).
  wdt_reset();
  SREG = sreg;
  g_timeout = timeout;
}

uint8_t timeout_for(uint16_t period_us) {  // the WDP bits (WDTO_*)
  if (period_us <= longest_period_for(32000)) return WDTO_30MS;
  return WDTO_60MS;
}
}  // namespace

void start(uint16_t period_us) { set(timeout_for(period_us)); }

// A new period takes its time-out at the first feed after the step that set it: that
// step's own interval was of the old period, the next one is of the new.
void feed(uint16_t period_us) {
  wdt_reset();
  const uint8_t t = timeout_for(period_us);
  if (t != g_timeout) set(t);
}

bool caused_reset() {
  const bool by_mark = g_mark == kMark;
  g_mark = 0;
  return by_mark || (boot::reset_flags() & _BV(WDRF));
}

}  // namespace watchdog

// Time-out: motors off (braking), leave the mark, and reset now rather than at the next
// time-out (a hung loop() with the control step still running would otherwise drive the
// motors for another time-out).
ISR(WDT_vect) {
  motor::safe_stop();
  watchdog::g_mark = watchdog::kMark;
  wdt_enable(WDTO_15MS);  // reset mode only (WDIE cleared)
  for (;;) {
  }
}
