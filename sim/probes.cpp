#include "probes.h"

#include <algorithm>

extern "C" {
#include <sim_interrupts.h>
#include <sim_io.h>
}

#include "avr_regs.h"

namespace sim {

static constexpr uint8_t kPaint = 0xA5;
static Probes* g_probes = nullptr;  // simavr's reset hook carries no parameter
static void (*g_core_reset)(avr_t*) = nullptr;

uint16_t Probes::reg_ram_end() { return reg::kRamEnd; }

void Probes::paint() {
  // Leave the top bytes alone: simavr's reset already placed SP at RAMEND.
  uint8_t* d = b_.avr->data;
  const uint16_t sp = uint16_t(d[reg::kSpl] | (d[reg::kSph] << 8));
  for (uint32_t a = static_end_; a < sp && a <= reg::kRamEnd; a++) d[a] = kPaint;
}

uint32_t Probes::stack_peak_painted() {
  const uint8_t* d = b_.avr->data;
  uint32_t a = static_end_;
  while (a <= reg::kRamEnd && d[a] == kPaint) a++;
  return std::max<uint32_t>(peak_before_, reg::kRamEnd + 1 - a);
}

void Probes::start(uint16_t static_end) {
  static_end_ = static_end;
  paint();
  avr_register_io_write(b_.avr, reg::kGpior0, on_gpior0, this);
  for (int k = 0; k < 2; k++) {
    isr_param_[k] = {this, k};
    avr_irq_t* irq = avr_get_interrupt_irq(b_.avr, k == 0 ? reg::kInt0Vector : reg::kInt1Vector);
    if (irq) avr_irq_register_notify(irq + AVR_INT_IRQ_RUNNING, on_isr, &isr_param_[k]);
  }
  if (avr_irq_t* irq = avr_get_interrupt_irq(b_.avr, reg::kTimer1CompAVector))
    avr_irq_register_notify(irq + AVR_INT_IRQ_PENDING, on_tick, this);
  for (uint8_t v = 1; v < reg::kVectorCount; v++) {
    if (v == reg::kTimer1CompAVector) continue;  // the step itself runs in this one
    if (avr_irq_t* irq = avr_get_interrupt_irq(b_.avr, v))
      avr_irq_register_notify(irq + AVR_INT_IRQ_RUNNING, on_any_isr, this);
  }
  g_probes = this;
  g_core_reset = b_.avr->reset;
  b_.avr->reset = on_reset;
}

void Probes::sample_sp() {
  const uint8_t* d = b_.avr->data;
  const uint16_t sp = uint16_t(d[reg::kSpl] | (d[reg::kSph] << 8));
  if (sp < min_sp_ && sp >= reg::kRamStart) min_sp_ = sp;  // below: SP not yet set up
}

void Probes::on_gpior0(avr_t* avr, avr_io_addr_t addr, uint8_t v, void* param) {
  Probes& p = *static_cast<Probes*>(param);
  const uint8_t old = avr->data[addr];
  avr->data[addr] = v;  // an I/O-write hook must store the value itself
  const uint64_t now = p.b_.cycle();
  const uint8_t rise = uint8_t(v & ~old), fall = uint8_t(old & ~v);
  if (rise & pins::kMarkerStep) {
    p.step_start_ = now;
    p.in_step_ = true;
    p.nested_cycles_ = 0;
    if (p.tick_) p.latency_.add(uint32_t(now - p.tick_));
    p.tick_ = 0;
  }
  if ((fall & pins::kMarkerStep) && p.in_step_) {
    const uint64_t total = now - p.step_start_;
    p.step_.add(uint32_t(total));
    p.step_own_.add(uint32_t(total - std::min(total, p.nested_cycles_)));
    p.in_step_ = false;
  }
  if (rise & pins::kMarkerUsb) { p.usb_start_ = now; p.in_usb_ = true; }
  if ((fall & pins::kMarkerUsb) && p.in_usb_) {
    p.usb_.add(uint32_t(now - p.usb_start_));
    p.in_usb_ = false;
  }
  p.sample_sp();
}

void Probes::on_isr(avr_irq_t*, uint32_t value, void* param) {
  IsrParam& ip = *static_cast<IsrParam*>(param);
  Probes& p = *ip.self;
  const uint64_t now = p.b_.cycle();
  if (value) {
    p.isr_start_[ip.k] = now;
    p.sample_sp();
  } else if (p.isr_start_[ip.k]) {
    p.isr_[ip.k].add(uint32_t(now - p.isr_start_[ip.k]));
    p.isr_n_[ip.k]++;
    p.isr_start_[ip.k] = 0;
  }
}

// The 4-cycle response comes before simavr raises RUNNING and RETI's 4 cycles after it
// lowers it (summary.cpp, encoder_isr_cycles): both are the interrupt's, not the step's.
void Probes::on_any_isr(avr_irq_t*, uint32_t value, void* param) {
  Probes& p = *static_cast<Probes*>(param);
  const uint64_t now = p.b_.cycle();
  if (value) {
    if (p.nested_depth_++ == 0) p.nested_start_ = now;
  } else if (p.nested_depth_ > 0 && --p.nested_depth_ == 0 && p.in_step_ &&
             p.nested_start_ >= p.step_start_) {
    p.nested_cycles_ += now - p.nested_start_ + 4 + 4;
  }
}

void Probes::vector_delayed(uint64_t since, uint32_t cycles) {
  for (uint64_t& start : isr_start_)
    if (start && start >= since) start += cycles;
  if (nested_depth_ > 0 && nested_start_ >= since) nested_start_ += cycles;
}

void Probes::on_tick(avr_irq_t*, uint32_t value, void* param) {
  Probes& p = *static_cast<Probes*>(param);
  if (value) p.tick_ = p.b_.cycle();  // a skipped (overrun) tick is replaced by the next
}

void Probes::on_reset(avr_t* avr) {
  Probes& p = *g_probes;
  // Take the stack high-water mark before the RAM is reinitialised.
  p.peak_before_ = std::max(p.peak_before_, p.stack_peak_painted());
  if (g_core_reset) g_core_reset(avr);
  p.cycle_at_reset = avr->cycle;
  p.reset_pending = true;
}

void Probes::after_reset() {
  reset_pending = false;
  resets_++;
  reset_t_.push_back(b_.seconds());
  // simavr's watchdog sets WDRF in MCUSR as part of the reset it triggers.
  if (b_.avr->data[reg::kMcusr] & (1u << reg::kWdrf)) wdt_resets_++;
  in_step_ = in_usb_ = false;
  isr_start_[0] = isr_start_[1] = 0;
  nested_depth_ = 0;
  paint();
}

}  // namespace sim
