#include "backlash.h"

#include <algorithm>
#include <cmath>

namespace sim {

// Sub-steps of a plant step while a rotor is free. The fastest crossing is from rest at
// the full 21 V: torque K V / R = 0.025 N m, 2.8e5 rad/s^2 on 0.88 g cm^2, so one degree
// of play (0.34 rad at the rotor) takes sqrt(2 x 0.34 / 2.8e5) = 1.6 ms, 16 plant steps;
// 0.1 degree 0.5 ms, 5 steps. 20 sub-steps (5 us) resolve the flight and its impact
// instant in either case; the rotor's own time constant (3.9 ms) is far longer.
static constexpr int kSubsteps = 20;

bool Backlash::transmits(double rotor_torque, double load) {
  if (!enabled()) return true;
  if (face_ != 0 && rotor_torque * face_ < 0) {  // pulls away from the face it was on
    face_ = 0;
    speed_ = load;  // leaves at the speed it had in contact
  }
  return face_ != 0;
}

double Backlash::advance(const Motor& m, double volts, bool connected, double load0,
                         double load1, double dt) {
  if (face_ != 0) return 0.5 * dt * (load0 + load1);  // rigid: the trapezoid, as before
  const double h = dt / kSubsteps;
  double dphi = 0;
  for (int i = 0; i < kSubsteps; i++) {
    const double la = load0 + (load1 - load0) * i / kSubsteps;
    const double lb = load0 + (load1 - load0) * (i + 1) / kSubsteps;
    if (face_ != 0) {  // met a face earlier in this step: rigid for the rest of it
      dphi += 0.5 * h * (la + lb);
      continue;
    }
    const double w0 = speed_;
    speed_ += h * m.evaluate(volts, connected, w0).rotor_torque / j_;
    const double step = 0.5 * h * (w0 + speed_);          // the rotor's turn [rad]
    const double dg = (step - 0.5 * h * (la + lb)) / g_ratio_;
    const double next = g_ + dg;
    if (next > half_ || next < -half_) {
      // Reaches a face inside this sub-step: free up to the crossing (linear in the
      // sub-step), then the inelastic impact, then rigid with the load.
      const int face = next > half_ ? 1 : -1;
      const double f = (face * half_ - g_) / dg;
      const double at = la + (lb - la) * f;
      dphi += f * step + 0.5 * (1 - f) * h * (at + lb);
      free_s_ += f * h;
      g_ = face * half_;
      face_ = face;
      impacts_++;
      continue;
    }
    g_ = next;
    dphi += step;
    free_s_ += h;
  }
  gap_max_ = std::max(gap_max_, std::fabs(g_));
  return dphi;
}

}  // namespace sim
