#include "interrupt_latch.h"

extern "C" {
#include <sim_core.h>
#include <sim_io.h>
}

namespace sim {

bool InterruptLatch::start() {
  avr_int_table_t& t = b_.avr->interrupts;
  for (int i = 0; i < t.vector_count; ++i)
    if (t.vector[i]->vector == vector_) v_ = t.vector[i];
  if (!v_) return false;
  avr_register_io_write(b_.avr, enable_reg_, on_write, this);
  return true;
}

void InterruptLatch::on_write(avr_t* avr, avr_io_addr_t addr, uint8_t v, void* param) {
  InterruptLatch& l = *static_cast<InterruptLatch*>(param);
  avr_core_watch_write(avr, addr, v);
  // Level, not edge: enabled with the flag set, the chip takes the interrupt (another
  // watcher of this register may have stored the value before this one runs).
  if ((v & (1u << l.enable_bit_)) && (avr->data[l.flag_reg_] & (1u << l.flag_bit_)) &&
      !l.v_->pending) {
    avr_raise_interrupt(avr, l.v_);
    ++l.latched_;
  }
}

}  // namespace sim
