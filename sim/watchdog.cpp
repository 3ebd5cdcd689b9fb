#include "watchdog.h"

#include <string.h>

extern "C" {
#include <avr_watchdog.h>
#include <sim_interrupts.h>
#include <sim_io.h>
}

#include "avr_regs.h"

namespace sim {

static constexpr uint8_t kWdtVector = WDT_vect_num;
static constexpr uint8_t kWdif = WDIF, kWdie = WDIE, kWde = WDE;

// The one instance whose ioctl is wrapped (an avr_io_t carries no user pointer).
static WatchdogFix* g_feeding = nullptr;

void WatchdogFix::start() {
  avr_irq_t* irq = avr_get_interrupt_irq(b_.avr, kWdtVector);
  if (irq) avr_irq_register_notify(irq + AVR_INT_IRQ_PENDING, on_pending, this);
  for (avr_io_t* io = b_.avr->io_port; io; io = io->next) {
    if (io->kind && strcmp(io->kind, "watchdog") == 0 && io->ioctl && !g_feeding) {
      ioctl_ = io->ioctl;
      io->ioctl = on_ioctl;
      g_feeding = this;
    }
  }
  b_.rearm.push_back([this] { fed_ = false; });
}

int WatchdogFix::on_ioctl(avr_io_t* io, uint32_t ctl, void* io_param) {
  WatchdogFix& w = *g_feeding;
  if (ctl == AVR_IOCTL_WATCHDOG_RESET) {
    const uint64_t now = w.b_.cycle(), period = w.period_cycles();
    if (w.fed_) {
      const uint64_t interval = now - w.last_feed_;
      if (interval > w.feed_max_) w.feed_max_ = interval;
      // The time-out set now is the one in force since the last feed: the firmware
      // changes it only right after a feed (with a WDR of its own).
      const double ratio = double(interval) / double(w.timeout_cycles());
      if (ratio > w.ratio_max_) w.ratio_max_ = ratio;
      if (period == w.last_period_ && interval > period && interval - period > w.late_max_)
        w.late_max_ = interval - period;
    }
    w.last_feed_ = now;
    w.last_period_ = period;
    w.fed_ = true;
  }
  return w.ioctl_(io, ctl, io_param);
}

uint64_t WatchdogFix::timeout_cycles() const {
  // WDP3..0 select 2K..1024K cycles of the 128 kHz watchdog oscillator.
  const uint8_t c = b_.data(reg::kWdtcsr);
  const uint8_t wdp = uint8_t((c & 7) | ((c >> WDP3) & 1) << 3);
  return uint64_t((2048.0 * double(1u << (wdp > 9 ? 9 : wdp)) / 128000.0) * b_.freq());
}

uint64_t WatchdogFix::period_cycles() const {
  static const uint16_t kPrescale[8] = {0, 1, 8, 64, 256, 1024, 0, 0};  // CS12..10
  const uint16_t top = uint16_t(b_.data(reg::kOcr1aL) | b_.data(reg::kOcr1aH) << 8);
  return uint64_t(top + 1u) * kPrescale[b_.data(reg::kTccr1b) & 7];
}

void WatchdogFix::on_pending(avr_irq_t*, uint32_t value, void* param) {
  WatchdogFix& w = *static_cast<WatchdogFix*>(param);
  const uint8_t c = w.b_.data(reg::kWdtcsr);
  if (!value || !(c & (1u << kWde)) || !(c & (1u << kWdie))) return;
  // Just before simavr's next time-out (it re-arms at the same period).
  const uint64_t t = w.timeout_cycles();
  w.b_.at(w.b_.cycle() + (t > 64 ? t - 64 : t), on_second_timeout, &w);
}

avr_cycle_count_t WatchdogFix::on_second_timeout(avr_t* avr, avr_cycle_count_t, void* param) {
  WatchdogFix& w = *static_cast<WatchdogFix*>(param);
  uint8_t& c = avr->data[reg::kWdtcsr];
  if ((c & (1u << kWdif)) && (c & (1u << kWde)) && (c & (1u << kWdie))) {
    c = uint8_t(c & ~(1u << kWdie));  // still not serviced: reset mode from now on
    w.forced_++;
  }
  return 0;
}

}  // namespace sim
