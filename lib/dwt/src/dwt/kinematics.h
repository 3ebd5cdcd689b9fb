// Kinematics of the planet-carrier (5) and the chassis (6), report §2.1.
// Wheel rates thd = [thd1, thd2] (rad/s) are the state x of §3.1.
#pragma once
#include "params.h"

namespace dwt {

// y = H x, eq. 114: (v5, w5) from the wheel rates, and its inverse.
Mat2 output_matrix(const Geometry& g);
Mat2 output_matrix_inverse(const Geometry& g);

// eq. 103: alpha_dot = (r/l5)(thd2 - thd1) - (r/(2 l0))(thd1 + thd2) sin(alpha)
real alpha_rate(const Geometry& g, real sin_alpha, Vec2 thd);

// eqs. 13-14: chassis speed along its axis and yaw rate.
Vec2 chassis_twist(const Geometry& g, real sin_alpha, real cos_alpha, Vec2 thd);

// Planet-carrier pose; the chassis pose follows from it (eq. 15).
struct Pose {
  real x5 = 0, y5 = 0, th5 = kHalfPi, alpha = 0;  // Fig. 22 initial pose
};
struct ChassisPose {
  real x6, y6, th6;
};
ChassisPose chassis_pose(const Geometry& g, const Pose& p);  // eq. 15, th6 = th5 - alpha

// Advances the pose by dt with the wheel rates held (eqs. 9, 103). The carrier moves on
// the arc of its held (v5, w5); alpha by a second-order Taylor step, so the 50 ms firmware
// step stays second-order accurate.
void integrate_pose(const Geometry& g, Pose& p, Vec2 thd, real dt);

// Planet-carrier pose only, from y = (v5, w5) held over dt (used for the reference path).
void integrate_carrier(Pose& p, Vec2 y, real dt);

// Ratios of the geometry that a control step needs, computed once (a float division
// costs about 500 cycles on the AVR, a multiply about 130).
struct GeometryRatios {
  real half_r = 0, r_over_l5 = 0;                  // H rows (eq. 114)
  real inv_r = 0, l5_over_2r = 0;                  // H^-1 = [[1/r, -l5/2r], [1/r, l5/2r]]
  real inv_l0 = 0;                                 // eq. 103 as alpha_dot = w5 - (v5/l0) sin a
  GeometryRatios() = default;
  constexpr explicit GeometryRatios(const Geometry& g)
      : half_r(g.r / 2), r_over_l5(g.r / g.l5), inv_r(1 / g.r), l5_over_2r(g.l5 / (2 * g.r)),
        inv_l0(1 / g.l0) {}
  Vec2 output(Vec2 thd) const { return {half_r * (thd.a + thd.b), r_over_l5 * (thd.b - thd.a)}; }
  Vec2 wheel_rates(Vec2 y) const {
    const real v = inv_r * y.a, w = l5_over_2r * y.b;
    return {v - w, v + w};
  }
};

// Chassis velocity control (beyond the report: its §5 proposes "a control block that inputs
// the desired velocity and angular velocity of the chassis and outputs a corresponding
// desired velocity and angular velocity of the planet-carrier"). In steady state
// v6 = v5 cos(alpha) and w6 = (v5 / l0) sin(alpha) (chassis_twist), so alpha has to settle
// at alpha_d = atan2(l0 w6, v6) with v5 = hypot(v6, l0 w6). Reversing (v6 < 0: the chassis
// leads) takes the same solution with both signs turned, v5 < 0, so that |alpha_d| < pi/2.
// v5 is held to v_max (alpha_d kept: the chassis then goes slower on the same curve);
// (0, 0) gives v5 = 0 and no alpha_d (alpha_d.s = alpha_d.c = 0).
struct ChassisSetpoint {
  real v5;         // [m/s]
  SinCos alpha_d;  // sin and cos of the alpha the chassis needs
};
ChassisSetpoint chassis_setpoint(real l0, Vec2 chassis, real v_max);
// The planet-carrier reference (v5, w5) for the current alpha: eq. 103 is
// alpha_dot = w5 - (v5 / l0) sin(alpha), so w5 = (v5 / l0) sin(alpha) + k sin(alpha_d - alpha)
// makes alpha_dot = k sin(alpha_d - alpha): alpha goes to alpha_d at the rate k [1/s]
// whatever the sign of v5 (reversing, alpha alone would jackknife).
Vec2 carrier_reference(const ChassisSetpoint& c, real inv_l0, SinCos sa, real k);

// The two integration steps with sin/cos of th5 (`heading`) and of alpha (`sa`) supplied
// by the caller and updated, so that the control loop pays for one sincos_fast per angle.
// The carrier chord is the exact arc's to O(h^8), h = w5 dt / 2. Both take y = (v5, w5):
// eq. 103 is alpha_dot = w5 - (v5 / l0) sin(alpha).
void advance_carrier(Pose& p, SinCos& heading, Vec2 y, real dt);
void advance_alpha(const GeometryRatios& k, Pose& p, SinCos& sa, Vec2 y, real dt);
// advance_carrier with half the travel of the step given: hs = v5 dt / 2, h = w5 dt / 2.
// fine = false: a cheaper chord (tan(h)/h to second order) for the reference pose.
void carrier_step(Pose& p, SinCos& heading, real hs, real h, bool fine);

// Motor (gearhead output) speeds from wheel rates at the current alpha, eqs. 41 and 72,
// and the inverse: a 2x2 solve, since each motor also sees alpha_dot (model-facts.md).
Mat2 motor_speed_matrix(const Params& p, real sin_alpha);  // w_m = M(alpha) thd
Vec2 motor_speeds(const Params& p, real sin_alpha, Vec2 thd);
Vec2 wheel_rates(const Params& p, real sin_alpha, Vec2 w_motor);

// The same map with the gear constants folded in once. M(s) = M0 + s m1 [1 1] (alpha_dot
// enters both motors through (thd1 + thd2) sin alpha), so adj M(s) and det M(s) are affine in
// s = sin(alpha) and a solve costs no division when the determinant is constant (1:1 DWT).
// `scale` multiplies the motor side: scale = gearhead maps wheel rates to rotor speeds.
//
// eqs. 41 and 72 with alpha_dot from eq. 103 substituted:
//   w_m1 = -thd1/N1 - alpha_dot/N911,  w_m2 = thd2/N2 - alpha_dot/N1012,
//   alpha_dot = -(p + q s) thd1 + (p - q s) thd2,  p = r/l5, q = r/(2 l0), s = sin(alpha),
// so M(s) = M0 + s [q/N911; q/N1012] [1 1], and det(M0 + s m1 [1 1]) = det M0 + s [1 1]
// adj(M0) m1 (a rank-one update). validate() refuses gears that make det M(s) vanish.
struct MotorMap {
  Mat2 m0 = {0, 0, 0, 0};
  Vec2 m1 = {0, 0};
  Mat2 n0 = {0, 0, 0, 0};  // adj M0 / det M0
  Vec2 n1 = {0, 0};        // (m1.b, -m1.a) / det M0: adj M(s) = adj M0 + s [1; -1] n1^T det M0
  real det0 = 0;           // det M0
  real det_ratio = 0;      // det M(s) = det M0 (1 + s det_ratio); 0 for the 1:1 DWT
  MotorMap() = default;
  constexpr MotorMap(const Params& p, real scale)
      : m0(m0_of(p.geometry.r / p.geometry.l5, scale / p.gears.n911, scale / p.gears.n1012,
                 scale / p.gears.n1(), scale / p.gears.n2())),
        m1{p.geometry.r / (2 * p.geometry.l0) * (scale / p.gears.n911),
           p.geometry.r / (2 * p.geometry.l0) * (scale / p.gears.n1012)},
        n0(scaled_adjugate(m0, 1 / det(m0))),
        n1{(1 / det(m0)) * m1.b, -(1 / det(m0)) * m1.a},
        det0(det(m0)),
        det_ratio((n0.m11 + n0.m21) * m1.a + (n0.m12 + n0.m22) * m1.b) {}
  // Motor-side torques whose virtual work is that of the wheel torques tau: M(s)^-T tau,
  // with M^-1 as wheel_rates has it (the inverse of wheel_torques_virtual_work).
  Vec2 torques_for(real sin_alpha, Vec2 tau) const {
    const real e = sin_alpha * (tau.a - tau.b);
    Vec2 t = {n0.m11 * tau.a + n0.m21 * tau.b + e * n1.a, n0.m12 * tau.a + n0.m22 * tau.b + e * n1.b};
    if (det_ratio != 0) t = (1 / (1 + sin_alpha * det_ratio)) * t;
    return t;
  }
  Mat2 matrix(real sin_alpha) const {  // M(s) itself
    return {m0.m11 + sin_alpha * m1.a, m0.m12 + sin_alpha * m1.a, m0.m21 + sin_alpha * m1.b,
            m0.m22 + sin_alpha * m1.b};
  }
  void configure(const Params& p, real scale) { *this = MotorMap(p, scale); }
  Vec2 motor_speeds(real sin_alpha, Vec2 thd) const;
  Vec2 wheel_rates(real sin_alpha, Vec2 w_motor) const;

 private:
  // pr = r/l5, a = scale/N911, b = scale/N1012, s1 = scale/N1, s2 = scale/N2.
  static constexpr Mat2 m0_of(real pr, real a, real b, real s1, real s2) {
    return {pr * a - s1, -pr * a, pr * b, s2 - pr * b};
  }
};

// Wheel torques to motor shaft torques, eqs. 91-92 (tau1 = -N1 tau'1, tau2 = N2 tau'2).
Vec2 motor_torques(const Gears& gears, Vec2 tau_wheel);
Vec2 wheel_torques(const Gears& gears, Vec2 tau_motor);
// The motor shaft torques' generalized forces on (theta1, theta2) by virtual work: each
// motor turns at w_m = M(alpha) thd (eqs. 41, 72), so its power tau_m . w_m is that of
// M(alpha)^T tau_m at the wheel rates. Eqs. 91-92 keep only M's gear ratios and leave out
// the alpha_dot column: with the 1:1 DWT at alpha = 0 the two agree driving straight, but
// in a turn in place 91-92 give the wheels 1 / (1 - 2 r/l5) = 1.67 times the power the
// motors put in. The loop follows 91-92 (the report's) unless Gears::virtual_work; the
// simulated robots can be driven by either (docs/design.md, "The report's torque map").
Vec2 wheel_torques_virtual_work(const Params& p, real sin_alpha, Vec2 tau_motor);

}  // namespace dwt
