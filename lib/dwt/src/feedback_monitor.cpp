// Per-motor feedback signatures (see feedback_monitor.h for the physics).
#include "dwt/feedback_monitor.h"

namespace dwt {

void FeedbackMonitor::set_period(real period_s) {
  silent_steps_ = steps_of(kSilentTime, period_s);
  reversed_steps_ = steps_of(kReversedTime, period_s);
  stalled_steps_ = steps_of(kStalledTime, period_s);
  reset();
}

void FeedbackMonitor::reset() {
  m1_ = m2_ = Watch();
  stall1_ = stall2_ = 0;
  tripped_ = 0;
}

uint8_t FeedbackMonitor::watch(Watch& w, real volts, real speed, uint8_t silent_bit,
                               uint8_t reversed_bit) {
  uint8_t trip = 0;
  const bool slow = abs_below(speed, w_min_);  // false for NaN: a NaN speed is not "still"
  // Steps driven hard while still; a lower voltage holds the count (the loop's voltage
  // may dip while the tracking error moves about), only motion clears it.
  if (!slow) {
    w.silent = 0;
  } else if (!abs_below(volts, v_silent_) && ++w.silent >= silent_steps_) {
    trip |= silent_bit;
  }
  // Opposite sign bits, both beyond their thresholds (so neither is 0).
  if (__builtin_signbit(volts) != __builtin_signbit(speed) &&
      !abs_below(volts, v_reversed_) && !slow) {
    if (w.reversed == 0 || abs_below(speed, w.reversed_from)) {  // begins, or it slowed
      w.reversed = 1;
      w.reversed_from = abs_of(speed);
    } else if (++w.reversed >= reversed_steps_) {
      trip |= reversed_bit;
    }
  } else {
    w.reversed = 0;
  }
  return trip;
}

// Like silent, per wheel: a torque below tau_min pauses the count, only a turning wheel
// clears it (a NaN rate is not "still").
bool FeedbackMonitor::stalled(uint16_t& steps, real tau, real rate, real tau_min) const {
  if (!abs_below(rate, kStalledRate)) {
    steps = 0;
    return false;
  }
  return !abs_below(tau, tau_min) && ++steps >= stalled_steps_;
}

uint8_t FeedbackMonitor::update(const LoopOutput& o, real wheel_torque_limit) {
  tripped_ |= watch(m1_, o.volts.v.a, o.phid.a, kTripSilent1, kTripReversed1);
  tripped_ |= watch(m2_, o.volts.v.b, o.phid.b, kTripSilent2, kTripReversed2);
  const real tau_min = kStalledTorque * wheel_torque_limit;
  if (stalled(stall1_, o.cmd.tau.a, o.thd.a, tau_min)) tripped_ |= kTripStalled1;
  if (stalled(stall2_, o.cmd.tau.b, o.thd.b, tau_min)) tripped_ |= kTripStalled2;
  return tripped_;
}

}  // namespace dwt
