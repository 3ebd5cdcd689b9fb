// Gear backlash between one motor's gearhead output and the DWT (--backlash DEG; the
// report's §5: "a considerable backlash error between the encoder reading and the actual
// wheel position").
//
// The encoder sits on the rotor, the free play between the gearhead output and the
// wheel side. The gap g = rotor angle / G - the shaft angle the wheels imply (G the
// gearhead ratio) lives in [-play/2, +play/2] and starts centred (the robot is placed
// with the play anywhere; the middle favours neither direction). At a face the motor
// drives the robot rigidly, as without backlash. It leaves the face when its rotor
// torque pulls away from it; while free no torque of this motor reaches the robot and
// the rotor turns on its own inertia, J_r phidd = rotor torque (after friction, with
// the back-EMF of its own speed). Reaching a face again is an inelastic impact: the
// rotor speed snaps to the load side's. The exact momentum balance would leave both at
// (J_r G^2 w_r + I_L w_L) / (J_r G^2 + I_L); J_r G^2 (3.3e-5 kg m^2 at the shaft) is
// about 2 % of the wheel-side inertia (I(alpha)'s diagonal, ~1.6e-3 kg m^2), so the load
// speed is left as it is and the rotor takes it.
//
// The robot's I(alpha) already holds the rotors (params.h), so while free the rotor is
// counted twice: once on its own, once in the robot it has left. The ~2 % above is the
// size of that error, on the robot's acceleration, only while a motor is free.
#pragma once
#include <stdint.h>

#include "motor.h"

namespace sim {

// Rotor inertia of the maxon RE-max 21 (221031): the datasheet figure was not found in
// the sources searched; 0.88 g cm^2 is assumed, the order of maxon's 21-22 mm ironless
// rotors (it gives, with params.h's assumed R and K, a mechanical time constant
// J_r R / K^2 of 3.9 ms). [kg m^2]
constexpr double kRotorInertia = 0.88e-7;

class Backlash {
 public:
  // play: the total free play at the gearhead output [rad]; 0 = rigid (no backlash).
  Backlash(double play, double gearhead, double rotor_inertia = kRotorInertia)
      : half_(play / 2), g_ratio_(gearhead), j_(rotor_inertia), face_(play > 0 ? 0 : 1) {}

  bool enabled() const { return half_ > 0; }
  // At a step's start: the rotor speed the motor runs at, the load side's (`load`, in
  // rotor units: G x the shaft speed the wheels imply) when in contact, its own when free.
  double rotor_speed(double load) const { return face_ ? load : speed_; }
  // With the motor's rotor torque at the step's start: does it reach the robot this
  // step? A face pulled away from is left here (the rotor keeps the load's speed).
  bool transmits(double rotor_torque, double load);
  // After the robot's step: the rotor's angle change over dt [rad], the load side's
  // rotor-unit speed going linearly from load0 to load1. In contact, the trapezoid of
  // the load speed (what the plant did without backlash); free, the rotor's own motion,
  // sub-stepped, until it meets a face.
  double advance(const Motor& m, double volts, bool connected, double load0, double load1,
                 double dt);

  double gap() const { return g_; }                  // [rad] at the gearhead output
  double free_seconds() const { return free_s_; }    // time spent off both faces
  uint64_t impacts() const { return impacts_; }      // faces reached from free flight
  double gap_max() const { return gap_max_; }        // largest |gap| seen [rad]

 private:
  double half_, g_ratio_, j_;
  int face_;            // +1 / -1: against that face; 0: free (the start, centred)
  double g_ = 0;        // gap [rad], gearhead output side
  double speed_ = 0;    // rotor speed while free [rad/s]
  double free_s_ = 0, gap_max_ = 0;
  uint64_t impacts_ = 0;
};

}  // namespace sim
