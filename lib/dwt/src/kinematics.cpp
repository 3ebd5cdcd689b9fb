// Kinematics of the planet-carrier and the chassis, report §2.1 and eq. 103.
#include "dwt/kinematics.h"

namespace dwt {

Mat2 output_matrix(const Geometry& g) {
  const real half_r = g.r / 2, r_l5 = g.r / g.l5;
  return {half_r, half_r, -r_l5, r_l5};
}

// Closed form of H^-1: thd1 = v/r - (l5/2r) w, thd2 = v/r + (l5/2r) w.
Mat2 output_matrix_inverse(const Geometry& g) {
  const real inv_r = 1 / g.r, k = g.l5 / (2 * g.r);
  return {inv_r, -k, inv_r, k};
}

real alpha_rate(const Geometry& g, real sin_alpha, Vec2 thd) {
  return (g.r / g.l5) * (thd.b - thd.a) - (g.r / (2 * g.l0)) * (thd.a + thd.b) * sin_alpha;
}

Vec2 chassis_twist(const Geometry& g, real sin_alpha, real cos_alpha, Vec2 thd) {
  const real sum = thd.a + thd.b;
  return {(g.r / 2) * cos_alpha * sum, (g.r / (2 * g.l0)) * sin_alpha * sum};
}

ChassisPose chassis_pose(const Geometry& g, const Pose& p) {
  const real th6 = p.th5 - p.alpha;
  return {p.x5 - g.l0 * real(cos(th6)), p.y5 - g.l0 * real(sin(th6)), th6};
}

ChassisSetpoint chassis_setpoint(real l0, Vec2 chassis, real v_max) {
  const real q = l0 * chassis.b;  // l0 w6 = v5 sin(alpha_d)
  const real h = real(sqrt(chassis.a * chassis.a + q * q));
  if (!(h > 0)) return {0, {0, 0}};
  const real sign = __builtin_signbit(chassis.a) ? real(-1) : real(1);
  const real per_h = sign / h;
  return {sign * min_of(h, v_max), {q * per_h, chassis.a * per_h}};
}

Vec2 carrier_reference(const ChassisSetpoint& c, real inv_l0, SinCos sa, real k) {
  const real turn = c.v5 * inv_l0 * sa.s;                      // the chassis' own w6
  const real pull = c.alpha_d.s * sa.c - c.alpha_d.c * sa.s;  // sin(alpha_d - alpha)
  return {c.v5, turn + k * pull};
}

// With (v5, w5) held the carrier runs on an arc; its chord points along the mid-step
// heading and has length v dt sin(h)/h, h = w dt / 2. Since (old + new heading) =
// 2 cos(h) mid, the chord is (v dt / 2) (tan h / h) (old + new): only the new heading's
// sin/cos are needed, and the old ones are the caller's from the previous step.
// advance_carrier with half the step's travel given (hs = v5 dt / 2, h = w5 dt / 2): the
// control loop folds dt / 2 into its output map once. fine = false (the reference pose,
// whose turn rate stays low): tan(h)/h ~ 1 + h^2/3 at every h, relative chord error
// 2 h^4 / 15 (3e-7 at 2 rad/s and 50 ms).
// Next to the float routines (DWT_NEAR_FLOAT).
DWT_NEAR_FLOAT void carrier_step(Pose& p, SinCos& heading, real hs, real h, bool fine) {
  const real th_new = p.th5 + (h + h);
  const SinCos next = sincos_fast(th_new);
  const real z = h * h;
  if (!fine || abs_below(h, real(0.25))) {  // Taylor series of tan(h)/h, error < 4e-7 here
    const real k = hs * (1 + z * (fine ? real(1.0 / 3) + z * (real(2.0 / 15) + z * real(17.0 / 315))
                                       : real(1.0 / 3)));
    p.x5 += k * (heading.c + next.c);
    p.y5 += k * (heading.s + next.s);
  } else {  // fast turns (> 10 rad/s at 50 ms): the chord along the mid heading directly
    const SinCos mid = sincos_fast(p.th5 + h);
    const real chord = (hs + hs) * sincos_fast(h).s / h;
    p.x5 += chord * mid.c;
    p.y5 += chord * mid.s;
  }
  p.th5 = th_new;
  heading = next;
}

void advance_carrier(Pose& p, SinCos& heading, Vec2 y, real dt) {
  const real half_dt = real(0.5) * dt;
  carrier_step(p, heading, y.a * half_dt, y.b * half_dt, true);
}

// eq. 103 is alpha_dot = f(alpha) = w5 - q sin(alpha), q = v5/l0, with the wheel rates
// held; alpha(t + dt) = alpha + f dt (1 + f' dt / 2) + O(dt^3), f' = -q cos(alpha).
void advance_alpha(const GeometryRatios& k, Pose& p, SinCos& sa, Vec2 y, real dt) {
  const real q_s = k.inv_l0 * y.a;
  const real f = y.b - q_s * sa.s;
  p.alpha += f * dt * (1 - real(0.5) * dt * q_s * sa.c);
  sa = sincos_fast(p.alpha);
}

void integrate_carrier(Pose& p, Vec2 y, real dt) {
  SinCos heading = sincos_of(p.th5);
  advance_carrier(p, heading, y, dt);
}

void integrate_pose(const Geometry& g, Pose& p, Vec2 thd, real dt) {
  const GeometryRatios k(g);
  SinCos sa = sincos_of(p.alpha);
  const Vec2 y = k.output(thd);
  advance_alpha(k, p, sa, y, dt);
  integrate_carrier(p, y, dt);
}

Mat2 motor_speed_matrix(const Params& p, real sin_alpha) {
  return MotorMap(p, 1).matrix(sin_alpha);
}

// Next to the float routines (DWT_NEAR_FLOAT).
DWT_NEAR_FLOAT DWT_OUTLINE Vec2 MotorMap::motor_speeds(real sin_alpha, Vec2 thd) const {
  const real e = sin_alpha * (thd.a + thd.b);
  return {m0.m11 * thd.a + m0.m12 * thd.b + e * m1.a, m0.m21 * thd.a + m0.m22 * thd.b + e * m1.b};
}

// A 2x2 solve at the current alpha (eqs. 42, 73 are implicit in thd through alpha_dot).
Vec2 MotorMap::wheel_rates(real sin_alpha, Vec2 w) const {
  const real e = sin_alpha * (n1.a * w.a + n1.b * w.b);
  Vec2 thd = {n0.m11 * w.a + n0.m12 * w.b + e, n0.m21 * w.a + n0.m22 * w.b - e};
  if (det_ratio != 0) thd = (1 / (1 + sin_alpha * det_ratio)) * thd;
  return thd;
}

Vec2 motor_speeds(const Params& p, real sin_alpha, Vec2 thd) {
  return MotorMap(p, 1).motor_speeds(sin_alpha, thd);
}

// det M is affine in sin(alpha) (the q^2 s^2 terms cancel); with the 1:1 DWT it is the
// constant 2 r/l5 - 1 = -0.6. validate() refuses gears for which it could vanish.
Vec2 wheel_rates(const Params& p, real sin_alpha, Vec2 w_motor) {
  return MotorMap(p, 1).wheel_rates(sin_alpha, w_motor);
}

Vec2 motor_torques(const Gears& gears, Vec2 tau_wheel) {
  return {-tau_wheel.a / gears.n1(), tau_wheel.b / gears.n2()};
}

Vec2 wheel_torques(const Gears& gears, Vec2 tau_motor) {
  return {-gears.n1() * tau_motor.a, gears.n2() * tau_motor.b};
}

Vec2 wheel_torques_virtual_work(const Params& p, real sin_alpha, Vec2 tau_motor) {
  const Mat2 m = motor_speed_matrix(p, sin_alpha);
  return {m.m11 * tau_motor.a + m.m21 * tau_motor.b, m.m12 * tau_motor.a + m.m22 * tau_motor.b};
}

}  // namespace dwt
