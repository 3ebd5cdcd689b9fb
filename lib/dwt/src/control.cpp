// Torque laws (eq. 132, §4 feed-forward, computed torque) and the voltage law (133-136).
#include "dwt/control.h"

namespace dwt {

Mat2 gain_matrix(real rho, real alpha) { return rho * inertia(alpha); }

// Scaling both components by one factor keeps the direction: a saturated wheel-rate pair
// keeps the path curvature, a saturated torque pair its ratio.
bool saturate_in_place(Vec2& v, real limit) {
  if (!abs_above(v.a, limit) && !abs_above(v.b, limit)) return false;  // the common case
  const real a = abs_of(v.a), b = abs_of(v.b);
  const real m = a > b ? a : b;
  v = (limit / m) * v;
  return true;
}
Vec2 saturate(Vec2 v, real limit) {
  saturate_in_place(v, limit);
  return v;
}

// The three laws share tau = I(alpha) (a + rho_e) + c:
//   Paper           a = 0,              rho_e = rho e,  c = 0       (eqs. 126, 132)
//   Feedforward     a = H^-1 yd_dot,    rho_e = 0,      c = 0       (§4, C neglected)
//   ComputedTorque  a = H^-1 yd_dot,    rho_e = rho e,  c = C x     (e_dot = -rho e, full model)
// with e = x_d - x. For Paper, `gain` is K = rho I(alpha) itself (eq. 126): tau = K e.
// Out of line: a stage of the control step (DWT_OUTLINE); next to the float routines
// (DWT_NEAR_FLOAT).
DWT_NEAR_FLOAT DWT_OUTLINE bool torque_law(const Limits& lim, const GeometryRatios& k,
                                           ControllerMode mode, const InertiaForm& gain,
                                           real rho, SinCos sa, Vec2 thd, const Reference& ref,
                                           TorqueCommand& cmd) {
  cmd.xd = k.wheel_rates(ref.yd);
  saturate_in_place(cmd.xd, lim.wheel_rate);
  cmd.tau = cmd.thdd = {0, 0};
  if (static_cast<uint8_t>(mode) >= kControllerModeCount) return false;
  Vec2 acc = cmd.xd - thd;
  if (mode != ControllerMode::Paper) {
    const Vec2 a = k.wheel_rates(ref.yd_dot);
    acc = mode == ControllerMode::Feedforward ? a : a + rho * acc;
  }
  cmd.tau = gain.times(sa.s, acc);
  cmd.thdd = mode == ControllerMode::Paper ? rho * acc : acc;  // I^-1 (tau - C x)
  if (mode == ControllerMode::ComputedTorque) cmd.tau = cmd.tau + coriolis_torque(sa, thd);
  const real m = abs_of(cmd.tau.a) > abs_of(cmd.tau.b) ? abs_of(cmd.tau.a) : abs_of(cmd.tau.b);
  if (!saturate_in_place(cmd.tau, lim.wheel_torque)) return false;
  cmd.thdd = (lim.wheel_torque / m) * cmd.thdd;  // the acceleration the saturated torque gives
  return true;
}

TorqueCommand wheel_torque(const Limits& lim, const GeometryRatios& k, ControllerMode mode,
                           real rho, SinCos sa, Vec2 thd, const Reference& ref) {
  InertiaForm gain;
  gain.configure(gain_scale(mode, rho));
  TorqueCommand cmd;
  torque_law(lim, k, mode, gain, rho, sa, thd, ref, cmd);
  return cmd;
}

TorqueCommand wheel_torque(const Params& p, ControllerMode mode, real rho, SinCos sa,
                           Vec2 thd, const Reference& ref) {
  return wheel_torque(p.limits, GeometryRatios(p.geometry), mode, rho, sa, thd, ref);
}

TorqueCommand wheel_torque(const Params& p, ControllerMode mode, real rho, real alpha,
                           Vec2 thd, const Reference& ref) {
  return wheel_torque(p, mode, rho, sincos_of(alpha), thd, ref);
}

namespace {

// One motor of eqs. 133-136. Anti-windup by conditional integration: while the output is
// saturated in the direction the error pushes, the integral only grows up to the value
// that puts the output on the limit, and never beyond, so nothing is stored to burn off
// when the error reverses. While the current (or the wheel torque: hold) is saturated the
// integral holds as long as the error pushes the same way as the torque.
__attribute__((noinline)) real voltage_one(const VoltageCoeffs& m, bool hold, real tau_rotor,
                                           real tau_f, real phid_emf, real phid,
                                           real phid_desired, real& integral,
                                           real& v_tau, real& v_emf, real& v_f, real& current) {
  real cur = (nonzero(tau_f) ? tau_rotor + tau_f : tau_rotor) * m.per_k_tau;
  if (abs_above(cur, m.i_limit)) {
    cur = real(__builtin_copysign(m.i_limit, cur));
    hold = true;
  }
  current = cur;
  v_tau = m.resistance * cur;
  v_emf = m.k_emf * phid_emf;
  const real v_open = v_tau + v_emf;
  const real error = phid_desired - phid;
  real vf;
  if (hold && same_sign(error, tau_rotor)) {
    vf = m.k_i * integral;  // held
  } else {
    const real candidate = integral + error * m.dt;
    vf = m.k_i * candidate;
    const real v_try = v_open + vf;
    if (!abs_above(v_try, m.v_limit)) {  // the common case: within the limit, nothing to clamp
      integral = candidate;
      v_f = vf;
      return v_try;
    }
    if (same_sign(v_try, error)) {
      // Saturated the way the error pushes: grow at most to the value at the limit.
      const real at_limit = (real(__builtin_copysign(m.v_limit, v_try)) - v_open) * m.per_k_i;
      if (m.k_i > 0 && (error > 0 ? at_limit > integral : at_limit < integral))
        integral = at_limit;
      vf = m.k_i * integral;
    } else {
      integral = candidate;
    }
  }
  v_f = vf;
  return clamp_abs(v_open + vf, m.v_limit);
}

}  // namespace

// On the sign bit and the magnitude's bits (abs_below): no float compare calls on the AVR,
// and a NaN fails abs_below.
namespace {
bool within(const Friction& f, real c_max, real b_max) {
  return !__builtin_signbit(f.coulomb) && abs_below(f.coulomb, c_max) &&
         !__builtin_signbit(f.viscous) && abs_below(f.viscous, b_max);
}
// c sat(rate / ramp) + b rate; 0 without float work when f is zero (the default).
real drag(const Friction& f, real rate, real per_ramp) {
  if (!nonzero(f.coulomb) && !nonzero(f.viscous)) return 0;
  return f.coulomb * clamp_abs(rate * per_ramp, 1) + f.viscous * rate;
}
}  // namespace

bool joint_friction_ok(const Friction& f) {
  return within(f, kJointCoulombMax, kJointViscousMax);
}

Vec2 joint_compensation(const GeometryRatios& k, const Friction& f, real sin_alpha, Vec2 xd) {
  if (!nonzero(f.coulomb) && !nonzero(f.viscous)) return {0, 0};
  // J = (-r/l5 - q, r/l5 - q), q = r sin(alpha) / (2 l0): eq. 103's alphadot per wheel rate.
  const real q = k.half_r * k.inv_l0 * sin_alpha;
  const Vec2 jac = {-k.r_over_l5 - q, k.r_over_l5 - q};
  const real tau_joint = drag(f, dot(jac, xd), 1 / kJointRamp);
  return tau_joint * jac;
}

bool friction_ok(const Friction& f) { return within(f, kCoulombMax, kViscousMax); }

real friction_torque(const Friction& f, real phid_desired) {
  return drag(f, phid_desired, 1 / kFrictionRamp);
}

VoltageTerms VoltageLaw::step(const VoltageCoeffs& k, Vec2 tau_rotor, Vec2 tau_f, Vec2 phid_emf,
                              Vec2 phid, Vec2 phid_desired, bool hold_integral) {
  VoltageTerms o;
  o.v.a = voltage_one(k, hold_integral, tau_rotor.a, tau_f.a, phid_emf.a, phid.a,
                      phid_desired.a, integral_.a, o.v_tau.a, o.v_emf.a, o.v_f.a, o.current.a);
  o.v.b = voltage_one(k, hold_integral, tau_rotor.b, tau_f.b, phid_emf.b, phid.b,
                      phid_desired.b, integral_.b, o.v_tau.b, o.v_emf.b, o.v_f.b, o.current.b);
  return o;
}

VoltageTerms VoltageLaw::step(const VoltageCoeffs& k, Vec2 tau_rotor, Vec2 phid_emf, Vec2 phid,
                              Vec2 phid_desired, bool hold_integral) {
  return step(k, tau_rotor, {0, 0}, phid_emf, phid, phid_desired, hold_integral);
}

VoltageTerms VoltageLaw::step(const VoltageCoeffs& k, Vec2 tau_rotor, Vec2 phid,
                              Vec2 phid_desired, bool hold_integral) {
  return step(k, tau_rotor, phid, phid, phid_desired, hold_integral);
}

VoltageTerms VoltageLaw::step(const Params& p, Vec2 tau_rotor, Vec2 phid, Vec2 phid_desired,
                              real dt, real battery, bool hold_integral) {
  return step(voltage_coeffs(p, dt, battery), tau_rotor, phid, phid_desired, hold_integral);
}

VoltageTerms VoltageLaw::step(const Params& p, Vec2 tau_rotor, Vec2 phid, Vec2 phid_desired,
                              real dt, real battery) {
  return step(p, tau_rotor, phid, phid_desired, dt, battery, false);
}

VoltageTerms VoltageLaw::step(const Params& p, Vec2 tau_rotor, Vec2 phid, Vec2 phid_desired,
                              real dt) {
  return step(p, tau_rotor, phid, phid_desired, dt, p.motor.battery);
}

Vec2 duty_from_voltage(const Params& p, Vec2 v, real battery) {
  if (!(battery > 0)) return {0, 0};
  const real k = 1 / battery;
  return {clamp_abs(k * v.a, p.limits.pwm), clamp_abs(k * v.b, p.limits.pwm)};
}

}  // namespace dwt
