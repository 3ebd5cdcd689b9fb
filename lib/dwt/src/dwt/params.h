// Robot parameters in SI units, with their sources. Everything the model and the
// controller need is here; nothing is hard-coded elsewhere.
#pragma once
#include "real.h"

namespace dwt {

// Why a construction may be refused. Never silently clamped.
enum class Status : uint8_t {
  Ok = 0,
  BadGeometry,  // a length <= 0 (r, l5, l0)
  BadGear,      // a gear ratio <= 0
  BadLimit,     // a limit <= 0 (limits are magnitudes)
  BadMotor,     // R, K_tau or K_emf <= 0, or friction < 0
  BadGain,      // rho < kRhoMin (0.1), or rho * period >= 1 (the discrete loop would ring
                // or go unstable)
  BadPeriod,    // control period outside [1 ms, 100 ms]
  BadEncoder,   // counts per turn == 0 or LS7184 mode not 1, 2 or 4
  BadTrajectory, // unknown kind or a trajectory parameter <= 0
  BadMode,       // unknown ControllerMode
  BadReference,  // manual reference beyond the wheel-rate limit (|v5| > r wr, |w5| > 2 r wr / l5)
  NotArmed,      // firmware: motion refused until a Stop, after a command time-out or a
                 // watchdog reset (the host must say it is in charge again)
  BadFriction,   // friction compensation out of range (control.h, friction_ok and
                 // joint_friction_ok), neither motor 1, 2 nor the joint, or (firmware) sent
                 // while not Idle
  BadSensor      // firmware: alpha sensor configuration with zero >= 16384 or an unknown
                 // flag, or sent while not Idle
};

struct Geometry {
  real r = real(0.040);   // wheel radius [m], report §3.6
  real l5 = real(0.200);  // front track [m], model-facts.md (r/l5 = 0.2 fitted from eqs. 108-109)
  real l0 = real(0.172);  // planet-carrier to chassis axle distance [m], model-facts.md
};

// Tooth ratios of the two epicyclic trains (positive; the signs are in eqs. 41, 72, 91, 92).
// The report's DWT is 1:1 (§3.6), so all are 1.
struct Gears {
  real n17 = 1, n79 = 1, n911 = 1;    // train 1: wheel 1 -> gear 7 -> sun 9 -> gear 11 (motor 1)
  real n28 = 1, n810 = 1, n1012 = 1;  // train 2: wheel 2 -> gear 8 -> sun 10 -> gear 12 (motor 2)
  real gearhead = real(3249.0 / 169.0);  // GP22A planetary, rotor turns per shaft turn, §3.6
  // How the control loop turns wheel torques into motor torques: false, eqs. 91-92 (the
  // report's); true, by virtual work, M(alpha)^-T (kinematics.h wheel_torques_virtual_work;
  // docs/design.md, "The report's torque map"). The simulated robot's own map is
  // dwt-robot-sim --plant-torque-map.
  bool virtual_work = false;
  constexpr real n1() const { return n17 * n79 * n911; }    // N_{1,m1}, eq. 91
  constexpr real n2() const { return n28 * n810 * n1012; }  // N_{2,m2}, eq. 92
};

struct Limits {
  real wheel_rate = real(25.0);      // [rad/s] 1.0 m/s / r, §3.6
  real wheel_torque = real(0.1165);  // [N m] 0.00606 N m rotor x 19.2 gearhead x 1:1 DWT, §3.6
  real current = real(1.0);          // [A] per motor; below the DRV8801's 2.8 A peak, §4 (chosen)
  real voltage = real(21.0);         // [V] motors rated 21 V, §4
  real pwm = real(0.95);             // max duty fraction (keeps the driver's bootstrap alive, chosen)
};

// maxon RE-max 21 (221031): the report names the motor but lists no constants (model-facts.md).
// Documented defaults, to be fitted from a logged run; K_emf [V s/rad] == K_tau [N m/A].
struct Motor {
  real resistance = real(16.0);     // R [ohm], terminal resistance incl. driver (assumed)
  real k_tau = real(0.0190);        // [N m/A] (assumed; gives ~11,000 rpm no-load at 22.2 V)
  real k_emf = real(0.0190);        // [V s/rad]
  real rotor_inertia = real(0.0);   // extra [kg m^2]; the rotors are already in I(alpha), §2.2
  real viscous = real(0.0);         // [N m s/rad] at the rotor (simulation only)
  real coulomb = real(0.0);         // [N m] at the rotor (simulation only)
  // V_f gain [V/(rad/s) / s], eq. 135 in SI units (chosen). V_f closes a second speed loop
  // of bandwidth about k_i / K_emf; at 0.002 that is 0.1 rad/s, far below rho (2.78 to 10
  // 1/s), so V_f trims steady friction without fighting the torque law in transients.
  real k_i = real(0.002);
  real battery = real(22.2);        // [V] ThunderPower 6S, §4
};

struct Encoder {
  uint16_t counts_per_turn = 512;  // maxon MR encoder lines per rotor turn, §4
  uint8_t ls7184_mode = 1;         // x1, x2 or x4 clock pulses per quadrature cycle
};

struct Params {
  Geometry geometry;
  Gears gears;
  Limits limits;
  Motor motor;
  Encoder encoder;
};

// validate(const Params&), which checks every field, is in dwt/validate.h: it needs the
// motor-speed map of dwt/kinematics.h.

#if !defined(__AVR__)
// A short name for a Status ("ok", "bad geometry", ...) for logs and error messages.
// Host only: on the AVR the strings would sit in RAM.
const char* status_name(Status s);
#endif

}  // namespace dwt
