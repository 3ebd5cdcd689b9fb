// Dynamics of the DWT robot: eqs. 105, 108, 109 exactly as printed in the report.
#include "dwt/dynamics.h"

#include "dwt/kinematics.h"

#if defined(__AVR__)
#include <avr/pgmspace.h>
#include <string.h>
namespace {
// A float constant from flash (a plain const array would also take RAM on the AVR).
float read_real(const float* p) {
  const uint32_t w = pgm_read_dword(p);
  float f;
  memcpy(&f, &w, 4);
  return f;
}
}  // namespace
#else
#define PROGMEM
namespace {
double read_real(const double* p) { return *p; }
}  // namespace
#endif

namespace dwt {
namespace {

// eq. 108 coefficients [kg m^2]: I = a + k cos 2alpha + b sin alpha.
const real kI11 = real(0.751213e-3), kI12 = real(0.576631e-3), kI22 = real(0.751894e-3);
const real kIcos2 = real(0.170970e-3);
const real kI11sin = real(-0.021247e-3), kI22sin = real(0.021246e-3);

// eq. 109 coefficients [kg m^2/s], shared by C11 and C22 with the roles of the wheels
// swapped: C11 = (A sin2a + B cos a - E cos3a) thd1 + (D cos a - E cos3a - F sin2a) thd2,
//          C22 = (F sin2a + D cos a - E cos3a) thd1 + (B cos a - E cos3a - A sin2a) thd2.
// A = 3.48117e-5, B = 1.20648e-5, D = 0.78154e-5, E = 0.99401e-5, F = 3.35764e-5.

// C11 and C22 of eq. 109 (each row of C is [Cii, Cii]), factored: with cos 3a =
// c (4 c^2 - 3) and sin 2a = 2 s c,
//   P = B cos a - E cos 3a = c (B + 3E - 4E c^2),  Q = D cos a - E cos 3a = c (D + 3E - 4E c^2),
//   C11 = (A sin2a + P) thd1 + (Q - F sin2a) thd2,  C22 = (F sin2a + Q) thd1 + (P - A sin2a) thd2
// (11 multiplies instead of 17).
Vec2 coriolis_rows(SinCos sa, Vec2 thd) {
  const real g = real(4 * 0.99401e-5) * (sa.c * sa.c);
  const real pp = sa.c * (real(1.20648e-5 + 3 * 0.99401e-5) - g);
  const real qq = sa.c * (real(0.78154e-5 + 3 * 0.99401e-5) - g);
  const real sc = sa.s * sa.c;
  const real as = real(2 * 3.48117e-5) * sc, fs = real(2 * 3.35764e-5) * sc;
  return {(as + pp) * thd.a + (qq - fs) * thd.b, (fs + qq) * thd.a + (pp - as) * thd.b};
}

}  // namespace

Mat2 inertia(SinCos sa) {
  const real k = kIcos2 * (1 - 2 * sa.s * sa.s);  // cos 2a = 1 - 2 sin^2 a
  const real i12 = kI12 + k;
  return {kI11 + k + kI11sin * sa.s, i12, i12, kI22 + k + kI22sin * sa.s};
}
Mat2 inertia(real alpha) { return inertia(sincos_of(alpha)); }

// Out of line and as a loop over the unscaled coefficients: the control loop sets it from
// two places (a run's start and a manual mode change), and six float constants inline cost
// more flash than the loop.
__attribute__((noinline)) void InertiaForm::configure(real scale) {
  static const real kUnscaled[6] PROGMEM = {kI12 + kIcos2, 2 * kIcos2, kI11 - kI12,
                                            kI22 - kI12,   kI11sin,    kI22sin};
  static_assert(sizeof(InertiaForm) == sizeof(kUnscaled), "InertiaForm is six reals");
  real* out = &a12;
  for (uint8_t i = 0; i < 6; ++i) out[i] = scale * read_real(&kUnscaled[i]);
}

Mat2 coriolis(SinCos sa, Vec2 thd) {
  const Vec2 c = coriolis_rows(sa, thd);
  return {c.a, c.a, c.b, c.b};
}
Mat2 coriolis(real alpha, Vec2 thd) { return coriolis(sincos_of(alpha), thd); }

Vec2 coriolis_torque(SinCos sa, Vec2 thd) { return (thd.a + thd.b) * coriolis_rows(sa, thd); }

Mat2 inertia_derivative(real alpha) {
  const real s = real(sin(alpha)), c = real(cos(alpha));
  const real k = -2 * kIcos2 * 2 * s * c;  // d/da (k cos 2a) = -2 k sin 2a
  return {k + kI11sin * c, k, k, k + kI22sin * c};
}

Vec2 forward_dynamics(Dynamics d, SinCos sa, Vec2 thd, Vec2 tau) {
  const Vec2 rhs = d == Dynamics::Full ? tau - coriolis_torque(sa, thd) : tau;
  return inverse(inertia(sa)) * rhs;
}
Vec2 forward_dynamics(Dynamics d, real alpha, Vec2 thd, Vec2 tau) {
  return forward_dynamics(d, sincos_of(alpha), thd, tau);
}

namespace {

// thdd with wheel `blocked` (1 or 2) held: the free wheel's own row of I thdd + C thd = tau
// (plant_step in dynamics.h).
Vec2 blocked_dynamics(Dynamics d, SinCos sa, Vec2 thd, Vec2 tau, uint8_t blocked) {
  const Vec2 rhs = d == Dynamics::Full ? tau - coriolis_torque(sa, thd) : tau;
  const Mat2 m = inertia(sa);
  return blocked == 1 ? Vec2{0, rhs.b / m.m22} : Vec2{rhs.a / m.m11, 0};
}

// Time derivative of the whole plant state (wheel angles, rates and the pose, eq. 9, 103);
// the friction's torques scaled like tau (plant_step).
PlantState derivative(const Geometry& g, Dynamics d, const PlantState& s, Vec2 tau_in,
                      uint8_t blocked, const PlantFriction& f, real friction_scale) {
  const Vec2 thd = {s.thd1, s.thd2};
  const SinCos sa = sincos_of(s.alpha);
  const Vec2 tau = tau_in + friction_scale * plant_friction_torques(g, f, sa, thd);
  const Vec2 thdd = blocked == 1 || blocked == 2 ? blocked_dynamics(d, sa, thd, tau, blocked)
                                                 : forward_dynamics(d, sa, thd, tau);
  const real v5 = (g.r / 2) * (thd.a + thd.b);
  PlantState k;
  k.th1 = thd.a;
  k.th2 = thd.b;
  k.thd1 = thdd.a;
  k.thd2 = thdd.b;
  k.x5 = v5 * real(cos(s.th5));
  k.y5 = v5 * real(sin(s.th5));
  k.th5 = (g.r / g.l5) * (thd.b - thd.a);
  k.alpha = alpha_rate(g, sa.s, thd);
  return k;
}

// -(b w + c tanh(w / eps)): a friction torque against the rate w, smoothed over eps.
real resisting(real b, real c, real eps, real w) { return -(b * w + c * real(tanh(w / eps))); }
bool present(const AxleFriction& f) { return f.viscous != 0 || f.coulomb != 0; }

// s + h k, component-wise.
PlantState axpy(const PlantState& s, real h, const PlantState& k) {
  PlantState r;
  r.th1 = s.th1 + h * k.th1;
  r.th2 = s.th2 + h * k.th2;
  r.thd1 = s.thd1 + h * k.thd1;
  r.thd2 = s.thd2 + h * k.thd2;
  r.x5 = s.x5 + h * k.x5;
  r.y5 = s.y5 + h * k.y5;
  r.th5 = s.th5 + h * k.th5;
  r.alpha = s.alpha + h * k.alpha;
  return r;
}

}  // namespace

Vec2 joint_friction_torques(const Geometry& g, const JointFriction& j, real sin_alpha, Vec2 thd) {
  if (j.viscous == 0 && j.coulomb == 0) return {0, 0};
  // alpha_dot is linear in thd (eq. 103): J's columns are the rates of unit wheel rates.
  const Vec2 jac = {alpha_rate(g, sin_alpha, {1, 0}), alpha_rate(g, sin_alpha, {0, 1})};
  const real rate = dot(jac, thd);
  return resisting(j.viscous, j.coulomb, kJointSmoothing, rate) * jac;
}

Vec2 rear_wheel_gains(const Geometry& g, const PlantFriction& f, SinCos sa) {
  const real k = g.r / (2 * f.rear_radius), turn = (f.rear_track / (2 * g.l0)) * sa.s;
  return {k * (sa.c - turn), k * (sa.c + turn)};
}

Vec2 front_axle_friction_torques(const AxleFriction& f, Vec2 thd) {
  return {resisting(f.viscous, f.coulomb, kAxleSmoothing, thd.a),
          resisting(f.viscous, f.coulomb, kAxleSmoothing, thd.b)};
}

Vec2 rear_axle_friction_torques(const Geometry& g, const PlantFriction& f, SinCos sa, Vec2 thd) {
  // J_k = j_k [1, 1], so sum_k J_k^T tau_k = (j_1 tau_1 + j_2 tau_2) [1, 1].
  const Vec2 j = rear_wheel_gains(g, f, sa);
  const real sum = thd.a + thd.b;
  const real q = j.a * resisting(f.rear.viscous, f.rear.coulomb, kAxleSmoothing, j.a * sum) +
                 j.b * resisting(f.rear.viscous, f.rear.coulomb, kAxleSmoothing, j.b * sum);
  return {q, q};
}

Vec2 plant_friction_torques(const Geometry& g, const PlantFriction& f, SinCos sa, Vec2 thd) {
  Vec2 q = joint_friction_torques(g, f.joint, sa.s, thd);
  // Skipped when absent: the frictionless plant stays bit for bit what it was.
  if (present(f.front)) q = q + front_axle_friction_torques(f.front, thd);
  if (present(f.rear)) q = q + rear_axle_friction_torques(g, f, sa, thd);
  return q;
}

void plant_step(const Geometry& g, Dynamics d, PlantState& s, Vec2 tau_in, real dt,
                uint8_t blocked, real inertia_scale, const PlantFriction& friction) {
  const real k = 1 / inertia_scale;  // the scaled robot, see dynamics.h
  const Vec2 tau = k * tau_in;
  const PlantState k1 = derivative(g, d, s, tau, blocked, friction, k);
  const PlantState k2 = derivative(g, d, axpy(s, dt / 2, k1), tau, blocked, friction, k);
  const PlantState k3 = derivative(g, d, axpy(s, dt / 2, k2), tau, blocked, friction, k);
  const PlantState k4 = derivative(g, d, axpy(s, dt, k3), tau, blocked, friction, k);
  PlantState sum = axpy(k1, 2, k2);
  sum = axpy(sum, 2, k3);
  sum = axpy(sum, 1, k4);
  s = axpy(s, dt / 6, sum);
}

real kinetic_energy(const PlantState& s, real inertia_scale) {
  const Vec2 thd = {s.thd1, s.thd2};
  return real(0.5) * inertia_scale * dot(thd, inertia(s.alpha) * thd);
}

MotorOutput dc_motor(const Motor& m, real volts, real rotor_speed) {
  const real amps = (volts - m.k_emf * rotor_speed) / m.resistance;
  return {amps, m.k_tau * amps - m.viscous * rotor_speed -
                    m.coulomb * real(tanh(rotor_speed / kCoulombSmoothing))};
}

}  // namespace dwt
