// An interrupt rule simavr 1.6 lacks. On the ATmega328P a flag set while its interrupt
// is disabled stays set, and the interrupt runs as soon as it is enabled (datasheet §7:
// "the interrupt will be executed when the enable bit is set" while the flag is still
// set). simavr sets the flag but never queues the interrupt, and one queued and then
// masked before it ran is dropped: the tick is lost. The firmware masks the control tick
// (Timer1 COMPA) while the USB task has the MAX3421E selected (time_base::hold_tick), so
// that would drop ticks. Here: a write that enables the interrupt while its flag is set
// queues it, as the chip does.
#pragma once
#include <stdint.h>

#include "board.h"

extern "C" {
#include <sim_interrupts.h>
}

namespace sim {

class InterruptLatch {
 public:
  InterruptLatch(Board& b, uint8_t vector, uint16_t enable_reg, uint8_t enable_bit,
                 uint16_t flag_reg, uint8_t flag_bit)
      : b_(b), vector_(vector), enable_reg_(enable_reg), enable_bit_(enable_bit),
        flag_reg_(flag_reg), flag_bit_(flag_bit) {}
  // Looks the vector up and watches writes of its enable register; false if this core
  // has no such vector.
  bool start();
  uint32_t latched() const { return latched_; }  // interrupts queued at their enabling

 private:
  static void on_write(avr_t* avr, avr_io_addr_t addr, uint8_t v, void* param);

  Board& b_;
  uint8_t vector_;
  uint16_t enable_reg_;
  uint8_t enable_bit_;
  uint16_t flag_reg_;
  uint8_t flag_bit_;
  avr_int_vector_t* v_ = nullptr;
  uint32_t latched_ = 0;
};

}  // namespace sim
