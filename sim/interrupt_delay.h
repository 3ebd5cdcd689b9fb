// Interrupt rules simavr 1.6 gets wrong. The first: after SEI, RETI or an OUT to SREG that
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

// The second here (interrupt_latch.h has a third): an interrupt that wakes the chip from
// sleep takes four cycles more to respond (datasheet §7.7.1; idle mode, whose clocks run
// on, adds no start-up time). simavr's
// sleep ends one cycle after the waking event (it advances 1 + the cycles to the next
// timer), so three more make the chip's four (test_interrupt_timing.py measures the
// sum). Called after each avr_run() with the state from before it: a run that began
// asleep and ended awake is where the wake-up happened. simavr has taken the vector in
// that same run, so the cycles come after it here; returns them, so that the probes can
// move the vector's start behind them (Probes::vector_delayed), where the chip has it.
inline uint8_t wake_up_response(avr_t* avr, int state_before) {
  if (state_before != cpu_Sleeping || avr->state != cpu_Running) return 0;
  avr->cycle += 3;
  return 3;
}

}  // namespace sim
