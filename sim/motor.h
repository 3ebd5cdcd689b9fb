// A brushed DC motor (maxon RE-max 21) behind its GP22A gearhead, as the plant sees it:
// lib/dwt's dc_motor (dynamics.h: the model, its inductance left out, its friction), with
// the driver's high-impedance state and the ideal gearhead.
#pragma once
#include "dwt/dynamics.h"

namespace sim {

struct MotorState {
  double volts = 0;         // PWM-averaged terminal voltage [V]
  double amps = 0;          // winding current [A], signed
  double rotor_speed = 0;   // phid [rad/s] (what the encoder sees)
  double rotor_torque = 0;  // after friction [N m]
  double shaft_torque = 0;  // gearhead output [N m]
};

class Motor {
 public:
  Motor(const dwt::Motor& m, double gearhead) : m_(m), gearhead_(gearhead) {}

  // `connected` false: the driver's outputs are high-impedance (asleep), no current.
  MotorState evaluate(double volts, bool connected, double rotor_speed) const;
  double gearhead() const { return gearhead_; }

 private:
  dwt::Motor m_;
  double gearhead_;
};

}  // namespace sim
