// The robot around the firmware: two DRV8801s feed two motors, whose gearhead torques
// drive the DWT and the robot through lib/dwt's full dynamics (report §2.2, eq. 105),
// stepped by a simavr cycle timer at --plant-hz. Each step also produces the encoder
// pulses (LS7184) for the interval it covers and the VPROPI voltages for the ADC.
//
// Causality: the step that runs at cycle c0 reads the PWM registers as they are at c0
// (a zero-order hold over 1/plant_hz, 100 us at 10 kHz, i.e. 2000 control-loop cycles
// shorter than the 50 ms period), advances the robot to c1 = c0 + step and schedules
// the encoder edges at their interpolated cycles inside [c0, c1], i.e. in the future.
#pragma once
#include <stdint.h>

#include <cstdio>
#include <string>

#include "adc_hold.h"
#include "backlash.h"
#include "board.h"
#include "drv8801.h"
#include "dwt/dynamics.h"
#include "dwt/params.h"
#include "ls7184.h"
#include "motor.h"
#include "probes.h"

namespace sim {

struct PlantOptions {
  double hz = 10000;
  int stall_wheel = 0;  // 1 or 2: that wheel's rate is held at 0 from stall_at
  double stall_at = 0;
  std::string trace_csv;  // optional: robot state at trace_hz
  double trace_hz = 100;
  int cut_sense = 0;  // 1 or 2: that motor's VPROPI is not wired to its ADC input (reads 0)
  // VPROPI as |i| at every instant (default), or as duty x |i| (`filtered`): the SENSE
  // resistor carries the current during the PWM on-time only, and an RC filter on VPROPI
  // (the datasheet's) averages it.
  bool sense_filtered = false;
  double backlash = 0;  // free play at each gearhead output [rad]; 0 = rigid (backlash.h)
  double inertia_scale = 1;  // the robot's I(alpha) and C x this (dwt::plant_step)
  // The motors' torques reach the wheels by virtual work (dwt::wheel_torques_virtual_work:
  // M(alpha)^T, the alpha_dot terms of eqs. 41 and 72 included) instead of eqs. 91-92,
  // which the controller assumes: a robot that obeys the energy balance.
  bool virtual_work = false;
  // Friction at the alpha joint and the wheel axles (dwt::plant_step; none by default).
  dwt::PlantFriction friction;
};

// What the backlash did over the run (summary): per motor the Backlash's own figures,
// per wheel the encoder-implied wheel angle minus the true one, e = integral of
// wheel_rates(alpha, dg/dt) (what the firmware would get integrating its counts at the
// true alpha), as its largest |e| and its span (max - min; independent of where in the
// play the run started).
struct BacklashFigures {
  double max_abs[2] = {0, 0}, lo[2] = {0, 0}, hi[2] = {0, 0};
};

class Plant {
 public:
  Plant(Board& b, const dwt::Params& p, const PlantOptions& o, Ls7184* enc1, Ls7184* enc2);
  ~Plant();
  void start();
  // For the trace: control steps the firmware has completed (GPIOR0 markers seen).
  void set_step_counter(const Stats* s) { fw_steps_ = s; }

  const dwt::PlantState& state() const { return s_; }
  const MotorState& motor(int k) const { return k == 0 ? m1_ : m2_; }
  Drv8801& driver(int k) { return k == 0 ? d1_ : d2_; }
  uint64_t steps() const { return steps_; }
  double max_abs_current(int k) const { return k == 0 ? imax1_ : imax2_; }
  bool stalled() const { return stalled_; }
  double energy_in() const { return energy_in_; }  // electrical energy drawn [J]
  const Backlash& backlash(int k) const { return k == 0 ? bl1_ : bl2_; }
  double inertia_scale() const { return o_.inertia_scale; }
  bool virtual_work() const { return o_.virtual_work; }
  const dwt::PlantFriction& friction() const { return o_.friction; }
  double wheel_radius() const { return p_.geometry.r; }  // [m], the robot's
  const BacklashFigures& wheel_error() const { return werr_; }

 private:
  static avr_cycle_count_t on_step(avr_t* avr, avr_cycle_count_t when, void* param);
  void step(uint64_t c0);
  void sense(const MotorState& m, double duty, int adc_channel);
  void trace(double t);
  void track_wheel_error(double gap1_before, double gap2_before);

  Board& b_;
  dwt::Params p_;
  PlantOptions o_;
  Ls7184 *enc1_, *enc2_;
  Motor motor_;
  Drv8801 d1_, d2_;
  dwt::PlantState s_;
  MotorState m1_, m2_;
  dwt::Vec2 tau_ = {0, 0};  // the wheel torques of the last step (trace)
  Backlash bl1_, bl2_;
  dwt::Vec2 werr_now_ = {0, 0};  // e, see BacklashFigures
  BacklashFigures werr_;
  uint64_t period_cycles_;
  uint64_t next_ = 0;
  double phi1_ = 0, phi2_ = 0;          // rotor angles [rad]
  double prev_phid1_ = 0, prev_phid2_ = 0;
  uint64_t steps_ = 0;
  bool stalled_ = false;
  double imax1_ = 0, imax2_ = 0, energy_in_ = 0;
  std::FILE* trace_ = nullptr;
  uint64_t trace_every_ = 0;
  int last_sense_mv_[2] = {-1, -1};
  AdcHold adc_;  // VPROPI reaches simavr's ADC through the sample-and-hold
  const Stats* fw_steps_ = nullptr;
};

}  // namespace sim
