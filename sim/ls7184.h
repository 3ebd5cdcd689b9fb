// One LS7184 quadrature-to-clock chip on the encoder shield: it turns the encoder's A/B
// edges into one CLK pulse per count (x1, x2 or x4 per quadrature cycle) and an UP/DN
// level. Wired from firmware/pins.h: CLK to INT0/INT1, UP/DN to a digital input.
//
// The model does not simulate A/B: it is given the rotor angle at both ends of each plant
// step and emits a CLK pulse at the interpolated cycle where the angle crosses each count
// boundary (512 * mode boundaries per rotor turn). UP/DN is set before the rising edge;
// CLK stays high kPulseCycles (~1 us, the RBIAS-set pulse width) and pulses are kept at
// least kMinGapCycles apart, so two never overlap even at the highest rates.
#pragma once
#include <stdint.h>

#include <deque>

#include "board.h"

namespace sim {

class Ls7184 {
 public:
  static constexpr uint64_t kPulseCycles = 16;   // 1 us high at 16 MHz
  static constexpr uint64_t kMinGapCycles = 8;   // 0.5 us low before the next pulse

  Ls7184(Board& b, pins::PortPin clk, pins::PortPin updn, uint16_t counts_per_turn,
         uint8_t mode);

  void start();  // drives CLK low and UP/DN high; registers for re-arming after resets
  // The rotor went from angle phi0 at cycle c0 to phi1 at c1 (linear in between).
  void advance(double phi0, double phi1, uint64_t c0, uint64_t c1);
  // An extra pulse (fault injection or --tick-test) at cycle c; a glitch ignores `up` and
  // counts the way UP/DN shows when it fires.
  void pulse_at(uint64_t c, bool up, bool glitch = false);
  // A wiring fault: UP/DN reaches the firmware inverted (A and B swapped at the encoder,
  // or the encoder mounted the other way), so every count goes the wrong way.
  void set_miswired(bool on) { miswired_ = on; }
  // A cut cable: from cycle c on the chip sends no more pulses (the rotor still turns).
  void cut_from(uint64_t c) { cut_from_ = c; }

  int64_t sent_up() const { return up_; }
  int64_t sent_down() const { return down_; }
  int64_t sent_net() const { return up_ - down_; }
  int64_t glitches() const { return glitches_; }
  uint64_t late_pulses() const { return late_; }   // delayed by the minimum spacing
  uint64_t max_queue() const { return max_queue_; }

 private:
  struct Pulse {
    uint64_t cycle;
    bool up, glitch;
  };
  static avr_cycle_count_t on_timer(avr_t* avr, avr_cycle_count_t when, void* param);
  void schedule();
  void rearm();

  Board& b_;
  pins::PortPin clk_, updn_;
  double counts_per_rad_;
  int64_t position_ = 0;  // floor(phi * counts_per_rad): the count the chip last emitted
  bool position_valid_ = false;
  std::deque<Pulse> queue_;
  bool timer_armed_ = false, clk_high_ = false;
  bool updn_level_ = true;  // the UP/DN level driven last (start() drives it high)
  bool miswired_ = false;
  uint64_t cut_from_ = UINT64_MAX;
  uint64_t armed_for_ = 0, next_free_ = 0;
  int64_t up_ = 0, down_ = 0, glitches_ = 0;
  uint64_t late_ = 0, max_queue_ = 0;
};

}  // namespace sim
