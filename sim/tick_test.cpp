#include "tick_test.h"

#include <cstdio>

#include "avr_regs.h"
#include "faults.h"

namespace sim {

static constexpr double kSettle = 0.010;  // after EIMSK is set, let init finish
static constexpr double kTail = 0.25;     // quiet time before the end for the last frame
static constexpr double kPause = 0.10;    // quiet time at the reversal for the peak frame
static constexpr double kCounting = 0.10; // at least this long counting, up and down

double TickTest::min_duration(double phase_s) {
  return kSettle + phase_s + kCounting + kPause + kTail;
}

void TickTest::start() {
  b_.at(b_.cycle() + b_.cycles_of(1e-3), on_wait, this);
  b_.rearm.push_back([this] {
    // A reset mid-test: wait for the firmware to enable the interrupts again.
    if (!opened_ || b_.seconds() < t_end_) b_.at(b_.cycle() + b_.cycles_of(1e-3), on_wait, this);
  });
}

avr_cycle_count_t TickTest::on_wait(avr_t*, avr_cycle_count_t when, void* param) {
  TickTest& t = *static_cast<TickTest*>(param);
  const uint8_t both = (1u << 0) | (1u << 1);  // INT0, INT1 in EIMSK
  if ((t.b_.data(reg::kEimsk) & both) != both) return when + t.b_.cycles_of(1e-3);
  if (!t.opened_) {
    const double start = t.b_.seconds() + kSettle + t.phase_, end = t.duration_ - kTail;
    if (end - start < kPause) {  // the firmware came up too late (main checks the rest)
      std::fprintf(stderr, "dwt-robot-sim: --tick-test: no room for the window before "
                           "--duration: not run\n");
      return 0;
    }
    t.opened_ = true;
    t.t_start_ = start;
    t.t_end_ = end;
    t.t_rev_ = 0.5 * (t.t_start_ + t.t_end_ - kPause);
    t.rev_cycle_ = t.b_.cycles_of(t.t_rev_);
    t.resume_cycle_ = t.b_.cycles_of(t.t_rev_ + kPause);
    t.end_cycle_ = t.b_.cycles_of(t.t_end_);
    t.next_ = double(t.b_.cycles_of(t.t_start_));
  }
  if (t.next_ < double(t.end_cycle_)) t.b_.at(uint64_t(t.next_), on_tick, &t);
  if (t.link_ && t.commands_hz_ > 0) t.b_.at(t.b_.cycles_of(t.t_start_), on_command, &t);
  return 0;
}

avr_cycle_count_t TickTest::on_command(avr_t*, avr_cycle_count_t when, void* param) {
  TickTest& t = *static_cast<TickTest*>(param);
  const uint64_t now = t.b_.abs(when);
  if (now >= t.end_cycle_) return 0;
  // First a Stop, as a host session does: the firmware moves only after one.
  t.link_->inject(t.stop_sent_ ? manual_frame(0.2f) : stop_frame());
  t.stop_sent_ = true;
  return t.b_.rel(now + t.b_.cycles_of(1.0 / t.commands_hz_));
}

avr_cycle_count_t TickTest::on_tick(avr_t*, avr_cycle_count_t when, void* param) {
  TickTest& t = *static_cast<TickTest*>(param);
  const uint64_t now = t.b_.abs(when);
  const bool up = now < t.rev_cycle_;
  if (up || now >= t.resume_cycle_) {
    t.e1_->pulse_at(now, up);
    t.e2_->pulse_at(now, up);
  }
  t.next_ += t.b_.freq() / t.hz_;
  if (t.next_ >= double(t.rev_cycle_) && t.next_ < double(t.resume_cycle_))
    t.next_ = double(t.resume_cycle_);
  if (t.next_ >= double(t.end_cycle_)) return 0;
  const uint64_t n = uint64_t(t.next_);
  return t.b_.rel(n > now ? n : now + 1);
}

}  // namespace sim
