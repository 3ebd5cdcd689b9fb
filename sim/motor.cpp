#include "motor.h"

namespace sim {

MotorState Motor::evaluate(double volts, bool connected, double rotor_speed) const {
  MotorState s;
  s.rotor_speed = rotor_speed;
  s.volts = connected ? volts : 0.0;
  if (connected) {
    const dwt::MotorOutput o = dwt::dc_motor(m_, volts, rotor_speed);
    s.amps = o.amps;
    s.rotor_torque = o.rotor_torque;
  } else {  // no current: only the friction acts
    s.rotor_torque = dwt::dc_motor(m_, m_.k_emf * rotor_speed, rotor_speed).rotor_torque;
  }
  s.shaft_torque = s.rotor_torque * gearhead_;  // ideal gearhead (no efficiency loss)
  return s;
}

}  // namespace sim
