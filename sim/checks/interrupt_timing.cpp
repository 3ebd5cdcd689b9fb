// The ATmega328P's interrupt timing rules that sim/interrupt_delay.h gives simavr, run on
// the simulated chip (test_interrupt_timing.py; `pio run -e sim_checks` builds it).
// Datasheet §7.7 and the instruction set manual: after SEI, and after RETI, the chip runs
// exactly one more instruction before it serves a pending interrupt; an interrupt that
// wakes the chip from sleep takes four cycles more to respond than one that comes while
// it runs (§7.7.1).
//
// INT0 (rising edge) is made pending with interrupts off, by driving its pin high as an
// output (the INTn pins trigger as outputs too). Then `sei; inc r16; inc r17; inc r17`:
// the ISR records r16 and r17 (1 and 0 on the chip: one instruction ran), makes INT0
// pending again the first time and returns, so that the main program runs one more
// instruction (inc r17) before the second entry records them again (1 and 1). It prints
// `a1 b1 a2 b2` at 500000 baud once a byte has come in.
//
// The wake-up: Timer1 at the CPU clock, CTC, its compare A interrupt taken once while the
// chip runs NOPs (each one cycle, so the response does not depend on where it falls) and
// once while it sleeps in idle mode. The ISR's first instruction reads TCNT1L, which
// counts from the match: the two readings differ by the wake-up's cycles alone. It prints
// `awake asleep`, then `end`.
#include <avr/interrupt.h>
#include <avr/io.h>
#include <polled_uart.h>

extern "C" {
volatile uint8_t g_rec[4];
}

// Naked: no prologue may run instructions of its own before the registers are recorded.
// r24/r25 are the ISR's (the main block declares them clobbered); r25 counts the entries.
ISR(INT0_vect, ISR_NAKED) {
  asm volatile(
      "  tst r25\n"
      "  brne 1f\n"
      "  sts g_rec, r16\n"
      "  sts g_rec+1, r17\n"
      "  cbi %[port], %[bit]\n"  // low, then high: a new rising edge, INT0 pending again
      "  sbi %[port], %[bit]\n"
      "  rjmp 2f\n"
      "1: sts g_rec+2, r16\n"
      "  sts g_rec+3, r17\n"
      "2: inc r25\n"
      "  reti\n" ::[port] "I"(_SFR_IO_ADDR(PORTD)),
      [bit] "I"(PD2));
}

// Naked too, and it uses r24 only (declared clobbered where it can come) and r1 (zero).
ISR(TIMER1_COMPA_vect, ISR_NAKED) {
  asm volatile(
      "  lds r24, %[tcnt]\n"
      "  sts g_rec, r24\n"
      "  sts %[timsk], r1\n"  // once
      "  reti\n" ::[tcnt] "i"(_SFR_MEM_ADDR(TCNT1L)),
      [timsk] "i"(_SFR_MEM_ADDR(TIMSK1)));
}

using polled_uart::put;

namespace {
// Starts Timer1 towards a compare match 200 cycles on, its interrupt enabled.
void arm_timer1() {
  TCCR1B = 0;
  TCCR1A = 0;
  TCNT1 = 0;
  OCR1A = 200;
  TIFR1 = _BV(OCF1A);
  TIMSK1 = _BV(OCIE1A);
  TCCR1B = _BV(WGM12) | _BV(CS10);  // CTC (mode 4), no prescaler
}
}  // namespace

int main() {
  polled_uart::init();
  polled_uart::wait_for_host();

  cli();
  EICRA = _BV(ISC01) | _BV(ISC00);  // INT0 on the rising edge
  EIFR = _BV(INTF0);
  EIMSK = _BV(INT0);
  PORTD &= uint8_t(~_BV(PD2));
  DDRD |= _BV(PD2);
  PORTD |= _BV(PD2);  // the edge: INT0 pending, interrupts still off
  asm volatile(
      "  clr r16\n"
      "  clr r17\n"
      "  clr r25\n"
      "  sei\n"
      "  inc r16\n"
      "  inc r17\n"
      "  inc r17\n"
      "  cli\n" ::
          : "r16", "r17", "r24", "r25", "memory");
  for (uint8_t i = 0; i < 4; ++i) {
    put(uint32_t(g_rec[i]));
    put(i < 3 ? ' ' : '\n');
  }

  arm_timer1();
  asm volatile(
      "  sei\n"
      "  .rept 400\n"
      "  nop\n"
      "  .endr\n"
      "  cli\n" ::
          : "r24", "memory");
  const uint8_t awake = g_rec[0];
  SMCR = _BV(SE);  // idle mode (SM2:0 = 0)
  arm_timer1();
  asm volatile(
      "  sei\n"
      "  sleep\n"
      "  cli\n" ::
          : "r24", "memory");
  SMCR = 0;
  put(uint32_t(awake));
  put(' ');
  put(uint32_t(g_rec[0]));
  put('\n');
  put("end\n");
  for (;;) {
  }
}
