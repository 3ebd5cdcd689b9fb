#include "plant.h"

#include <cmath>

#include "dwt/kinematics.h"

namespace sim {

Plant::Plant(Board& b, const dwt::Params& p, const PlantOptions& o, Ls7184* enc1,
             Ls7184* enc2)
    : b_(b), p_(p), o_(o), enc1_(enc1), enc2_(enc2),
      motor_(p.motor, p.gears.gearhead),
      d1_(b, pins::kMotor1Enable, pins::kMotor1Phase, pins::kMotorSleep, 'A'),
      d2_(b, pins::kMotor2Enable, pins::kMotor2Phase, pins::kMotorSleep, 'B'),
      bl1_(o.backlash, p.gears.gearhead), bl2_(o.backlash, p.gears.gearhead), adc_(b) {
  period_cycles_ = uint64_t(std::llround(b.freq() / o.hz));
  if (period_cycles_ < 1) period_cycles_ = 1;
}

Plant::~Plant() {
  if (trace_) std::fclose(trace_);
}

void Plant::start() {
  adc_.start();
  if (!o_.trace_csv.empty()) {
    trace_ = std::fopen(o_.trace_csv.c_str(), "w");
    if (trace_) {
      std::fprintf(trace_,
                   "t_s,thd1_radps,thd2_radps,x5_m,y5_m,th5_rad,alpha_rad,tau1_Nm,tau2_Nm,"
                   "v1_V,v2_V,i1_A,i2_A,duty1,duty2,phid1_radps,phid2_radps,fw_steps,gap1_rad,"
                   "gap2_rad\n");
      trace_every_ = std::max<uint64_t>(1, uint64_t(std::llround(o_.hz / o_.trace_hz)));
    }
  }
  next_ = b_.cycle() + period_cycles_;
  b_.at(next_, on_step, this);
  // The plant does not reset with the AVR: after a watchdog reset the robot keeps rolling.
  b_.rearm.push_back([this] {
    last_sense_mv_[0] = last_sense_mv_[1] = -1;  // the ADC forgot its inputs
    next_ = b_.cycle() + period_cycles_;
    b_.at(next_, on_step, this);
  });
}

avr_cycle_count_t Plant::on_step(avr_t*, avr_cycle_count_t when, void* param) {
  Plant& p = *static_cast<Plant*>(param);
  const uint64_t c0 = p.b_.abs(when);
  p.step(c0);
  p.next_ = c0 + p.period_cycles_;
  return p.b_.rel(p.next_);
}

void Plant::sense(const MotorState& m, double duty, int ch) {
  // VPROPI gives the current's magnitude only (report §4: no sign). By default modelled as
  // the motor current's magnitude at every instant. A real DRV8801's SENSE resistor
  // carries the current only during the PWM on-time (slow decay recirculates through the
  // low-side FETs, both on SENSE), so behind the datasheet's RC filter the reading is
  // duty x |i| (--sense-model filtered); without a filter it depends on where in the PWM
  // period the ADC samples, which is not modelled. Which one the report's shield gives
  // has not been measured.
  const double amps = std::fabs(m.amps) * (o_.sense_filtered ? std::fabs(duty) : 1.0);
  int mv = int(std::lround(amps * pins::kSenseVoltsPerAmp * 1000.0));
  if (mv > 5000) mv = 5000;  // clamps at the ADC's AVcc reference
  if (o_.cut_sense == (ch == pins::kMotor1SenseAdc ? 1 : 2)) mv = 0;  // a wiring fault
  if (mv == last_sense_mv_[ch == pins::kMotor1SenseAdc ? 0 : 1]) return;
  last_sense_mv_[ch == pins::kMotor1SenseAdc ? 0 : 1] = mv;
  adc_.set_input(ch, uint32_t(mv));
}

void Plant::step(uint64_t c0) {
  const double dt = double(period_cycles_) / b_.freq();
  const uint64_t c1 = c0 + period_cycles_;
  const double t0 = double(c0) / b_.freq();

  if (o_.stall_wheel && !stalled_ && t0 >= o_.stall_at) {
    stalled_ = true;
  }

  const DriveOutput o1 = d1_.read(p_.motor.battery), o2 = d2_.read(p_.motor.battery);
  const dwt::Vec2 thd0 = {s_.thd1, s_.thd2};
  const dwt::Vec2 wm0 = dwt::motor_speeds(p_, std::sin(s_.alpha), thd0);
  const double G = p_.gears.gearhead;
  // The rotor speeds the wheels imply; a rotor free in its backlash runs at its own.
  const double load1 = G * wm0.a, load2 = G * wm0.b;
  const double phid1 = bl1_.rotor_speed(load1), phid2 = bl2_.rotor_speed(load2);
  m1_ = motor_.evaluate(o1.volts, o1.connected, phid1);
  m2_ = motor_.evaluate(o2.volts, o2.connected, phid2);
  // Optional extra rotor inertia (params.h: already inside I(alpha) by default, so 0):
  // applied as a reaction torque from the previous step's rotor acceleration. Valid
  // while J_rotor * G^2 stays well below I(alpha); explicit, so keep it small.
  double tr1 = m1_.rotor_torque, tr2 = m2_.rotor_torque;
  if (p_.motor.rotor_inertia > 0) {
    tr1 -= p_.motor.rotor_inertia * (phid1 - prev_phid1_) / dt;
    tr2 -= p_.motor.rotor_inertia * (phid2 - prev_phid2_) / dt;
  }
  prev_phid1_ = phid1;
  prev_phid2_ = phid2;
  // A motor off its faces (or leaving one now) drives nothing this step; an impact
  // later in the step takes effect from the next one (at most one step's torque lost).
  if (!bl1_.transmits(m1_.rotor_torque, load1)) tr1 = 0;
  if (!bl2_.transmits(m2_.rotor_torque, load2)) tr2 = 0;
  tau_ = o_.virtual_work ? dwt::wheel_torques_virtual_work(p_, std::sin(s_.alpha), {tr1 * G, tr2 * G})
                         : dwt::wheel_torques(p_.gears, {tr1 * G, tr2 * G});  // eqs. 91-92

  if (stalled_) {
    // A blocked wheel: its rate is 0 from the stall on and the other wheel moves under
    // the constraint (plant_step's `blocked`); the motor on the blocked one then only
    // sees alpha_dot, and its current climbs to the stall value the firmware sees.
    (o_.stall_wheel == 1 ? s_.thd1 : s_.thd2) = 0;
  }
  dwt::plant_step(p_.geometry, dwt::Dynamics::Full, s_, tau_, dt,
                  stalled_ ? uint8_t(o_.stall_wheel) : uint8_t(0), o_.inertia_scale, o_.friction);

  const dwt::Vec2 wm1 = dwt::motor_speeds(p_, std::sin(s_.alpha), {s_.thd1, s_.thd2});
  // Rotor angles: in contact the trapezoid of the rotor speed at both ends of the step;
  // free, the rotor's own motion (backlash.cpp).
  const double a1 = phi1_, a2 = phi2_;
  const double g1 = bl1_.gap(), g2 = bl2_.gap();
  phi1_ += bl1_.advance(motor_, o1.volts, o1.connected, load1, G * wm1.a, dt);
  phi2_ += bl2_.advance(motor_, o2.volts, o2.connected, load2, G * wm1.b, dt);
  if (bl1_.enabled()) track_wheel_error(g1, g2);
  if (enc1_) enc1_->advance(a1, phi1_, c0, c1);
  if (enc2_) enc2_->advance(a2, phi2_, c0, c1);

  sense(m1_, o1.duty, pins::kMotor1SenseAdc);
  sense(m2_, o2.duty, pins::kMotor2SenseAdc);
  imax1_ = std::max(imax1_, std::fabs(m1_.amps));
  imax2_ = std::max(imax2_, std::fabs(m2_.amps));
  energy_in_ += (m1_.volts * m1_.amps + m2_.volts * m2_.amps) * dt;

  if (trace_ && steps_ % trace_every_ == 0) trace(t0);
  steps_++;
}

void Plant::track_wheel_error(double gap1_before, double gap2_before) {
  // The encoders read the rotors, the rotors run ahead of the wheels by the gap: the
  // encoder-implied wheel rates exceed the true ones by wheel_rates(alpha, dg/dt)
  // (wheel_rates is linear in the motor speeds), integrated here step by step.
  const dwt::Vec2 de = dwt::wheel_rates(p_, std::sin(s_.alpha),
                                        {bl1_.gap() - gap1_before, bl2_.gap() - gap2_before});
  werr_now_ = {werr_now_.a + de.a, werr_now_.b + de.b};
  const double e[2] = {werr_now_.a, werr_now_.b};
  for (int k = 0; k < 2; k++) {
    werr_.max_abs[k] = std::max(werr_.max_abs[k], std::fabs(e[k]));
    werr_.lo[k] = std::min(werr_.lo[k], e[k]);
    werr_.hi[k] = std::max(werr_.hi[k], e[k]);
  }
}

void Plant::trace(double t) {
  // tau_: what reached the wheels (0 from a motor free in its play).
  std::fprintf(trace_, "%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.4f,%.4f,%.5f,%.5f,%.4f,%.4f,%.4f,%.4f,%zu,%.7f,%.7f\n",
               t, s_.thd1, s_.thd2, s_.x5, s_.y5, s_.th5, s_.alpha, tau_.a, tau_.b, m1_.volts,
               m2_.volts, m1_.amps, m2_.amps, d1_.read(p_.motor.battery).duty,
               d2_.read(p_.motor.battery).duty, m1_.rotor_speed, m2_.rotor_speed,
               fw_steps_ ? size_t(fw_steps_->count()) : size_t(0), bl1_.gap(), bl2_.gap());
}

}  // namespace sim
