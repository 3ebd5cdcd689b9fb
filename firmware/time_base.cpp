// Why the control step runs inside the Timer1 ISR rather than in loop() on a flag: the USB
// task in loop() may take a few hundred microseconds per call, and a step must not start
// more than 200 us after its tick. In the ISR the start is delayed only by other ISRs
// (tens of cycles each). Interrupts are re-enabled inside so the encoder, UART and USB
// interrupts are never held off for the ~1 ms the float step takes. Re-entry is guarded:
// a tick that comes while the previous step still runs is counted as an overrun and
// skipped, never silently absorbed.
#include "time_base.h"

#include "atomic.h"

#include <avr/interrupt.h>
#include <avr/io.h>

namespace time_base {
namespace {
volatile uint16_t g_period_us = kDefaultPeriodUs;
volatile uint32_t g_base_us = 0;  // time of the last tick
volatile bool g_busy = false;
volatile uint16_t g_overruns = 0;
volatile bool g_overran = false;  // since the last take_overrun(): the fault bit does not
                                  // depend on the count, which saturates
volatile uint8_t g_skipped = 0;  // ticks skipped under the step that runs
uint8_t g_skipped_before = 0;     // under the one before it: set as each step starts
const uint16_t kLateTicks = 200 / 4;  // 200 us
const uint8_t kHungTicks = 2;          // ticks skipped under one step

uint16_t ocr_for(uint16_t period_us) { return uint16_t(period_us / 4 - 1); }
void count_overrun() {
  if (g_overruns != 0xFFFF) ++g_overruns;
  g_overran = true;
}
}  // namespace

void init(uint16_t period_us) {
  TIMSK1 = 0;
  TCCR1B = 0;
  TCCR1A = 0;                          // no output pins, WGM11:10 = 0
  g_period_us = period_us;
  OCR1A = ocr_for(period_us);
  TCNT1 = 0;
  TIFR1 = _BV(OCF1A) | _BV(OCF1B) | _BV(TOV1) | _BV(ICF1);
  TCCR1B = _BV(WGM12) | _BV(CS11) | _BV(CS10);  // CTC (mode 4), clk/64
  TIMSK1 = _BV(OCIE1A);

  TIMSK2 = 0;  // the wake-up: 16 MHz / 128 / 125 = 1 kHz, armed by arm_wake()
  TCCR2A = _BV(WGM21);  // CTC (mode 2), no output pins
  OCR2A = uint8_t(F_CPU / 128 / (1000000UL / kWakeUs) - 1);
  TCNT2 = 0;
  TCCR2B = _BV(CS22) | _BV(CS20);  // clk/128
}
static_assert(F_CPU / 128 % (1000000UL / time_base::kWakeUs) == 0 &&
                  F_CPU / 128 / (1000000UL / time_base::kWakeUs) <= 256,
              "the wake-up period in whole Timer2 counts");

void set_period(uint16_t period_us) {
  const uint8_t sreg = SREG;
  cli();
  g_period_us = period_us;
  OCR1A = ocr_for(period_us);
  // A shorter period than the count already reached would miss the compare and run to
  // 0xFFFF; restart the period instead (this step is then a little early, not late).
  if (TCNT1 >= OCR1A) TCNT1 = 0;
  SREG = sreg;
}

uint16_t period_us() { return atomic_read(g_period_us); }  // the step may change it
// With interrupts held off: a 16-bit timer read goes through the timer's one TEMP byte
// (datasheet §15.3), and the Timer1 ISR's own read of TCNT1, nesting between the two
// byte reads in a step that overran, would replace the high byte.
uint16_t ticks() { return atomic_read(TCNT1); }

uint32_t now_us() {
  const uint8_t sreg = SREG;
  cli();
  uint32_t t = g_base_us;
  uint16_t n = TCNT1;
  // A tick that has happened but whose ISR has not run yet (we are in a cli section or a
  // higher-priority context): count its period, re-reading TCNT1 after the wrap.
  if (TIFR1 & _BV(OCF1A)) {
    n = TCNT1;
    t += g_period_us;
  }
  SREG = sreg;
  return t + uint32_t(n) * 4u;
}

uint16_t overruns() { return atomic_read(g_overruns); }

uint8_t skipped_before() { return g_skipped_before; }  // no nested tick writes it
bool take_overrun() { return atomic_take(g_overran); }

}  // namespace time_base

namespace {
// Out of line on purpose: with control_task::step() inlined, the ISR would push all 32
// registers (~70 cycles) before its sei() and pop them after its cli(), with interrupts
// off; the encoder ISRs (100 kHz and more) must not wait that long. Out of line, the
// step saves its registers itself, with interrupts on.
__attribute__((noinline)) void run_step() { control_task::step(); }
}  // namespace

// ISR_NOBLOCK: interrupts back on from the first instruction, so that the encoder ISRs
// do not wait for this prologue (the compare match comes once a period: it cannot nest
// before the step below has started).
ISR(TIMER1_COMPA_vect, ISR_NOBLOCK) {
  using namespace time_base;
  const uint16_t entry = TCNT1;
  TIMSK2 = 0;  // disarms the wake-up (arm_wake)
  g_base_us += g_period_us;
  if (g_busy) {  // the previous step is still running below us
    count_overrun();
    if (g_skipped != 0xFF) ++g_skipped;
    // Two whole periods over (the longest step measured is under one at 5 ms): hung, or
    // starved by an interrupt storm. Motors off now rather than at the watchdog's time-out
    // (32 ms at 5 ms, 64 ms at 50 ms); the step that ends after all finds them held off.
    if (g_skipped == kHungTicks) control_task::hung();
    return;
  }
  g_busy = true;
  // Counted per step, from its start: the hang's two ticks are its own, and the ticks the
  // step before let go by are what its counts span more.
  g_skipped_before = g_skipped;
  g_skipped = 0;
  if (entry > kLateTicks) count_overrun();
  run_step();
  cli();
  g_busy = false;
}

// The wake-up's only work is to end loop()'s sleep; it disarms itself. Naked: LDI, STS,
// PUSH and POP leave SREG alone, so only r24 needs saving (r1 may not be zero here).
ISR(TIMER2_COMPA_vect, ISR_NAKED) {
  asm volatile(
      "  push r24\n"
      "  ldi r24, 0\n"
      "  sts %[timsk], r24\n"
      "  pop r24\n"
      "  reti\n" ::[timsk] "i"(_SFR_MEM_ADDR(TIMSK2)));
}
