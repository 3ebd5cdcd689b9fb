// One firmware control step as a pure function of encoder counts (report §4).
#include "dwt/control_loop.h"

#include "dwt/validate.h"

namespace dwt {
namespace {
bool period_ok(real period_s) { return period_s >= real(0.001) && period_s <= real(0.1); }

// th5 is integrated in (-pi, pi) with the whole turns counted apart: a float angle that
// grows without bound loses resolution (6e-5 rad at 1,000 rad, 5e-4 rad after 1,000
// turns), and each step adds to it. One correction per step is enough: a step turns the
// carrier by less than pi (|w5| T <= 10 rad/s x 0.1 s). The magnitude test is on the bits
// (abs_below), without a float compare call.
DWT_OUTLINE void wrap_heading(real& th, int16_t& turns) {
  if (abs_below(th, kPi)) return;
  if (__builtin_signbit(th)) {
    th += kTwoPi;
    --turns;
  } else {
    th -= kTwoPi;
    ++turns;
  }
}
// The pose as reported: th5 with its turns (continuous, as the host plots it).
DWT_OUTLINE void report(Pose& out, const Pose& p, int16_t turns) {
  out = p;
  if (turns) out.th5 += kTwoPi * real(turns);
}
}  // namespace

DWT_OUTLINE uint16_t steps_of(real time_s, real period_s) {
  const real n = time_s / period_s + real(0.5);
  return n >= 1 ? uint16_t(n) : uint16_t(1);
}

template <class C>
Status BasicControlLoop<C>::set_period(real period_s) {
  const LoopConstants& k = this->k();
  if (!period_ok(period_s) || k.rad_per_count == 0) return Status::BadPeriod;
  period_ = period_s;
  phid_per_count_ = k.rad_per_count / period_s;
  // Field by field, so that FixedConstants' values fold (a struct copy would read its
  // object, which would then take RAM); v_limit stays (the battery's, set by step()).
  const VoltageCoeffs& c = k.volt;
  volt_k_ = {c.resistance, c.k_emf, c.k_i, c.per_k_tau, c.per_k_i, volt_k_.v_limit, c.i_limit,
             period_s};
  alpha_fresh_steps_ = uint8_t(steps_of(kAlphaFreshTime, period_s));  // <= 250 at 1 ms
  drift_keep_ = 1 - period_s * (1 / kAlphaDriftTime);
  hs_per_sum_ = k.ratios.half_r * real(0.5) * period_s;
  h_per_diff_ = k.ratios.r_over_l5 * real(0.5) * period_s;
  stop();
  return Status::Ok;
}

template <class C>
Status BasicControlLoop<C>::check_gain(ControllerMode mode, real rho) const {
  if (phid_per_count_ == 0) return Status::BadPeriod;  // never configured
  if (static_cast<uint8_t>(mode) >= kControllerModeCount) return Status::BadMode;
  if (!(rho >= kRhoMin) || !(rho * period_ < 1)) return Status::BadGain;
  return Status::Ok;
}

// A run starts from the current pose: the reference pose, its time and the integrator too.
template <class C>
void BasicControlLoop<C>::set_law(ControllerMode mode, real rho) {
  mode_ = mode;
  rho_ = rho;
  gain_.configure(gain_scale(mode, rho));  // K = rho I(alpha) for Paper (eq. 126)
}

template <class C>
void BasicControlLoop<C>::begin_run(ControllerMode mode, real rho, LoopState state) {
  set_law(mode, rho);
  state_ = state;
  chassis_ = false;  // manual_chassis sets it again after this
  hold_steps_ = 0;
  run_steps_ = 0;
  ref_pose_ = pose_;
  ref_turns_ = turns_;
  ref_heading_ = heading_;
  last_yd_ = {0, 0};
  last_thdd_ = {0, 0};
  volt_.reset();
}

template <class C>
Status BasicControlLoop<C>::start(const Trajectory& t, ControllerMode mode, real rho) {
  const Status s = check_gain(mode, rho);
  if (s != Status::Ok) return s;
  if (t.kind() == TrajectoryKind::None) return Status::BadTrajectory;
  traj_ = t;
  begin_run(mode, rho, LoopState::Trajectory);
  return Status::Ok;
}

// A spec that Trajectory refuses gives kind None, which start() refuses (after the gain).
template <class C>
Status BasicControlLoop<C>::start(const TrajectorySpec& spec, ControllerMode mode, real rho) {
  return start(Trajectory(spec), mode, rho);
}

template <class C>
Status BasicControlLoop<C>::start(TrajectoryKind kind, ControllerMode mode, real rho) {
  return start(default_spec(kind), mode, rho);  // an unknown kind gives kind None
}

template <class C>
Status BasicControlLoop<C>::manual(Vec2 yd, ControllerMode mode, real rho) {
  const Status s = check_gain(mode, rho);
  if (s != Status::Ok) return s;
  if (!(abs_of(yd.a) <= this->k().v_max()) || !(abs_of(yd.b) <= this->k().w_max()))
    return Status::BadReference;
  if (state_ != LoopState::Manual) begin_run(mode, rho, LoopState::Manual);
  else if (mode != mode_ || rho != rho_) set_law(mode, rho);
  manual_yd_ = yd;
  chassis_ = false;
  return Status::Ok;
}

template <class C>
Status BasicControlLoop<C>::manual_chassis(Vec2 chassis, ControllerMode mode, real rho) {
  const Status s = check_gain(mode, rho);
  if (s != Status::Ok) return s;
  // Reversing (v6 < 0) only with alpha measured: dead-reckoned from the counts, its
  // estimate's error would grow at |v5| / l0 (eq. 103), as alpha itself would jackknife.
  // carrier_reference's law cancels the v5 term with the alpha it is given, so with the
  // true alpha, alpha settles on alpha_d either way (report §5: the encoder on alpha).
  const real v_max = this->k().v_max();
  const real inv_l0 = this->k().ratios.inv_l0;
  if (!(abs_of(chassis.a) <= v_max) || !(abs_of(chassis.b) <= v_max * inv_l0) ||
      (negative(chassis.a) && !alpha_sensed()))
    return Status::BadReference;
  if (state_ != LoopState::Manual) begin_run(mode, rho, LoopState::Manual);
  else if (mode != mode_ || rho != rho_) set_law(mode, rho);
  chassis_sp_ = chassis_setpoint(1 / inv_l0, chassis, v_max);
  chassis_ = true;
  return Status::Ok;
}

bool friction_ok_at(uint8_t at, const Friction& f) {
  return at == kJointFriction ? joint_friction_ok(f) : (at == 1 || at == 2) && friction_ok(f);
}

template <class C>
Status BasicControlLoop<C>::set_friction(uint8_t at, const Friction& f) {
  if (!friction_ok_at(at, f)) return Status::BadFriction;
  friction_[at - 1] = f;
  return Status::Ok;
}

template <class C>
void BasicControlLoop<C>::stop() {
  state_ = LoopState::Idle;
  hold_steps_ = 0;
  manual_yd_ = {0, 0};
  chassis_ = false;
  last_yd_ = {0, 0};
  last_thdd_ = {0, 0};
  volt_.reset();
}

template <class C>
void BasicControlLoop<C>::reset_pose(const Pose& p) {
  pose_ = ref_pose_ = p;
  turns_ = 0;
  // Bounded: an infinite th5 stays as it is (and a NaN one fails abs_below at once).
  for (int16_t i = 0; i < 32767 && pose_.th5 == pose_.th5 && !abs_below(pose_.th5, kPi); ++i)
    wrap_heading(pose_.th5, turns_);
  ref_pose_.th5 = pose_.th5;
  ref_turns_ = turns_;
  sin_cos_alpha_ = sincos_fast(p.alpha);
  half_dalpha_ = 0;
  heading_ = ref_heading_ = sincos_fast(p.th5);
}

template <class C>
LoopOutput BasicControlLoop<C>::step(int16_t dcount1, int16_t dcount2, real battery) {
  const LoopConstants& k = this->k();
  const Limits& lim = k.limits;
  LoopOutput o = {};

  // Measurement: counts -> rotor speeds -> wheel rates (eqs. 41, 72 solved together,
  // model-facts.md; the gearhead is in rotor_map_). The counts are the rotor speeds' mean
  // over the interval, and those are affine in sin(alpha), so the solve takes the mean of
  // sin(alpha) over the interval: sin(alpha + dalpha / 2) ~ s + c dalpha / 2, with dalpha
  // predicted by the previous interval's. With the sin(alpha) of the interval's start, a
  // robot whose alpha settles fast (0.1 rad a period) drifts ~0.03 rad of heading a second.
  // A measured alpha (measure_alpha) gives the interval's change itself. While the loop
  // drives, that change is checked against eq. 103's when the last reading is recent
  // (alpha_sensed()); the first one after a gap is taken as it is, and so is every one
  // while Idle (the motors off: a hand may turn the carrier, as dwt alpha's check asks).
  bool measured = alpha_given_ && !alpha_refused_;
  alpha_given_ = false;
  const bool checked = measured && alpha_sensed() && state_ != LoopState::Idle;
  if (measured) {
    half_dalpha_ = real(0.5) * (alpha_in_ - pose_.alpha);
    alpha_age_ = 0;
  } else if (alpha_age_ != 0xFF) {
    ++alpha_age_;
  }
  o.phid = {phid_per_count_ * dcount1, phid_per_count_ * dcount2};
  o.thd = k.rotor_map.wheel_rates(sin_cos_alpha_.s + sin_cos_alpha_.c * half_dalpha_, o.phid);

  // Dead reckoning (eqs. 9, 103) over the interval just measured, with dt / 2 folded into
  // the output map: hs = v5 dt / 2, h = w5 dt / 2. advance_alpha's second-order step
  // alpha += f dt (1 - q dt cos(alpha) / 2), f = w5 - q sin(alpha), q = v5 / l0, is
  // 2 (h - hq sin(alpha)) (1 - hq cos(alpha)) with hq = q dt / 2; then advance_carrier.
  {
    const real hs = hs_per_sum_ * (o.thd.a + o.thd.b);
    const real h = h_per_diff_ * (o.thd.b - o.thd.a);
    // eq. 103's half change, for the dead reckoning or to check a measured one against.
    const real hq = k.ratios.inv_l0 * hs;
    const real g = h - hq * sin_cos_alpha_.s;
    const real reckoned = g * (1 - hq * sin_cos_alpha_.c);
    if (checked) {
      alpha_drift_ = drift_keep_ * alpha_drift_ + (half_dalpha_ - reckoned);
      if (abs_above(alpha_drift_, real(0.5) * kAlphaDriftLimit)) {
        alpha_refused_ = true;  // this reading too: the step dead-reckons
        alpha_age_ = 0xFF;
        measured = false;
      }
    } else if (measured) {
      alpha_drift_ = 0;  // a first reading: the sum starts from it
    }
    if (!measured) half_dalpha_ = reckoned;  // a measured alpha gave half_dalpha_ above
    pose_.alpha = measured ? alpha_in_ : pose_.alpha + (half_dalpha_ + half_dalpha_);
    sin_cos_alpha_ = sincos_fast(pose_.alpha);
    carrier_step(pose_, heading_, hs, h, true);
    wrap_heading(pose_.th5, turns_);
  }
  report(o.pose, pose_, turns_);
  report(o.ref_pose, ref_pose_, ref_turns_);
  const real t = real(run_steps_) * period_;  // exact to the product's rounding
  o.t = t;
  if (state_ == LoopState::Idle) return o;  // motors off: no reference, torques, volts, duty

  // Reference: the trajectory, then y_d = 0 in the Hold phase until the robot stands still.
  if (state_ == LoopState::Trajectory) {
    if (hold_steps_ != 0 || abs_above(t, traj_.duration())) {  // t >= 0
      if (hold_steps_++ == 0) still_steps_ = 0;
      if (abs_below(o.thd.a, kHoldStillRate) && abs_below(o.thd.b, kHoldStillRate))
        ++still_steps_;
      else
        still_steps_ = 0;
      // The two step counts from the period when asked (a division each, once a step of
      // the Hold phase only, rather than 4 bytes of RAM).
      if (still_steps_ >= steps_of(kHoldStillTime, period_) ||
          hold_steps_ > steps_of(kHoldMaxTime, period_)) {
        stop();
        o.finished = true;
        return o;
      }
    } else {
      o.ref = traj_.at(t, mode_ != ControllerMode::Paper);
    }
  } else if (chassis_) {
    if (negative(chassis_sp_.v5) && !alpha_sensed()) {
      stop();  // reversing on a dead-reckoned alpha would jackknife (manual_chassis)
      o.alpha_lost = true;
      return o;
    }
    o.ref.yd = carrier_reference(chassis_sp_, k.ratios.inv_l0, sin_cos_alpha_,
                                 kChassisGain * rho_);
  } else {
    o.ref.yd = manual_yd_;
  }
  // The reference pose follows y_d by the trapezoid of the last two samples: their sum
  // held for half a period is their mean held for a period (carrier_step takes half of
  // that travel). Nothing to do once both are zero, as in the Hold phase.
  const Vec2 yd_sum = last_yd_ + o.ref.yd;
  if (nonzero(yd_sum.a) || nonzero(yd_sum.b)) {
    const real quarter_period = real(0.25) * period_;  // a multiply, not 4 bytes of RAM
    carrier_step(ref_pose_, ref_heading_, quarter_period * yd_sum.a,
                 quarter_period * yd_sum.b, false);
  }
  wrap_heading(ref_pose_.th5, ref_turns_);
  last_yd_ = o.ref.yd;
  report(o.ref_pose, ref_pose_, ref_turns_);

  // Torque law -> motor shaft torques (eqs. 91-92, or by virtual work) -> rotor torques.
  const bool torque_saturated =
      torque_law(lim, k.ratios, mode_, gain_, rho_, sin_cos_alpha_, o.thd, o.ref, o.cmd);
  // The joint's friction compensation (control.h; 0 unless set) is a wheel torque on top.
  const Vec2 tau =
      o.cmd.tau + joint_compensation(k.ratios, friction_[2], sin_cos_alpha_.s, o.cmd.xd);
  o.tau_rotor = k.virtual_work
                    ? k.rotor_map.torques_for(sin_cos_alpha_.s, tau)
                    : Vec2{k.rotor_per_wheel_torque.a * tau.a, k.rotor_per_wheel_torque.b * tau.b};

  // Voltage law (eqs. 133-136) against the rotor speeds the desired wheel rates need; V_f
  // holds while the torque is saturated (no wind-up on the step input).
  // Its constants and duty_from_voltage's 1/battery are kept between steps (the battery
  // voltage rarely changes and a division costs ~500 cycles on the AVR).
  if (battery != battery_) {
    battery_ = battery;
    per_battery_ = battery > 0 ? 1 / battery : 0;
    volt_k_.v_limit = v_limit_of(lim, battery);
  }
  const Vec2 phid_desired = k.rotor_map.motor_speeds(sin_cos_alpha_.s, o.cmd.xd);
  // V_emf for the coming period (eq. 134 with the speed it will have): the measured speeds
  // are the mean of the period just past; with the acceleration of each period held, the
  // speed now is that mean + T/2 the last period's acceleration, and the coming period's
  // mean is that + T/2 the new one. Without it the back-EMF lags by a period: the motor
  // current then opposes every change of speed, like an extra inertia of K^2 G^2 T / R
  // per wheel (about 4e-4 kg m^2 at 50 ms, more than the planet-carrier's own turning
  // inertia). Carrying the new acceleration a whole period instead would overshoot where
  // it starts (from rest: +11 % torque over the first period of the step input).
  const Vec2 phid_next = k.rotor_map.motor_speeds(
      sin_cos_alpha_.s, o.thd + (real(0.5) * period_) * (last_thdd_ + o.cmd.thdd));
  last_thdd_ = o.cmd.thdd;
  // The motors' friction compensation (control.h) at the desired rotor speeds; 0 unless set.
  const Vec2 tau_f = {friction_torque(friction_[0], phid_desired.a),
                      friction_torque(friction_[1], phid_desired.b)};
  o.volts = volt_.step(volt_k_, o.tau_rotor, tau_f, phid_next, o.phid, phid_desired,
                       torque_saturated);
  o.duty = {clamp_abs(per_battery_ * o.volts.v.a, lim.pwm),
            clamp_abs(per_battery_ * o.volts.v.b, lim.pwm)};
  ++run_steps_;
  return o;
}

Status ControlLoop::configure(const Params& p, real period_s) {
  const Status s = validate(p);
  if (s != Status::Ok) return s;
  if (!period_ok(period_s)) return Status::BadPeriod;
  k_ = LoopConstants(p);
  volt_k_.v_limit = v_limit_of(p.limits, battery_);  // step() sets it when the battery changes
  return set_period(period_s);
}


template class BasicControlLoop<StoredConstants>;
template class BasicControlLoop<FixedConstants>;

}  // namespace dwt
