// The two encoder ISRs are hand-written: at top speed (25 rad/s at the wheel, 19.2:1
// gearhead, 512 counts per rotor turn) each LS7184 clocks ~39,000 times a second at x1
// and 4x that at x4, so every cycle here is CPU taken from the control step.
//
// Cycles, counted from the instruction set manual: the 4-cycle interrupt response, the
// vector's 3-cycle JMP, 26 (up) or 27 (down) in the body, 4 for RETI: 37/38. simavr
// measures the vector's JMP to RETI as 29/30, to which `make bench` adds the response and
// RETI. A C ISR compiled by avr-gcc would also save r0/r1 and clear r1 (~8 cycles more).
// The counter update is branch-free: add 1, then subtract 2 if the UP/DN pin reads low
// (SBIS skips the SBIW when high).
#include <avr/interrupt.h>
#include <avr/io.h>

#include "encoders.h"
#include "port.h"

namespace encoders {
namespace {
volatile int16_t g_count1 = 0;
volatile int16_t g_count2 = 0;
}  // namespace

#define DWT_ENCODER_ISR_BODY(counter, updn)                                        \
  asm volatile(                                                                    \
      "push r24\n\t"                                                               \
      "in   r24, __SREG__\n\t"                                                     \
      "push r24\n\t"                                                               \
      "push r25\n\t"                                                               \
      "lds  r24, %[c]\n\t"                                                         \
      "lds  r25, %[c]+1\n\t"                                                       \
      "adiw r24, 1\n\t"                                                            \
      "sbis %[pin], %[bit]\n\t"                                                    \
      "sbiw r24, 2\n\t"                                                            \
      "sts  %[c]+1, r25\n\t"                                                       \
      "sts  %[c], r24\n\t"                                                         \
      "pop  r25\n\t"                                                               \
      "pop  r24\n\t"                                                               \
      "out  __SREG__, r24\n\t"                                                     \
      "pop  r24\n\t"                                                               \
      "reti\n\t" ::[c] "i"(&counter),                                              \
      [pin] "I"(port::pin_io(updn)), [bit] "I"(updn.bit))

ISR(INT0_vect, ISR_NAKED) { DWT_ENCODER_ISR_BODY(g_count1, pins::kEnc1UpDn); }
ISR(INT1_vect, ISR_NAKED) { DWT_ENCODER_ISR_BODY(g_count2, pins::kEnc2UpDn); }

void init() {
  static_assert(pins::kEnc1Clock.port == 'D' && pins::kEnc1Clock.bit == 2, "INT0 is PD2");
  static_assert(pins::kEnc2Clock.port == 'D' && pins::kEnc2Clock.bit == 3, "INT1 is PD3");
  port::input(pins::kEnc1Clock);
  port::input(pins::kEnc2Clock);
  port::input(pins::kEnc1UpDn);
  port::input(pins::kEnc2UpDn);
  EIMSK = 0;
  g_count1 = 0;
  g_count2 = 0;
  EICRA = _BV(ISC01) | _BV(ISC00) | _BV(ISC11) | _BV(ISC10);  // rising edges
  EIFR = _BV(INTF0) | _BV(INTF1);  // drop edges seen while configuring
  EIMSK = _BV(INT0) | _BV(INT1);
}

void snapshot(int16_t& count1, int16_t& count2) {
  const uint8_t sreg = SREG;
  cli();
  count1 = g_count1;
  count2 = g_count2;
  SREG = sreg;
}

}  // namespace encoders
