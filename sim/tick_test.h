// --tick-test HZ: the plant is left out and both LS7184s clock at a fixed HZ, counting up
// for the first half of the window and down for the second (with a 0.1 s pause between,
// so one telemetry frame carries the peak count), with both CLK edges on the
// same cycle (the worst case: INT0 and INT1 pending together). The window opens once the
// firmware has enabled both external interrupts and closes 0.25 s before --duration so
// the last telemetry frame carries the final counts. The host compares the counts sent
// (summary) with the firmware's count1/count2 (telemetry): equal means lossless.
// --tick-test-phase-us shifts the whole tick train against the firmware's timers: whether
// a rate loses counts depends on where the ticks fall relative to the interrupts-off
// sections, so a rate is judged at several phases. --tick-test-commands-hz sends a Manual
// command (v5 0.2 m/s) that often during the window, as a host would: the serial RX
// path and the command staging run, and the loop in Manual while the counts are
// plausible. From the simulator, at fixed simulated times, so a run is reproducible.
#pragma once
#include <stdint.h>

#include "board.h"
#include "ls7184.h"
#include "serial_link.h"

namespace sim {

class TickTest {
 public:
  TickTest(Board& b, double hz, double duration_s, Ls7184* e1, Ls7184* e2,
           double phase_s = 0, SerialLink* link = nullptr, double commands_hz = 0)
      : b_(b), hz_(hz), duration_(duration_s), phase_(phase_s), e1_(e1), e2_(e2),
        link_(link), commands_hz_(commands_hz) {}
  void start();
  // The shortest --duration whose window holds the settle time, the phase, some counting
  // either way, the pause and the tail (the firmware's boot before EIMSK comes on top).
  static double min_duration(double phase_s);
  double window_start() const { return t_start_; }
  double window_end() const { return t_end_; }
  double reversal() const { return t_rev_; }
  bool opened() const { return opened_; }

 private:
  static avr_cycle_count_t on_wait(avr_t* avr, avr_cycle_count_t when, void* param);
  static avr_cycle_count_t on_tick(avr_t* avr, avr_cycle_count_t when, void* param);
  static avr_cycle_count_t on_command(avr_t* avr, avr_cycle_count_t when, void* param);
  Board& b_;
  double hz_, duration_, phase_;
  Ls7184 *e1_, *e2_;
  SerialLink* link_;
  double commands_hz_;
  bool opened_ = false;
  bool stop_sent_ = false;  // the first command is a Stop, the rest Manual
  double t_start_ = -1, t_end_ = -1, t_rev_ = -1;  // reversal: start of the pause
  double next_ = 0;  // fractional cycle of the next tick
  uint64_t rev_cycle_ = 0, resume_cycle_ = 0, end_cycle_ = 0;
};

}  // namespace sim
