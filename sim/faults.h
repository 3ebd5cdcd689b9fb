// Fault injection, each at a simulated time given on the command line:
//  - encoder glitch: N spurious LS7184 clock pulses on encoder 1 (the UP/DN level it
//    shows, i.e. what EMI on a CLK line does), on top of the real ones, spaced
//    --encoder-glitch-spacing-us apart (default 10 us; at the chip's 1.5 us minimum the
//    firmware's ~38-cycle ISR cannot keep up and loses some, as the real one would);
//  - serial garbage: N random bytes (fixed seed, never 0x00-free) into the AVR's RX;
//  - truncated frame: a valid Manual command frame cut short, then the 0x00 delimiter;
//  - TX cut: from then on nothing the AVR sends reaches the host (SerialLink::cut_to_host);
//  - stalled wheel: handled by the plant (PlantOptions), listed here for the summary;
//  - hang: the CPU gets stuck in a loop with interrupts off, as a software bug would
//    leave it; only the firmware's own watchdog (modelled by simavr) gets it out. The
//    main loop applies it between instructions (a timer callback cannot move the PC);
//  - hang in the step: the same loop, but entered from the control step's own code (the
//    first instruction after the time with GPIOR0's step marker set and the I flag on),
//    with interrupts left on: the step never returns, every ISR still runs; or, with
//    --hang-in-step-for S, it returns to the step's code after S (a step that overran).
#pragma once
#include <stdint.h>

#include <string>
#include <vector>

#include "board.h"
#include "ls7184.h"
#include "serial_link.h"

namespace sim {

// A whole Manual command frame (mode 0, rho 10, w5 0) as the host would send it.
std::vector<uint8_t> manual_frame(float v5);
// A Stop command frame: what a host sends first, as the firmware moves only after one.
std::vector<uint8_t> stop_frame();

struct FaultOptions {
  double glitch_at = -1;
  int glitch_count = 0;
  double glitch_spacing_us = 10;  // between spurious pulses (>= the chip's 1.5 us minimum)
  double garbage_at = -1;
  int garbage_bytes = 0;
  double truncated_at = -1;
  double tx_cut_at = -1;
  double hang_at = -1;
  double hang_in_step_at = -1;
  double hang_in_step_for = 0;  // 0: for good
  int stall_wheel = 0;
  double stall_at = 0;
  uint32_t seed = 12345;
};

struct FaultRecord {
  std::string kind;
  double t;
  int64_t amount;
};

class Faults {
 public:
  Faults(Board& b, const FaultOptions& o, Ls7184* enc1, SerialLink* link)
      : b_(b), o_(o), enc1_(enc1), link_(link) {}
  void start();
  const std::vector<FaultRecord>& injected() const { return done_; }
  void note(const std::string& kind, double t, int64_t amount) { done_.push_back({kind, t, amount}); }
  bool hang_pending = false;  // set by the timer, applied by apply_hang() from the main loop
  void apply_hang();          // may wait (hang in the step): then hang_pending stays set
  bool parked() const { return resume_cycle_ != 0; }  // a hang in the step that will end
  void resume_if_due();  // from the main loop: back to the step's code once it is time

 private:
  enum Kind { kGlitch, kGarbage, kTruncated, kTxCut, kHang, kHangInStep };
  struct Event {
    Faults* self;
    Kind kind;
    uint64_t cycle;
    bool fired;
  };
  static avr_cycle_count_t on_event(avr_t* avr, avr_cycle_count_t when, void* param);
  void fire(Event& e);
  void arm(Event& e);

  Board& b_;
  FaultOptions o_;
  Ls7184* enc1_;
  SerialLink* link_;
  std::vector<Event> events_;
  std::vector<FaultRecord> done_;
  bool in_step_ = false;  // the pending hang waits for the control step
  uint64_t resume_cycle_ = 0;
  uint32_t resume_pc_ = 0, loop_pc_ = 0;
};

// The first `keep` bytes of a COBS-encoded Manual command frame (without its 0x00).
std::vector<uint8_t> truncated_manual_frame(size_t keep);

}  // namespace sim
