// Parameter validation: refuse, never clamp (docs/design.md, "Conventions"). constexpr, so
// that the firmware checks its fixed Params with a static_assert and carries no code for it.
#pragma once
#include "kinematics.h"

namespace dwt {
namespace check {

// Written as x > 0 and x >= 0 so that NaN fails them.
constexpr bool pos(real x) { return x > 0; }
constexpr bool nonneg(real x) { return x >= 0; }

constexpr bool geometry(const Geometry& g) { return pos(g.r) && pos(g.l5) && pos(g.l0); }
constexpr bool gears(const Gears& n) {
  return pos(n.n17) && pos(n.n79) && pos(n.n911) && pos(n.n28) && pos(n.n810) &&
         pos(n.n1012) && pos(n.gearhead);
}
// The motor-speed map (eqs. 41, 72) must stay invertible for every alpha: det M(s) =
// det M0 (1 + s det_ratio), so |det_ratio| < 1 with some margin.
constexpr bool invertible(const MotorMap& m) {
  return abs_of(m.det0) > real(1e-3) && abs_of(m.det_ratio) < real(0.999);
}
// Limits are magnitudes: pwm in (0, 1].
constexpr bool limits(const Limits& l) {
  return pos(l.wheel_rate) && pos(l.wheel_torque) && pos(l.current) && pos(l.voltage) &&
         pos(l.pwm) && l.pwm <= 1;
}
// resistance, k_tau, k_emf > 0; rotor_inertia, viscous, coulomb, k_i >= 0; battery > 0.
constexpr bool motor(const Motor& m) {
  return pos(m.resistance) && pos(m.k_tau) && pos(m.k_emf) && nonneg(m.rotor_inertia) &&
         nonneg(m.viscous) && nonneg(m.coulomb) && nonneg(m.k_i) && pos(m.battery);
}
constexpr bool encoder(const Encoder& e) {
  return e.counts_per_turn != 0 &&
         (e.ls7184_mode == 1 || e.ls7184_mode == 2 || e.ls7184_mode == 4);
}

}  // namespace check

// Checks every field; returns the first problem found. NaN counts as bad.
constexpr Status validate(const Params& p) {
  return !check::geometry(p.geometry)                                   ? Status::BadGeometry
         : !check::gears(p.gears) || !check::invertible(MotorMap(p, 1)) ? Status::BadGear
         : !check::limits(p.limits)                                     ? Status::BadLimit
         : !check::motor(p.motor)                                       ? Status::BadMotor
         : !check::encoder(p.encoder)                                   ? Status::BadEncoder
                                                                        : Status::Ok;
}

}  // namespace dwt
