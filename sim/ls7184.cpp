#include "ls7184.h"

#include <algorithm>
#include <cmath>

namespace sim {

Ls7184::Ls7184(Board& b, pins::PortPin clk, pins::PortPin updn, uint16_t counts_per_turn,
               uint8_t mode)
    : b_(b), clk_(clk), updn_(updn),
      counts_per_rad_(double(counts_per_turn) * mode / (2.0 * M_PI)) {}

void Ls7184::start() {
  // CLK idles low, which the pin already reads (its IRQ starts at 0). Raising it to 0
  // explicitly would look like a low level to simavr's INT0 model while EICRA is still 0
  // after reset, and its level-trigger poller then keeps re-raising INT0 for a while.
  b_.drive_input(updn_, true);
  b_.rearm.push_back([this] { rearm(); });
}

void Ls7184::rearm() {
  // After a reset simavr dropped our timer; the pins keep their external levels.
  timer_armed_ = false;
  if (clk_high_) {
    b_.drive_input(clk_, false);
    clk_high_ = false;
  }
  // The reset cleared PINx but not the pin IRQ's value, and simavr drops a raise that
  // repeats the IRQ's value: force UP/DN back into PINx without making an edge.
  avr_irq_t* irq = b_.pin_irq(updn_);
  const uint32_t level = irq->value;
  irq->value = !level;
  avr_raise_irq(irq, level);
  next_free_ = b_.cycle();
  schedule();
}

void Ls7184::advance(double phi0, double phi1, uint64_t c0, uint64_t c1) {
  if (!position_valid_) {
    position_ = int64_t(std::floor(phi0 * counts_per_rad_));
    position_valid_ = true;
  }
  const int64_t target = int64_t(std::floor(phi1 * counts_per_rad_));
  if (target == position_) return;
  if (c1 > cut_from_) {  // cut: the count moves on, no pulse reaches the firmware
    position_ = target;
    return;
  }
  const double x0 = phi0 * counts_per_rad_, x1 = phi1 * counts_per_rad_;
  const double span = x1 - x0;
  const bool up = target > position_;
  // Boundary crossed going up from n to n+1 sits at x = n+1; going down from n to n-1 at x = n.
  while (position_ != target) {
    const double boundary = up ? double(position_ + 1) : double(position_);
    double f = span != 0.0 ? (boundary - x0) / span : 1.0;
    f = std::min(1.0, std::max(0.0, f));
    const uint64_t c = c0 + uint64_t(f * double(c1 - c0) + 0.5);
    queue_.push_back({c, up, false});
    position_ += up ? 1 : -1;
  }
  max_queue_ = std::max<uint64_t>(max_queue_, queue_.size());
  schedule();
}

void Ls7184::pulse_at(uint64_t c, bool up, bool glitch) {
  // Keep the queue in time order (plant pulses arrive in order; extras may not).
  auto it = std::upper_bound(queue_.begin(), queue_.end(), c,
                             [](uint64_t v, const Pulse& p) { return v < p.cycle; });
  queue_.insert(it, Pulse{c, up, glitch});
  max_queue_ = std::max<uint64_t>(max_queue_, queue_.size());
  if (timer_armed_ && !clk_high_ && queue_.front().cycle < armed_for_) {
    b_.cancel(on_timer, this);  // an earlier pulse came in: wake up sooner
    timer_armed_ = false;
  }
  schedule();
}

void Ls7184::schedule() {
  if (timer_armed_ || queue_.empty()) return;
  uint64_t c = std::max(queue_.front().cycle, next_free_);
  c = std::max(c, b_.cycle() + 1);
  timer_armed_ = true;
  armed_for_ = c;
  b_.at(c, on_timer, this);
}

avr_cycle_count_t Ls7184::on_timer(avr_t*, avr_cycle_count_t when, void* param) {
  Ls7184& s = *static_cast<Ls7184*>(param);
  const uint64_t now = s.b_.abs(when);
  if (s.clk_high_) {
    s.b_.drive_input(s.clk_, false);
    s.clk_high_ = false;
    s.next_free_ = now + kMinGapCycles;
    if (s.queue_.empty()) {
      s.timer_armed_ = false;
      return 0;
    }
    const uint64_t c = std::max(s.queue_.front().cycle, s.next_free_);
    s.armed_for_ = c;
    return s.b_.rel(c);
  }
  if (s.queue_.empty()) {
    s.timer_armed_ = false;
    return 0;
  }
  const Pulse p = s.queue_.front();
  s.queue_.pop_front();
  if (now > p.cycle + kPulseCycles + kMinGapCycles) s.late_++;
  // UP/DN as the firmware sees it: the pulse's direction, inverted when miswired; a glitch
  // (noise on CLK) leaves it as it is and counts the way it shows. `up` is in the rotor's
  // sense, for the counts sent.
  const bool level = p.glitch ? s.updn_level_ : p.up != s.miswired_;
  const bool up = level != s.miswired_;
  // UP/DN first: the firmware's ISR samples it after the CLK edge it is woken by.
  s.b_.drive_input(s.updn_, level);
  s.updn_level_ = level;
  s.b_.drive_input(s.clk_, true);
  s.clk_high_ = true;
  (up ? s.up_ : s.down_)++;
  if (p.glitch) s.glitches_++;
  return s.b_.rel(now + kPulseCycles);
}

}  // namespace sim
