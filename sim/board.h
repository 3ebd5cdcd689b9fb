// The simulated Uno: the simavr core plus a monotonic cycle clock and pin helpers that
// every model shares. Models take their pins from firmware/pins.h through PortPin.
#pragma once
#include <stdint.h>

#include <functional>
#include <vector>

#include "../firmware/pins.h"

extern "C" {
#include <sim_avr.h>
#include <sim_cycle_timers.h>
#include <sim_irq.h>
}

namespace sim {

struct Board {
  avr_t* avr = nullptr;
  // simavr may restart avr->cycle at a reset (watchdog); `base` keeps our clock monotonic
  // so summaries and schedules never go backwards.
  uint64_t base = 0;

  uint64_t cycle() const { return base + avr->cycle; }
  double freq() const { return double(avr->frequency); }
  double seconds() const { return double(cycle()) / freq(); }
  // Clamped to [0, 2^62] (NaN: 0): out of range, the cast would be undefined. The CLI
  // refuses such times; 2^62 leaves room for sums with the clock.
  uint64_t cycles_of(double s) const {
    const double c = s * freq() + 0.5;
    return c >= 0 ? (c < 0x1p62 ? uint64_t(c) : uint64_t(1) << 62) : 0;
  }

  uint8_t data(uint16_t addr) const { return avr->data[addr]; }
  // Output level the firmware drives on a pin (PORT bit with DDR set), else -1 (input).
  int driven_level(const pins::PortPin& p) const;
  // The ioport IRQ of a pin: raising it drives the pin from outside (an input to the AVR).
  avr_irq_t* pin_irq(const pins::PortPin& p) const;
  void drive_input(const pins::PortPin& p, bool level) const;

  // Registers a simavr cycle timer at an absolute cycle of our clock (at least 1 ahead).
  void at(uint64_t abs_cycle, avr_cycle_timer_t cb, void* param) const;
  void cancel(avr_cycle_timer_t cb, void* param) const;
  // Our clock's cycle for a `when` simavr handed a timer callback, and back.
  uint64_t abs(avr_cycle_count_t when) const { return base + when; }
  avr_cycle_count_t rel(uint64_t abs_cycle) const { return avr_cycle_count_t(abs_cycle - base); }

  // Models whose cycle timers must be registered again after a reset (simavr's
  // avr_reset() clears every cycle timer, ours included).
  std::vector<std::function<void()>> rearm;
};

}  // namespace sim
