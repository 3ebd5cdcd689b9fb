// Dynamics I(alpha) thdd + C(alpha, thd) thd = tau, report §2.2 (eqs. 105, 108, 109).
#pragma once
#include "params.h"

namespace dwt {

// Closed forms of eq. 108 [kg m^2] and eq. 109 [kg m^2/s] as evaluated in the report.
Mat2 inertia(real alpha);
Mat2 coriolis(real alpha, Vec2 thd);
// dI/dalpha, used for the energy identity thd^T C thd = 1/2 thd^T (dI/dalpha alpha_dot) thd.
Mat2 inertia_derivative(real alpha);

enum class Dynamics : uint8_t { Full = 0, Linearized = 1 };  // Linearized: C = 0 (§3.2)

// thdd = I^-1 (tau - C thd), eq. 116.
Vec2 forward_dynamics(Dynamics d, real alpha, Vec2 thd, Vec2 tau);

// The same with sin/cos(alpha) given (no trig calls: cos 2a, sin 2a, cos 3a follow from
// them); I(alpha) needs only sin(alpha).
Mat2 inertia(SinCos sa);
Mat2 coriolis(SinCos sa, Vec2 thd);
Vec2 coriolis_torque(SinCos sa, Vec2 thd);  // C(alpha, thd) thd = [C11, C22] (thd1 + thd2)
Vec2 forward_dynamics(Dynamics d, SinCos sa, Vec2 thd, Vec2 tau);

// scale * I(alpha) in the form a control step evaluates it (eq. 108 with cos 2a =
// 1 - 2 sin^2 a, s = sin alpha):
//   K11 = m + e11 + d11 s,  K12 = K21 = m,  K22 = m + e22 + d22 s,  m = a12 - b2 s^2,
// so K x = m (x1 + x2) [1; 1] + [(e11 + d11 s) x1; (e22 + d22 s) x2]: 7 multiplies.
// scale = rho gives the gain K = rho I(alpha) of eq. 126.
struct InertiaForm {
  real a12 = 0, b2 = 0, e11 = 0, e22 = 0, d11 = 0, d22 = 0;
  void configure(real scale);
  Vec2 times(real sin_alpha, Vec2 x) const {
    const real m = a12 - b2 * (sin_alpha * sin_alpha);
    const real ms = m * (x.a + x.b);
    return {ms + (e11 + d11 * sin_alpha) * x.a, ms + (e22 + d22 * sin_alpha) * x.b};
  }
};

// The continuous robot: wheel angles and rates plus the pose. Integrated with RK4.
struct PlantState {
  real th1 = 0, th2 = 0;    // wheel angles [rad]
  real thd1 = 0, thd2 = 0;  // wheel rates [rad/s]
  real x5 = 0, y5 = 0, th5 = kHalfPi, alpha = 0;  // Fig. 22
};

// Friction at the joint between the planet-carrier and the chassis, acting on alpha (the
// report's §5 names it first among the prototype's friction sources): a torque
// -(b alpha_dot + c tanh(alpha_dot / kJointSmoothing)) between the two bodies. alpha is not a
// coordinate of the model (eq. 103 gives alpha_dot = J(alpha) thd), so the joint acts on the
// wheels as the generalized torques J^T tau_joint: its power tau_joint alpha_dot is theirs.
struct JointFriction {
  real viscous = 0;  // b [N m s/rad]
  real coulomb = 0;  // c [N m]
};
const real kJointSmoothing = real(0.01);  // [rad/s]
// J^T tau_joint [N m] at the wheels, for wheel rates thd at sin(alpha).
Vec2 joint_friction_torques(const Geometry& g, const JointFriction& j, real sin_alpha, Vec2 thd);

// One RK4 step of length dt with the wheel torques held. `tau` are wheel torques [N m].
// blocked = 1 or 2: that wheel is held (a stall; its rate must already be 0): the
// constraint torque lambda on it keeps thdd_k = 0 in I thdd + C thd = tau + lambda e_k,
// so the free wheel j follows its own row, I_jj thdd_j = tau_j - (C thd)_j.
// inertia_scale > 0: a robot whose inertia is that multiple of the report's (a payload,
// or a study of the controller against a plant it was not tuned for, report §5). C is
// derived from I, so it scales alike: s I thdd + s C thd = tau, i.e. tau / s on the
// report's robot. joint: friction at the alpha joint (none by default), acting within the
// step as the state moves.
void plant_step(const Geometry& g, Dynamics d, PlantState& s, Vec2 tau, real dt,
                uint8_t blocked = 0, real inertia_scale = 1, const JointFriction& joint = {});

// 1/2 thd^T (inertia_scale I(alpha)) thd [J]
real kinetic_energy(const PlantState& s, real inertia_scale = 1);

// A brushed DC motor (maxon RE-max 21) as the plant sees it, for the simulations (the
// simulated robot, dwt sim's firmware loop, the native tests' rig): i = (V - K_emf phid) / R
// and the rotor torque K_tau i - b phid - c tanh(phid / kCoulombSmoothing), with Motor's
// resistance, k_tau, k_emf, viscous b and coulomb c. The winding inductance is left out:
// L/R is tens of microseconds for this class of motor, about the 32 us PWM period and far
// below any plant step used, so the current follows the PWM-averaged voltage. tanh over
// +-1 rad/s instead of sign(): an exact sign chatters around zero speed with an explicit
// step, and below 1 rad/s of rotor speed the encoder (512 counts a turn) cannot tell.
const real kCoulombSmoothing = real(1.0);  // [rad/s]
struct MotorOutput {
  real amps;          // winding current [A], signed
  real rotor_torque;  // after friction [N m]
};
MotorOutput dc_motor(const Motor& m, real volts, real rotor_speed);

}  // namespace dwt
