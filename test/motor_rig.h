// A test rig shared by the loop and monitor tests: the plant model driven through its
// two DC motors from the loop's duty, counted as the LS7184s count.
#pragma once
#include <cmath>
#include <utility>

#include "dwt/control_loop.h"

namespace dwt {
namespace test {

// The loop against the plant driven through its motors, as in the simulated robot: duty x
// battery -> V, i = (V - K_emf phid) / R, rotor torque K_tau i, wheel torques by eqs. 91-92
// and the gearhead. The plant runs at 1 ms with the duty held over each control period.
struct MotorRig {
  Params p;
  PlantState plant;
  double carry1 = 0, carry2 = 0;  // encoder phase not yet counted
  Vec2 duty = {0, 0};
  Vec2 mean_tau = {0, 0};  // wheel torques the motors gave, averaged over the last period
  // Encoder faults: reversed = N counts the wrong way (UP/DN swapped); cut = N sends no
  // counts (its cable unplugged). blocked = wheel N held on the floor (plant_step's
  // blocked). 0: none.
  int reversed = 0, cut = 0, blocked = 0;
  // Rotor friction of both motors, as the simulated robot's (sim/motor.cpp): c tanh(phid /
  // 1 rad/s) + b phid against each rotor. 0: none.
  double coulomb = 0, viscous = 0;

  // One control period: returns the encoder counts of the interval.
  std::pair<int16_t, int16_t> advance(double period) {
    const double counts_per_rad = p.encoder.counts_per_turn * p.encoder.ls7184_mode / (2 * M_PI);
    const double G = p.gears.gearhead, battery = p.motor.battery;
    const int n = int(std::lround(period / 1e-3));
    mean_tau = {0, 0};
    for (int k = 0; k < n; ++k) {
      const Vec2 before = {plant.thd1, plant.thd2};
      const double a0 = plant.alpha;
      const Vec2 phid = G * motor_speeds(p, std::sin(plant.alpha), before);
      const Vec2 amps = (1 / p.motor.resistance) * (battery * duty - p.motor.k_emf * phid);
      const Vec2 drag = {coulomb * std::tanh(phid.a) + viscous * phid.a,
                         coulomb * std::tanh(phid.b) + viscous * phid.b};
      const Vec2 tau = wheel_torques(p.gears, G * (p.motor.k_tau * amps - drag));
      if (blocked) (blocked == 1 ? plant.thd1 : plant.thd2) = 0;
      plant_step(p.geometry, Dynamics::Full, plant, tau, 1e-3, uint8_t(blocked));
      mean_tau = mean_tau + (1.0 / n) * tau;
      const Vec2 mid = 0.5 * (before + Vec2{plant.thd1, plant.thd2});
      const Vec2 wm = motor_speeds(p, std::sin(0.5 * (a0 + plant.alpha)), mid);
      carry1 += wm.a * G * counts_per_rad * 1e-3;
      carry2 += wm.b * G * counts_per_rad * 1e-3;
    }
    const double n1 = std::trunc(carry1), n2 = std::trunc(carry2);
    carry1 -= n1;
    carry2 -= n2;
    const int16_t c1 = int16_t(reversed == 1 ? -n1 : n1), c2 = int16_t(reversed == 2 ? -n2 : n2);
    return {cut == 1 ? int16_t(0) : c1, cut == 2 ? int16_t(0) : c2};
  }
  double v5() const { return 0.5 * p.geometry.r * (plant.thd1 + plant.thd2); }
};

}  // namespace test
}  // namespace dwt
