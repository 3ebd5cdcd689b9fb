// A check on each motor's feedback while the loop drives, beyond the report: a reversed or
// unplugged encoder makes the closed loop push ever harder (the robot runs away at full
// voltage), and a blocked rotor takes its stall current for as long as the run lasts. The
// monitor sees only what the step already has (the voltage it commands, the rotor speed it
// measured) and says which motor's feedback cannot be right; the caller stops the motors.
//
// Two signatures, per motor, each held for a time before it trips (thresholds from the
// Params: the voltage limit v_lim = min(limits.voltage, pwm x battery) and the no-load
// speed it gives, w_top = v_lim / K_emf; 1,105 rad/s at the rotor by default):
// - Silent: |measured speed| < 2 % of w_top while |V| >= 20 % of v_lim, for 0.25 s in all
//   (steps at a lower voltage pause the count, motion clears it). 20 % of v_lim at stall
//   is 82 % of the default torque limit at the rotor, so static friction short of that
//   breaks away first; from rest a healthy motor is past 2 % of w_top within a few tens
//   of ms (docs/design.md gives the margins measured on every trajectory). An unplugged
//   encoder (the motor turns, nothing is counted) or a blocked rotor.
// - Reversed: V and the measured speed of opposite signs, |V| >= 5 % of v_lim and
//   |speed| >= 2 % of w_top, and the speed no lower than where that began, for 0.3 s. A
//   motor that is driven against its motion slows down unless the counts go the wrong way
//   (UP/DN swapped, the encoder or the motor wired the other way round): braking, which
//   also drives against the motion, always lowers the speed.
// And one per wheel, where the feedback is right but the robot cannot do what it is told:
// - Stalled: |wheel torque commanded| >= 20 % of the wheel torque limit while |wheel rate|
//   < 0.5 rad/s (2 cm/s at the rim), for 1.5 s in all (a lower torque pauses the count, a
//   wheel rate above clears it). A wheel blocked on the floor: its rotor still turns as
//   alpha swings round, so the silent signature does not see it, while the robot pivots
//   about the blocked wheel ever further off its path. The torque the loop puts on a
//   blocked wheel grows with the speed it asks of it (about 25 % of the limit at 0.3 m/s
//   under the paper law), and static friction can hold a healthy wheel as long as the
//   torque stays below it; only time tells them apart: the loop's torque on a held wheel
//   grows as the reference moves on and breaks it away. Measured margins in
//   docs/design.md (healthy runs at most 0.05 s; with Coulomb friction of 66 % of the
//   torque limit at each rotor, 0.8 s).
#pragma once
#include "control_loop.h"

namespace dwt {

// Trip bits of FeedbackMonitor::update (per motor).
enum FeedbackTrip : uint8_t {
  kTripSilent1 = 1u << 0,
  kTripSilent2 = 1u << 1,
  kTripReversed1 = 1u << 2,
  kTripReversed2 = 1u << 3,
  kTripStalled1 = 1u << 4,  // wheel 1
  kTripStalled2 = 1u << 5,  // wheel 2
};

const real kSilentTime = real(0.25);    // [s]
const real kReversedTime = real(0.3);   // [s]
const real kStalledTime = real(1.5);    // [s]
const real kStalledRate = real(0.5);    // [rad/s] of a wheel
const real kStalledTorque = real(0.2);  // of Limits::wheel_torque

class FeedbackMonitor {
 public:
  FeedbackMonitor() = default;
  // The caller guarantees validate(p) == Status::Ok (K_emf > 0). The nominal battery sets
  // the voltage limit, as it does the loop's.
  constexpr explicit FeedbackMonitor(const Params& p)
      : v_silent_(real(0.2) * v_limit_of(p.limits, p.motor.battery)),
        v_reversed_(real(0.05) * v_limit_of(p.limits, p.motor.battery)),
        w_min_(real(0.02) * v_limit_of(p.limits, p.motor.battery) / p.motor.k_emf) {}
  // The times in steps of this period (at least one each); clears the counts.
  void set_period(real period_s);
  // Forgets what it saw: call whenever the loop does not drive.
  void reset();
  // One step that drives the motors: its commanded voltages (o.volts.v) against its
  // measured rotor speeds (o.phid), its wheel torques (o.cmd.tau) against its wheel rates
  // (o.thd), with the loop's wheel torque limit (Limits::wheel_torque; a value, so that
  // the firmware's constant costs no RAM). Returns the FeedbackTrip bits that tripped
  // (0: none); they stay tripped until reset().
  uint8_t update(const LoopOutput& o, real wheel_torque_limit);

  real silent_voltage() const { return v_silent_; }
  real reversed_voltage() const { return v_reversed_; }
  real min_speed() const { return w_min_; }

 private:
  struct Watch {
    uint16_t silent = 0, reversed = 0;  // steps the signature has held
    real reversed_from = 0;             // |speed| where the reversed one began
  };
  uint8_t watch(Watch& w, real volts, real speed, uint8_t silent_bit, uint8_t reversed_bit);
  bool stalled(uint16_t& steps, real tau, real rate, real tau_min) const;

  real v_silent_ = 0, v_reversed_ = 0, w_min_ = 0;
  uint16_t silent_steps_ = 5, reversed_steps_ = 6, stalled_steps_ = 30;  // 50 ms until
                                                                       // set_period()
  Watch m1_, m2_;
  uint16_t stall1_ = 0, stall2_ = 0;  // steps each wheel's stalled signature has held
  uint8_t tripped_ = 0;
};

}  // namespace dwt
