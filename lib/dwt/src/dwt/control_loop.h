// One control step of the firmware (report §4), as a pure function of encoder counts, so
// the Uno, the native tests and the host all run the very same pipeline:
//   counts -> rotor and motor speeds -> wheel rates (alpha-aware solve) -> alpha, poses
//   -> reference -> torque law -> motor torques (eqs. 91-92) -> voltages (133-136) -> duty.
#pragma once
#include "control.h"

namespace dwt {

enum class LoopState : uint8_t {
  Idle = 0,        // motors off, pose still integrated
  Trajectory = 1,  // running one of the five reference inputs, then holding y_d = 0 until
                   // the robot stands still (holding()); then Idle with `finished`
  Manual = 2,      // host or joystick (v5, w5) reference
};

struct LoopOutput {
  real t;                    // time since the current run started [s]
  Vec2 phid;                 // measured rotor speeds [rad/s]
  Vec2 thd;                  // measured wheel rates [rad/s]
  Pose pose;                 // estimated planet-carrier pose and alpha
  Pose ref_pose;             // reference planet-carrier pose (x5, y5, th5)
  Reference ref;             // y_d and its derivative (computed only for the laws that use
                             // it: 0 under Paper; 0 in the Hold phase)
  TorqueCommand cmd;         // desired wheel rates and wheel torques
  Vec2 tau_rotor;            // rotor torques [N m]
  VoltageTerms volts;        // V_tau, V_emf, V_f, V
  Vec2 duty;                 // signed duty fraction; 0 when Idle
  bool finished;             // a trajectory run ended this step (state is then Idle)
  bool alpha_lost;           // the chassis was reversing and no measured alpha had come
                             // for kAlphaFreshTime: stopped (state is then Idle)
};

// After the reference input's duration the loop keeps regulating y_d = 0 under the same law
// (the Hold phase, state still Trajectory, t advancing) until the measured wheel rates have
// been below kHoldStillRate for kHoldStillTime, or kHoldMaxTime has passed; only then does
// it cut the motors (Idle, finished). Cutting them while the robot still moves would leave
// it coasting off the path.
// The smallest closed-loop pole accepted [1/s]: below it the law is feedback in name only
// (a 10 s time constant; a denormal rho was accepted and ran with no gain at all).
const real kRhoMin = real(0.1);
const real kHoldStillRate = real(0.2);  // [rad/s] per wheel
const real kHoldStillTime = real(0.5);  // [s]
const real kHoldMaxTime = real(2.0);    // [s]
// alpha's rate under chassis velocity control, as a fraction of rho: five times slower
// than the wheel-rate loop it commands, so that loop follows its w5.
const real kChassisGain = real(0.2);
// A measured alpha (measure_alpha) older than this no longer lets the chassis reverse [s].
const real kAlphaFreshTime = real(0.25);
// The plausibility of the measured alpha: each reading's change against the one eq. 103
// gives from the same step's wheel rates, the differences summed with a leak of time
// constant kAlphaDriftTime [s]. Past kAlphaDriftLimit [rad] the sensor is refused: a
// sensor counting the wrong way (its direction configured wrong) reaches it once alpha has
// moved 0.05 rad, a magnet slipped on its shaft by that much at once; the encoders'
// count (1.3e-4 rad of alpha), the sensor's (3.8e-4) and gear play (5e-3 at a reversal)
// stay far below it.
const real kAlphaDriftTime = real(0.5);
const real kAlphaDriftLimit = real(0.1);
// set_friction's `at` for the joint between the planet-carrier and the chassis.
const uint8_t kJointFriction = 3;
// What set_friction accepts: friction_ok at motor 1 or 2, joint_friction_ok at the joint.
bool friction_ok_at(uint8_t at, const Friction& f);

// Whole control steps of period_s in time_s, rounded, at least one (0 < time_s <= 2 s,
// 1 ms <= period_s <= 100 ms: the periods the loop accepts).
uint16_t steps_of(real time_s, real period_s);

// What the loop derives from the Params alone (neither the period nor the battery voltage):
// constexpr, so that the firmware, whose Params are fixed, has the compiler fold it all.
struct LoopConstants {
  Limits limits;           // of the Params, the part the step needs
  real rad_per_count = 0;  // 2 pi / (counts_per_turn * ls7184_mode)
  GeometryRatios ratios;
  MotorMap rotor_map;      // wheel rates <-> rotor speeds (gearhead folded in)
  Vec2 rotor_per_wheel_torque = {0, 0};  // eqs. 91-92 and the gearhead: -1/(N1 G), 1/(N2 G)
  bool virtual_work = false;             // Gears::virtual_work: rotor_map.torques_for instead
  VoltageCoeffs volt = {0, 0, 0, 0, 0, 0, 0, 0};  // its dt and v_limit: the loop's, per step
  LoopConstants() = default;
  constexpr explicit LoopConstants(const Params& p)
      : limits(p.limits),
        rad_per_count(kTwoPi / (real(p.encoder.counts_per_turn) * real(p.encoder.ls7184_mode))),
        ratios(p.geometry),
        rotor_map(p, p.gears.gearhead),
        rotor_per_wheel_torque{-1 / (p.gears.n1() * p.gears.gearhead),
                               1 / (p.gears.n2() * p.gears.gearhead)},
        virtual_work(p.gears.virtual_work),
        volt(voltage_coeffs(p, 0, 0)) {}
  // Manual reference limits, r wheel_rate and 2 r wheel_rate / l5, computed when a command
  // asks (not kept: RAM is the Uno's other scarce resource). The limits themselves are
  // accepted (1.0 m/s, 10 rad/s), also after float rounding.
  real v_max() const { return ratios.half_r * limits.wheel_rate * real(2.000002); }
  real w_max() const { return ratios.r_over_l5 * limits.wheel_rate * real(2.000002); }
};

// Where a loop keeps its LoopConstants. StoredConstants: in the object, from the Params it
// was built or configured with (ControlLoop: the host, the tests, any Params). FixedConstants:
// params.h's own, a compile-time object (FixedControlLoop: the firmware, whose Params are
// params.h's), so that the compiler folds them into the code of the step instead of
// loading them from RAM: on the Uno 136 B of static RAM and 0.8 KB of flash (lds of a
// constant's four bytes is 16 B of code, ldi 8 B), and ratios of 1 multiply no more.
class StoredConstants {
 public:
  StoredConstants() = default;
  constexpr explicit StoredConstants(const Params& p) : k_(p) {}
  const LoopConstants& k() const { return k_; }

 protected:
  LoopConstants k_;
};
struct FixedConstants {
  // No definition outside the class, on purpose: the AVR builds C++11, where a read of the
  // whole object (a struct copy) would need one, and would put the object in RAM. The
  // link fails instead (docs/design.md, "Conventions"). C++17 (the hosts) needs none.
  static constexpr LoopConstants kValue = LoopConstants(Params());
  static const LoopConstants& k() { return kValue; }
};

// The firmware's control step for either kind of constants (ControlLoop, FixedControlLoop
// below: one source, both built for every target and tested natively). Call set_period()
// (or configure()) first: until then start() and manual() refuse (BadPeriod) and step()
// measures nothing. A global loop is constant-initialized: no code sets it up.
template <class Constants>
class BasicControlLoop : protected Constants {
 public:
  BasicControlLoop() = default;
  // From the Params of StoredConstants; the caller guarantees validate(p) == Status::Ok.
  template <class P>
  constexpr explicit BasicControlLoop(const P& p) : Constants(p) {}
  // A new period with the constants kept; refuses periods outside [1, 100] ms and a loop
  // without constants (a default ControlLoop before configure()). On success the loop is
  // Idle (pose kept); on failure nothing changes.
  Status set_period(real period_s);
  // Starts a reference input from the current pose; refuses rho with rho*period >= 1
  // (BadGain), kind None or unknown (BadTrajectory), an unknown mode (BadMode).
  Status start(TrajectoryKind kind, ControllerMode mode, real rho);
  // Same with a non-default trajectory (e.g. from the host's Config).
  Status start(const TrajectorySpec& spec, ControllerMode mode, real rho);
  // Same with the trajectory already configured (the firmware keeps its five in flash);
  // kind None is refused (BadTrajectory).
  Status start(const Trajectory& t, ControllerMode mode, real rho);
  // Manual reference (v5 [m/s], w5 [rad/s]); refuses |v5| > r * wheel_rate and
  // |w5| > 2 r wheel_rate / l5 (BadReference). Repeated calls while Manual only update the
  // reference (the joystick refreshes it); entering Manual restarts t, pose ref, integrator.
  Status manual(Vec2 yd, ControllerMode mode, real rho);
  // Manual reference of the chassis instead (v6 [m/s], w6 [rad/s]), chassis velocity
  // control (kinematics.h, chassis_setpoint): 0 <= v6 <= r wheel_rate, |w6| <= that / l0,
  // else BadReference. Each step turns it into the planet-carrier's y_d at the estimated
  // alpha, which settles at the rate kChassisGain x rho (v6 = 0: the chassis spins on its
  // axle, the carrier running round it at alpha = +-pi/2). Reversing (v6 < 0) only while
  // alpha is measured (alpha_sensed()): a dead-reckoned alpha would diverge (control_loop.cpp),
  // and step() stops a reversing chassis once the measurements stop (alpha_lost). Like
  // manual(): calls while Manual (of either kind) only update the reference.
  Status manual_chassis(Vec2 chassis, ControllerMode mode, real rho);
  // alpha as a sensor read it at the instant of the coming step's counts, continuous over
  // whole turns (AlphaCounter), for that step() only: the step takes the change from its
  // own alpha as the interval's (the wheel-rate solve's mean sin(alpha)), so a reading on
  // another branch than the last is wrong for that step while the robot moves. A step
  // without one dead-reckons alpha (eqs. 9, 103) from the last.
  void measure_alpha(real alpha) {
    alpha_in_ = alpha;
    alpha_given_ = true;
  }
  // A step within the last kAlphaFreshTime had a measured alpha (that was not refused).
  bool alpha_sensed() const { return alpha_age_ < alpha_fresh_steps_; }
  // The measured alpha disagreed with the wheels (kAlphaDriftLimit): from that step on the
  // loop ignores measure_alpha and dead-reckons, until trust_alpha(). A reversing chassis
  // stops at once (alpha_lost), as when the readings stop.
  bool alpha_refused() const { return alpha_refused_; }
  // Takes a refused sensor's readings again (someone in charge again: the host's Stop, a
  // joystick taking over, the sensor reconfigured); the first one is taken as it is.
  void trust_alpha() {
    if (!alpha_refused_) return;
    alpha_refused_ = false;
    alpha_age_ = 0xFF;
  }
  // The loop is Manual with the chassis' reference (false in every other state).
  bool chassis() const { return chassis_; }
  // Friction the loop compensates (control.h): at = 1 or 2 the rotor friction of that motor
  // (friction_ok), kJointFriction the carrier-chassis joint's (joint_friction_ok). Refuses
  // values out of range and any other `at` (BadFriction), changing nothing. Kept over
  // stop(), start() and set_period(); zero at construction.
  Status set_friction(uint8_t at, const Friction& f);
  Friction friction(uint8_t at) const { return friction_[at >= 1 && at <= 3 ? at - 1 : 0]; }
  // All three, as {c1, b1, c2, b2, c_J, b_J} (the firmware sends and stores these bytes).
  const Friction* frictions() const { return friction_; }
  void stop();                      // Idle, integrator cleared, duty 0
  void reset_pose(const Pose& p);   // e.g. back to Fig. 22

  // dcount: encoder clock counts since the previous step (sign = direction pin);
  // battery: measured or nominal battery voltage [V].
  LoopOutput step(int16_t dcount1, int16_t dcount2, real battery);

  LoopState state() const { return state_; }
  bool holding() const { return hold_steps_ != 0; }  // in the Hold phase after a trajectory
  ControllerMode mode() const { return mode_; }
  TrajectoryKind kind() const { return traj_.kind(); }
  real rho() const { return rho_; }
  real period() const { return period_; }
  const Limits& limits() const { return this->k().limits; }

 protected:
  real battery_ = 0, per_battery_ = 0;  // last battery voltage seen by step() and 1/it
  // The voltage law's constants: the Params', the period (dt) and the battery (v_limit).
  VoltageCoeffs volt_k_ = {0, 0, 0, 0, 0, 0, 0, 0};

 private:
  real period_ = real(0.05);
  LoopState state_ = LoopState::Idle;
  ControllerMode mode_ = ControllerMode::Paper;
  real rho_ = real(10.0);
  Trajectory traj_;
  Vec2 manual_yd_ = {0, 0};
  bool chassis_ = false;          // Manual of the chassis: y_d from chassis_sp_ each step
  ChassisSetpoint chassis_sp_ = {0, {0, 0}};
  // Steps since the run started: t = steps x period. Not a running sum t += period: in
  // binary32 (the AVR) that rounds to ulp(t) each step, -2.3 % at 5 ms from 34 min on,
  // and stops at 36 h. Wraps after 2^32 steps (248 days at 5 ms).
  uint32_t run_steps_ = 0;
  Pose pose_, ref_pose_;             // th5 in [-pi, pi): the whole turns are counted apart
  int16_t turns_ = 0, ref_turns_ = 0;  // (wraps after 32,767 turns: 11 h at 5 rad/s)
  VoltageLaw volt_;
  // Kept so that a step needs no sin()/cos() for the pose (see advance_carrier).
  SinCos sin_cos_alpha_ = {0, 1}, heading_ = {1, 0}, ref_heading_ = {1, 0};
  Vec2 last_yd_ = {0, 0};    // y_d of the previous step (trapezoid for the reference pose)
  // Constants of the step, computed in set_period() so that step() does not divide.
  real phid_per_count_ = 0;  // 2 pi / (counts_per_turn * ls7184_mode * period) [rad/s]
  real hs_per_sum_ = 0, h_per_diff_ = 0;  // r dt / 4, r dt / (2 l5): (v5, w5) dt / 2 from thd
  // The wheel accelerations commanded for the period now ending (0 from rest): with the
  // new ones they give the mean speed of the coming period (V_emf, see step()).
  Vec2 last_thdd_ = {0, 0};
  real half_dalpha_ = 0;     // half of alpha's change over the last interval (the solve)
  real alpha_in_ = 0;        // measure_alpha's, for the coming step
  bool alpha_given_ = false;
  uint8_t alpha_age_ = 0xFF;        // steps since the last measured alpha (saturates)
  uint8_t alpha_fresh_steps_ = 0;   // kAlphaFreshTime in steps of the period
  bool alpha_refused_ = false;      // alpha_refused()
  real alpha_drift_ = 0;            // half the leaky sum of (measured - eq. 103) changes
  real drift_keep_ = 0;             // 1 - period / kAlphaDriftTime: the leak per step
  InertiaForm gain_;                        // rho I(alpha) (Paper) or I(alpha), per run
  uint16_t hold_steps_ = 0, still_steps_ = 0;  // Hold phase: steps held, steps standing still
  Friction friction_[3] = {{0, 0}, {0, 0}, {0, 0}};  // motor 1, motor 2, the joint

  Status check_gain(ControllerMode mode, real rho) const;
  void begin_run(ControllerMode mode, real rho, LoopState state);
  void set_law(ControllerMode mode, real rho);
};

// Any valid Params, given at construction or by configure() (the host and the tests).
class ControlLoop : public BasicControlLoop<StoredConstants> {
 public:
  ControlLoop() = default;
  // The caller guarantees validate(p) == Status::Ok.
  constexpr explicit ControlLoop(const Params& p) : BasicControlLoop<StoredConstants>(p) {}
  // Refuses bad parameters (see validate) and periods outside [1, 100] ms. On success the
  // loop is Idle (pose kept); on failure nothing changes.
  Status configure(const Params& p, real period_s);
};

// params.h's Params, folded in at compile time (the firmware).
using FixedControlLoop = BasicControlLoop<FixedConstants>;

}  // namespace dwt
