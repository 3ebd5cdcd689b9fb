#include "adc_hold.h"

extern "C" {
#include <avr_adc.h>
}

#include "avr_regs.h"

namespace sim {

void AdcHold::start() {
  irq_ = avr_io_getirq(b_.avr, AVR_IOCTL_ADC_GETIRQ, 0);
  avr_irq_register_notify(irq_ + ADC_IRQ_OUT_TRIGGER, on_trigger, this);
  // simavr's reset drops our timer and restarts the ADC: a pending sample is lost and
  // the next conversion is a first one again. (ADEN cleared by the firmware is not
  // followed: this firmware sets it once.)
  b_.rearm.push_back([this] {
    sampling_ = -1;
    release();
    first_ = true;
  });
}

void AdcHold::to_simavr(int ch, uint32_t mv) { avr_raise_irq(irq_ + ADC_IRQ_ADC0 + ch, mv); }

void AdcHold::set_input(int ch, uint32_t mv) {
  if (ch < 0 || ch >= kChannels) return;
  input_[ch] = mv;
  if (ch != held_ && irq_) to_simavr(ch, mv);
}

void AdcHold::release() {
  if (held_ < 0) return;
  to_simavr(held_, input_[held_]);
  held_ = -1;
}

void AdcHold::on_trigger(avr_irq_t*, uint32_t value, void* param) {
  AdcHold& h = *static_cast<AdcHold*>(param);
  h.release();  // the previous result has been read by now (see the header)
  union {
    avr_adc_mux_t mux;
    uint32_t v;
  } e{};
  e.v = value;  // as simavr packs it
  h.sampling_ = (e.mux.kind == ADC_MUX_SINGLE && e.mux.src < kChannels) ? int(e.mux.src) : -1;
  if (h.sampling_ < 0) return;  // temperature, references, differential: nothing held
  // simavr raises the trigger from inside the ADCSRA write, which it has stored: its
  // ADPS bits give the ADC clock, CPU / 2^ADPS (0 counts as 2).
  const uint8_t adps = h.b_.data(ADCSRA) & 0x07;
  const uint64_t div = uint64_t(1) << (adps ? adps : 1);
  const uint64_t delay = h.first_ ? div * 27 / 2 : div * 3 / 2;  // 13.5 or 1.5 ADC clocks
  h.first_ = false;
  h.b_.cancel(on_sample, &h);
  h.b_.at(h.b_.cycle() + delay, on_sample, &h);
}

avr_cycle_count_t AdcHold::on_sample(avr_t*, avr_cycle_count_t, void* param) {
  AdcHold& h = *static_cast<AdcHold*>(param);
  if (h.sampling_ < 0) return 0;
  h.held_ = h.sampling_;
  h.sampling_ = -1;
  h.to_simavr(h.held_, h.input_[h.held_]);  // what the conversion returns
  return 0;
}

}  // namespace sim
