// The ADC's sample-and-hold, which simavr leaves out. simavr computes a conversion's
// result from the input voltage at the moment the firmware reads ADCL; an ATmega328P
// samples its input 1.5 ADC clocks after a normal conversion starts (13.5 for the first
// one after ADEN, which takes 25 clocks) and converts that held value (datasheet, ADC
// chapter, "Prescaling and Conversion Timing"). The firmware starts one channel at a
// control step's poll and reads it at the next one, milliseconds later: without the hold
// the simulated reading is the current at the read, not at the sample. Not modelled:
// the conversion begins at the ADC clock's next rising edge after the ADSC write (the
// prescaler runs freely while ADEN is set), up to one ADC clock (8 us) later.
//
// How: the models give every analog input here (set_input) instead of to simavr.
// simavr's ADC_IRQ_OUT_TRIGGER, raised when ADSC starts a conversion, schedules the
// sample; from then the channel's value in simavr's ADC stays the sampled one until the
// next conversion starts (the firmware reads the result before it starts another; a
// read after that is not modelled), while every other channel follows its input.
#pragma once
#include <stdint.h>

#include "board.h"

namespace sim {

class AdcHold {
 public:
  static constexpr int kChannels = 8;
  explicit AdcHold(Board& b) : b_(b) {}
  void start();  // hooks simavr's ADC (after the core is made)
  // The voltage on ADC`ch` from now on [mV].
  void set_input(int ch, uint32_t mv);

 private:
  static void on_trigger(avr_irq_t* irq, uint32_t value, void* param);
  static avr_cycle_count_t on_sample(avr_t* avr, avr_cycle_count_t when, void* param);
  void release();
  void to_simavr(int ch, uint32_t mv);

  Board& b_;
  avr_irq_t* irq_ = nullptr;
  uint32_t input_[kChannels] = {};
  int sampling_ = -1;   // channel whose conversion started and is not sampled yet
  int held_ = -1;       // channel whose simavr value is the sampled one
  bool first_ = true;   // the next conversion is the first since the reset (ADEN set)
};

}  // namespace sim
