// The firmware's control loop against the robot driven through its two DC motors, for the
// hosts only (doubles, <cmath>): the native tests and dwt sim's firmware loop (host/csrc).
// The simulated robot (sim/) does the same at 10 kHz around the real ELF.
//
// duty x battery -> V; dc_motor (dynamics.h): i, rotor torque with the rotor friction of
// p.motor; wheel torques by eqs. 91-92 and the gearhead; plant_step (RK4). The encoders
// count the rotor angle as the LS7184s do (whole counts per period, the rest carried).
#pragma once
#if defined(__AVR__)
#error "motor_rig.h is for the host: the firmware has the real motors"
#endif
#include <cmath>
#include <utility>

#include "control_loop.h"

namespace dwt {

struct MotorRig {
  Params p;  // the robot's: its motors (friction included), gears, encoders, geometry
  PlantState plant;
  double carry1 = 0, carry2 = 0;  // encoder phase not yet counted
  Vec2 duty = {0, 0};
  Vec2 mean_tau = {0, 0};  // wheel torques the motors gave, averaged over the last period
  double inertia_scale = 1;  // plant_step's: a robot heavier or lighter than the report's
  Dynamics dynamics = Dynamics::Full;
  bool virtual_work = false;  // motor torques to the wheels by M(alpha)^T, not eqs. 91-92
  PlantFriction friction;  // at the alpha joint and the wheel axles (dynamics.h): none by default
  // Encoder faults: reversed = N counts the wrong way (UP/DN swapped); cut = N sends no
  // counts (its cable unplugged). blocked = wheel N held on the floor (plant_step's
  // blocked). 0: none.
  int reversed = 0, cut = 0, blocked = 0;

  // One control period at integration steps of dt, the duty held: returns the encoder
  // counts of the interval.
  std::pair<int16_t, int16_t> advance(double period, double dt = 1e-3) {
    const double counts_per_rad = p.encoder.counts_per_turn * p.encoder.ls7184_mode / (2 * M_PI);
    const double G = p.gears.gearhead, battery = p.motor.battery;
    const int n = int(std::lround(period / dt));
    mean_tau = {0, 0};
    for (int k = 0; k < n; ++k) {
      const Vec2 before = {plant.thd1, plant.thd2};
      const double a0 = plant.alpha, s0 = std::sin(a0);
      const Vec2 phid = G * motor_speeds(p, s0, before);
      const MotorOutput m1 = dc_motor(p.motor, battery * duty.a, phid.a);
      const MotorOutput m2 = dc_motor(p.motor, battery * duty.b, phid.b);
      const Vec2 tau_m = G * Vec2{m1.rotor_torque, m2.rotor_torque};
      const Vec2 tau = virtual_work ? wheel_torques_virtual_work(p, s0, tau_m)
                                    : wheel_torques(p.gears, tau_m);
      if (blocked) (blocked == 1 ? plant.thd1 : plant.thd2) = 0;
      plant_step(p.geometry, dynamics, plant, tau, dt, uint8_t(blocked), inertia_scale, friction);
      mean_tau = mean_tau + (1.0 / n) * tau;
      const Vec2 mid = 0.5 * (before + Vec2{plant.thd1, plant.thd2});
      const Vec2 wm = motor_speeds(p, std::sin(0.5 * (a0 + plant.alpha)), mid);
      carry1 += wm.a * G * counts_per_rad * dt;
      carry2 += wm.b * G * counts_per_rad * dt;
    }
    const double n1 = std::trunc(carry1), n2 = std::trunc(carry2);
    carry1 -= n1;
    carry2 -= n2;
    const int16_t c1 = int16_t(reversed == 1 ? -n1 : n1), c2 = int16_t(reversed == 2 ? -n2 : n2);
    return {cut == 1 ? int16_t(0) : c1, cut == 2 ? int16_t(0) : c2};
  }
  double v5() const { return 0.5 * p.geometry.r * (plant.thd1 + plant.thd2); }
};

}  // namespace dwt
