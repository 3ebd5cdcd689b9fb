// A watchdog rule simavr 1.6 lacks. In the ATmega328P's interrupt-and-system-reset mode
// (WDE and WDIE set) the first time-out requests WDT_vect; the datasheet (§10.9.2, WDIE)
// keeps "the Watchdog Reset security while using the interrupt": if the vector has not
// run by the next time-out, the chip resets. simavr instead keeps requesting the
// interrupt for ever, so a firmware hung with interrupts off would never be reset.
// Here: when the request is still pending just before the second time-out, WDIE is
// cleared (the chip's switch to reset mode), and simavr's own watchdog then resets.
//
// It also times the feeding: the longest interval between two WDR instructions (none
// counted across a reset), seen by wrapping the ioctl through which simavr's core hands
// WDR to its watchdog; that interval over the time-out in force during it (the firmware
// sets a time-out for its control period right after a feed); and how much longer than
// the control period (Timer1's, read at each feed) an interval was, over the intervals
// whose period did not change. simavr's 128 kHz is exact; the chip's oscillator is only "typical"
// (datasheet Table 10-3), so the firmware must feed well inside the time-out.
#pragma once
#include <stdint.h>

#include "board.h"

namespace sim {

class WatchdogFix {
 public:
  explicit WatchdogFix(Board& b) : b_(b) {}
  void start();
  uint32_t forced() const { return forced_; }  // second time-outs turned into resets
  uint64_t feed_max_cycles() const { return feed_max_; }
  double feed_max_ratio() const { return ratio_max_; }  // interval / time-out in force
  uint64_t feed_late_max_cycles() const { return late_max_; }  // interval - period
  uint64_t timeout_cycles() const;  // of the prescaler set now (WDTCSR)

 private:
  static void on_pending(avr_irq_t* irq, uint32_t value, void* param);
  static avr_cycle_count_t on_second_timeout(avr_t* avr, avr_cycle_count_t when, void* param);
  static int on_ioctl(avr_io_t* io, uint32_t ctl, void* io_param);
  Board& b_;
  uint32_t forced_ = 0;
  uint64_t period_cycles() const;  // Timer1's compare-A period (CTC)
  uint64_t last_feed_ = 0, feed_max_ = 0, late_max_ = 0, last_period_ = 0;
  double ratio_max_ = 0;
  bool fed_ = false;  // last_feed_ is valid (a WDR since the last reset)
  int (*ioctl_)(avr_io_t*, uint32_t, void*) = nullptr;
};

}  // namespace sim
