// Control, report §3.4-3.5 and §4: K = rho I(alpha), u = K (H^-1 y_d - x), the open-loop
// feed-forward of §4, a computed-torque law beyond the report, and the voltage law
// V = V_tau + V_emf + V_f (eqs. 133-136) with anti-windup.
#pragma once
#include "dynamics.h"
#include "kinematics.h"
#include "trajectory.h"

namespace dwt {

enum class ControllerMode : uint8_t {
  Paper = 0,           // tau = rho I(alpha) (H^-1 y_d - x)                  eq. 132
  Feedforward = 1,     // tau = I(alpha) H^-1 yd_dot, no feedback            §4 open loop
  ComputedTorque = 2,  // tau = I (H^-1 yd_dot + rho e) + C(alpha, x) x      beyond the report
};
const uint8_t kControllerModeCount = 3;

// K = rho I(alpha), eq. 126.
Mat2 gain_matrix(real rho, real alpha);

// Scales v so that no component exceeds `limit` in magnitude, keeping its direction
// (a saturated wheel-rate pair keeps the path curvature; a torque pair its ratio).
Vec2 saturate(Vec2 v, real limit);

struct TorqueCommand {
  Vec2 xd;   // desired wheel rates H^-1 y_d after the wheel-rate saturation [rad/s]
  Vec2 tau;  // wheel torques after the torque saturation [N m]
  Vec2 thdd; // wheel accelerations the law commands, scaled like tau when it saturates
};

// One evaluation of the torque law. thd: measured wheel rates; alpha: current angle.
TorqueCommand wheel_torque(const Params& p, ControllerMode mode, real rho, real alpha,
                           Vec2 thd, const Reference& ref);
// The same with sin/cos(alpha) given (no trig calls). An unknown mode gives zero torque.
TorqueCommand wheel_torque(const Params& p, ControllerMode mode, real rho, SinCos sa,
                           Vec2 thd, const Reference& ref);
// The core, with H^-1 precomputed (GeometryRatios) for the control step.
TorqueCommand wheel_torque(const Limits& lim, const GeometryRatios& k, ControllerMode mode,
                           real rho, SinCos sa, Vec2 thd, const Reference& ref);
// What the control loop runs, and the three above with it: `gain` is rho I(alpha) for Paper
// (rho folded in once per run) and I(alpha) for the others (configure it with gain_scale).
// Returns true when the wheel torques were saturated (the voltage law then holds V_f).
bool torque_law(const Limits& lim, const GeometryRatios& k, ControllerMode mode,
                const InertiaForm& gain, real rho, SinCos sa, Vec2 thd, const Reference& ref,
                TorqueCommand& cmd);
inline real gain_scale(ControllerMode mode, real rho) {
  return mode == ControllerMode::Paper ? rho : real(1);
}
// saturate() in place; true when it scaled.
bool saturate_in_place(Vec2& v, real limit);

// eqs. 133-136 for the two motors, in SI units: V_tau = R tau_rotor / K_tau,
// V_emf = K_emf phid, V_f = K_i sum(phid_err dt). Anti-windup: while the output is
// saturated in the direction the error pushes, the integral grows at most to the value that
// puts the output on the limit, then holds; it never stores an excess to burn off. While
// the current (or, with hold_integral, the wheel torque) is saturated, the error cannot be
// acted on either: the integral then holds if the error pushes the same way (no wind-up on
// a step input), and still unwinds if it pushes back.
struct VoltageTerms {
  Vec2 v_tau, v_emf, v_f, v;  // [V]; v is saturated to limits.voltage and pwm * battery
  Vec2 current;               // desired current [A], saturated to limits.current
};
// The constants of one VoltageLaw step: the motor's, the limits (v_limit = min(limits.voltage,
// pwm x battery)) and dt. The control loop computes them once per configuration and battery
// voltage, so that its step neither divides nor compares them again.
struct VoltageCoeffs {
  real resistance, k_emf, k_i, per_k_tau, per_k_i, v_limit, i_limit, dt;
};
// Rotor friction that the voltage law compensates (beyond the report; its §5 asks for
// friction "based on an estimator", and `dwt fit` estimates c and b from logs): each motor
// is asked for tau_f = c sat(phid_d / kFrictionRamp) + b phid_d on top of the law's rotor
// torque, at the rotor speed phid_d that the desired wheel rates need. The desired speed,
// not the measured one: a robot at rest is not pushed, and a sign taken from a measured
// speed near zero would chatter. sat() instead of sign() ramps the Coulomb term in over
// +-kFrictionRamp, where a reference crosses zero speed. Zero (the default) adds nothing.
struct Friction {
  real coulomb;  // c [N m] at the rotor
  real viscous;  // b [N m s/rad] at the rotor
};
const real kFrictionRamp = real(5.0);  // [rad/s] of rotor speed: 0.26 rad/s at a wheel
// Accepted ranges, upper bounds excluded. c: below 5 mN m, 83 % of the rotor torque the
// wheel limit allows (0.1165 N m / 19.2 = 6.06 mN m); more would leave the law almost
// nothing. b: below 1e-5 N m s/rad, whose drag at the rotor's top speed (25 rad/s x 19.2 =
// 480 rad/s) is 4.8 mN m.
const real kCoulombMax = real(0.005);
const real kViscousMax = real(1e-5);
// 0 <= c < kCoulombMax and 0 <= b < kViscousMax (a negative zero's sign bit refused too);
// false for a NaN.
bool friction_ok(const Friction& f);
// tau_f of one motor [N m].
real friction_torque(const Friction& f, real phid_desired);

// Friction at the joint between the planet-carrier and the chassis (report §5 names it
// first), compensated as wheel torques: the joint torque tau_J = -(b alphadot + c sgn) acts
// on the wheels as tau_J J(alpha) (dynamics.h, joint_friction_torques), so the law is given
// (c sat(alphadot_d / kJointRamp) + b alphadot_d) J(alpha) on top, alphadot_d = J(alpha) xd
// at the desired wheel rates xd (eq. 103). Desired, not measured, as for the motors: alpha's
// estimate moves only as the wheels do, and its rate from one period's counts steps by
// ~4e-3 rad/s at 50 ms. The same Friction holds c [N m] and b [N m s/rad] at the joint.
const real kJointRamp = real(0.05);  // [rad/s] of alphadot: sat() over 5x the rate's step
// Accepted ranges, upper bounds excluded: |J| <= r/l5 + r/(2 l0) = 0.316, so c_J = 0.1 N m
// costs at most 0.032 N m of wheel torque, 27 % of the limit; b_J = 0.1 N m s/rad as much
// at alphadot = 1 rad/s.
const real kJointCoulombMax = real(0.1);
const real kJointViscousMax = real(0.1);
bool joint_friction_ok(const Friction& f);
// The wheel torques [N m] that compensate f at sin(alpha) for desired wheel rates xd.
Vec2 joint_compensation(const GeometryRatios& k, const Friction& f, real sin_alpha, Vec2 xd);

// min(limits.voltage, pwm x battery); 0 for a battery <= 0 (or NaN).
constexpr real by_battery(const Limits& l, real battery) {
  return battery > 0 ? l.pwm * battery : real(0);
}
constexpr real v_limit_of(const Limits& l, real battery) {
  return min_of(by_battery(l, battery), l.voltage);
}
constexpr VoltageCoeffs voltage_coeffs(const Params& p, real dt, real battery) {
  return {p.motor.resistance,
          p.motor.k_emf,
          p.motor.k_i,
          1 / p.motor.k_tau,  // validate() refuses K_tau <= 0
          p.motor.k_i > 0 ? 1 / p.motor.k_i : 0,
          v_limit_of(p.limits, battery),
          p.limits.current,
          dt};
}

class VoltageLaw {
 public:
  void reset() { integral_ = {0, 0}; }
  // tau_rotor: rotor torques [N m]; phid: measured rotor speeds [rad/s];
  // phid_desired: rotor speeds for the desired wheel rates [rad/s]; dt [s].
  VoltageTerms step(const Params& p, Vec2 tau_rotor, Vec2 phid, Vec2 phid_desired, real dt);
  // The same with the measured battery voltage instead of p.motor.battery.
  VoltageTerms step(const Params& p, Vec2 tau_rotor, Vec2 phid, Vec2 phid_desired, real dt,
                    real battery);
  // The same; hold_integral: the wheel torques were saturated by the torque law.
  VoltageTerms step(const Params& p, Vec2 tau_rotor, Vec2 phid, Vec2 phid_desired, real dt,
                    real battery, bool hold_integral);
  // The same with the constants given (what the control loop runs).
  VoltageTerms step(const VoltageCoeffs& k, Vec2 tau_rotor, Vec2 phid, Vec2 phid_desired,
                    bool hold_integral);
  // The same with V_emf (eq. 134) taken at phid_emf; V_f's error stays phid_desired - phid.
  VoltageTerms step(const VoltageCoeffs& k, Vec2 tau_rotor, Vec2 phid_emf, Vec2 phid,
                    Vec2 phid_desired, bool hold_integral);
  // The same with friction torques tau_f [N m] (friction_torque) added to tau_rotor in the
  // current and V_tau (the anti-windup still follows tau_rotor's direction).
  VoltageTerms step(const VoltageCoeffs& k, Vec2 tau_rotor, Vec2 tau_f, Vec2 phid_emf,
                    Vec2 phid, Vec2 phid_desired, bool hold_integral);
  Vec2 integral() const { return integral_; }

 private:
  Vec2 integral_ = {0, 0};  // sum(phid_err dt) [rad]
};

// Duty fraction in [-pwm, pwm] for a voltage, from the battery voltage.
Vec2 duty_from_voltage(const Params& p, Vec2 v, real battery);

}  // namespace dwt
