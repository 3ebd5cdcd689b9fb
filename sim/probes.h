// Measurements taken from the outside, without instrumenting the firmware beyond the
// GPIOR0 markers of docs/design.md:
//  - control-step and USB-task cycles: GPIOR0 bit 0 / bit 1 rising to falling edge,
//    timestamped with the exact cycle counter in an I/O-write callback on GPIOR0;
//  - encoder ISR cycles: INT0/INT1 vector entry to RETI, from simavr's per-vector
//    "running" IRQ (raised when the core vectors, lowered by RETI). This excludes the
//    4-cycle interrupt response before the vector's JMP;
//  - the step's own cycles: its marker-to-marker cycles minus those of the interrupts
//    (any vector but the tick's own, with their response and RETI) that ran inside it,
//    mostly the encoder ISRs, whose share grows with the wheel speed;
//  - stack depth: the free RAM between the end of .data/.bss and RAMEND is painted with
//    a pattern before the firmware starts; the lowest overwritten byte is the high-water
//    mark (exact, whatever code ran). SP is also sampled at every marker edge, ISR entry
//    and plant step as a cross-check;
//  - control-step start latency: TIMER1_COMPA pending (the compare match, from simavr's
//    per-vector "pending" IRQ) to the GPIOR0 step marker; its spread is the start jitter;
//  - resets: a hook on the core's reset; a watchdog reset is told apart by MCUSR.WDRF.
#pragma once
#include <stdint.h>

#include <vector>

#include "board.h"
#include "stats.h"

namespace sim {


class Probes {
 public:
  explicit Probes(Board& b) : b_(b) {}
  // static_end: first RAM byte above .data + .bss (the stack may grow down to it).
  void start(uint16_t static_end);
  void after_reset();  // called from the main loop once a reset has happened
  // `cycles` were added after a vector taken at `since` or later (interrupt_delay.h's
  // wake-up): on the chip they come before it, so that interrupt starts that much later.
  void vector_delayed(uint64_t since, uint32_t cycles);
  void sample_sp();

  const Stats& step_cycles() const { return step_; }
  const Stats& step_own_cycles() const { return step_own_; }  // without nested interrupts
  const Stats& usb_cycles() const { return usb_; }
  const Stats& step_latency() const { return latency_; }  // compare match -> step marker
  const Stats& isr_cycles(int k) const { return isr_[k]; }
  uint64_t isr_count(int k) const { return isr_n_[k]; }
  uint32_t stack_peak_painted();      // RAMEND - lowest overwritten byte + 1
  uint32_t stack_peak_sampled() const { return uint32_t(reg_ram_end() - min_sp_); }
  uint16_t static_end() const { return static_end_; }
  uint32_t resets() const { return resets_; }
  uint32_t watchdog_resets() const { return wdt_resets_; }
  const std::vector<double>& reset_times() const { return reset_t_; }
  uint32_t painted_peak_before_resets() const { return peak_before_; }

  // Set by the reset hook; the main loop re-arms the models' timers and clears it.
  bool reset_pending = false;
  uint64_t cycle_at_reset = 0;

 private:
  static void on_gpior0(avr_t* avr, avr_io_addr_t addr, uint8_t v, void* param);
  static void on_isr(avr_irq_t* irq, uint32_t value, void* param);
  static void on_any_isr(avr_irq_t* irq, uint32_t value, void* param);
  static void on_tick(avr_irq_t* irq, uint32_t value, void* param);
  static void on_reset(avr_t* avr);
  static uint16_t reg_ram_end();
  void paint();

  Board& b_;
  uint16_t static_end_ = 0x100;
  uint16_t min_sp_ = 0xFFFF;
  uint64_t step_start_ = 0, usb_start_ = 0;
  bool in_step_ = false, in_usb_ = false;
  Stats step_, step_own_, usb_, isr_[2], latency_;
  // Interrupts nested in the step: depth of those running (only the tick's ISR re-enables
  // interrupts, so it stays 0 or 1), when the outer one started, their cycles this step.
  uint8_t nested_depth_ = 0;
  uint64_t nested_start_ = 0, nested_cycles_ = 0;
  uint64_t tick_ = 0;  // cycle of the last compare match not yet followed by a step
  uint64_t isr_start_[2] = {0, 0};
  uint64_t isr_n_[2] = {0, 0};
  struct IsrParam {
    Probes* self;
    int k;
  } isr_param_[2];
  uint32_t resets_ = 0, wdt_resets_ = 0, peak_before_ = 0;
  std::vector<double> reset_t_;
};

}  // namespace sim
