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

// Friction at the wheel axles, the other two sources the report's §5 names: a torque
// -(b w + c tanh(w / kAxleSmoothing)) on each wheel, w its rate relative to the body that
// holds its axle. Front: wheels 1 and 2 turn about axles in the planet-carrier, so w = thd_j
// and the torque acts on thd_j as it is. Rear: the chassis' two wheels roll with it
// (chassis_twist, kinematics.h): rear wheel k (1 on wheel 1's, the left, side) turns at
//   phid_k = (v6 -/+ w6 l6/2) / r6 = (r / (2 r6)) (cos a -/+ (l6 / (2 l0)) sin a) (thd1 + thd2),
// linear in thd, so its torque tau_k acts on the wheels as J_k^T tau_k, J_k = d phid_k / d thd,
// and its power tau_k phid_k is theirs. No compensation in the firmware, no fit: plant only.
struct AxleFriction {
  real viscous = 0;  // b [N m s/rad] at each axle of the pair
  real coulomb = 0;  // c [N m]
};
// 1 rad/s of rotor speed, kCoulombSmoothing, seen at the wheel through the 19.2 gearhead:
// the wheels' friction turns its sign over the same speeds as the rotors' (0.2 % of the
// 25 rad/s wheel-rate limit). Near 0 the tanh acts as a viscous b = c / eps = 20 c: for
// c = 1 mN m, 0.02 N m s/rad on I ~ 1e-3 kg m^2, 20 /s, which RK4 at 1 ms takes easily.
const real kAxleSmoothing = real(0.05);  // [rad/s]
// The rear wheels' geometry is not in the report (model-facts.md: l6 is not recoverable;
// nothing gives r6): assumed, as the front's, until measured. Only the rear friction uses it.
const real kAssumedRearTrack = real(0.200);   // l6 [m], = l5
const real kAssumedRearRadius = real(0.040);  // r6 [m], = r
// Every friction of the plant (none by default): the joint's and the axles'.
struct PlantFriction {
  JointFriction joint;
  AxleFriction front, rear;
  real rear_track = kAssumedRearTrack;    // l6 [m]
  real rear_radius = kAssumedRearRadius;  // r6 [m]
};
// phid_k / (thd1 + thd2) of the two rear wheels, at sin/cos(alpha).
Vec2 rear_wheel_gains(const Geometry& g, const PlantFriction& f, SinCos sa);
// The axles' generalized torques [N m] at the wheels: the front's tau_j, the rear's
// sum_k J_k^T tau_k.
Vec2 front_axle_friction_torques(const AxleFriction& f, Vec2 thd);
Vec2 rear_axle_friction_torques(const Geometry& g, const PlantFriction& f, SinCos sa, Vec2 thd);
// All of them: joint + front + rear.
Vec2 plant_friction_torques(const Geometry& g, const PlantFriction& f, SinCos sa, Vec2 thd);

// One RK4 step of length dt with the wheel torques held. `tau` are wheel torques [N m].
// blocked = 1 or 2: that wheel is held (a stall; its rate must already be 0): the
// constraint torque lambda on it keeps thdd_k = 0 in I thdd + C thd = tau + lambda e_k,
// so the free wheel j follows its own row, I_jj thdd_j = tau_j - (C thd)_j.
// inertia_scale > 0: a robot whose inertia is that multiple of the report's (a payload,
// or a study of the controller against a plant it was not tuned for, report §5). C is
// derived from I, so it scales alike: s I thdd + s C thd = tau, i.e. tau / s on the
// report's robot. friction: the joint's and the axles' (none by default), acting within the
// step as the state moves.
void plant_step(const Geometry& g, Dynamics d, PlantState& s, Vec2 tau, real dt,
                uint8_t blocked = 0, real inertia_scale = 1, const PlantFriction& friction = {});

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
