// Another interrupt rule simavr 1.6 gets wrong: after SEI, RETI or an OUT to SREG that
// sets I, the ATmega328P runs exactly one more instruction before a pending interrupt
// (datasheet §7.7, instruction set manual: SEI, RETI). simavr sets interrupt_state to -2
// and counts it up once per instruction, so two instructions run: every interrupt that
// waits out an ISR or an interrupts-off section starts an instruction late, which the
// encoder tick test (two pending INTn behind a UART ISR and two cli sections) pays for
// with lost counts the chip would not lose. Called after each avr_run(): -1 there means
// the SEI/RETI/OUT has just run (its own service call counted -2 up), so the interrupt is
// made due after the next instruction, as on the chip.
#pragma once

extern "C" {
#include <sim_avr.h>
#include <sim_interrupts.h>
}

namespace sim {

inline void one_instruction_after_sei(avr_t* avr) {
  if (avr->interrupt_state == -1 && avr->sreg[S_I])
    avr->interrupt_state = avr_has_pending_interrupts(avr) ? 1 : 0;
}

}  // namespace sim
