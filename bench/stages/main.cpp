// Cycles of the control step's library stages on the Uno, each timed alone.
//
// Built by `pio run -e bench_stages` (platformio.ini: the firmware's own flags), run in
// simavr by host/tests_hil/bench_stages.py (`make bench-stages`); flashed on a real Uno
// it does the same: send any byte at 500000 baud, 8N1, and it prints its lines.
//
// For each reference input and controller mode, the firmware's loop (FixedControlLoop),
// with friction compensation set for both motors and the joint, runs the input at 50 ms
// on a robot that follows the desired wheel rates exactly (each
// step's counts are the rotor turns those rates give over the period). Every step is timed
// whole, then each stage it ran is timed again alone, on the inputs the step gave it.
// Timer1 counts the CPU clock; nothing else runs (no interrupt is enabled), so a figure is
// the stage's own cycles, the call to it included, less the timing's own overhead.
//
// Output: `stages <name> ...`, then one line per step, `<kind> <mode> <cycles> ...` (one
// figure per stage, in that order), then `end`. kind and mode are TrajectoryKind and
// ControllerMode numbers.
#include <avr/io.h>
#include <dwt/control_loop.h>
#include <polled_uart.h>

namespace {
using namespace dwt;
using polled_uart::put;

constexpr uint16_t kPeriodUs = 50000;
constexpr real kPeriod = real(kPeriodUs * 1e-6);
constexpr uint16_t kMaxSteps = 400;  // 20 s: every input ends (Hold phase included) well before

const LoopConstants& k() { return FixedConstants::k(); }

// ---- timing ----
// Each stage is a noinline function of the globals below. It starts and ends with a
// volatile access, so the compiler keeps its work between the two reads of TCNT1.
volatile uint8_t g_fence;
uint16_t g_overhead = 0;

template <class F>
uint16_t cycles_of(F f) {
  TCNT1 = 0;
  f();
  const uint16_t c = TCNT1;
  return uint16_t(c - g_overhead);
}
__attribute__((noinline)) void nothing() { g_fence = 0; }

// The stages' inputs and outputs, from the step being replayed.
FixedControlLoop g_loop;
LoopOutput g_out;
int16_t g_dcount1, g_dcount2;
Trajectory g_traj;
Reference g_ref;
TorqueCommand g_cmd;
InertiaForm g_gain;
SinCos g_sa;
Vec2 g_v;
real g_t, g_angle;
bool g_derivative;
ControllerMode g_mode;
real g_rho;
VoltageLaw g_volt;
VoltageCoeffs g_coeffs;
VoltageTerms g_terms;
Pose g_pose;
SinCos g_heading;
// Friction compensation set (the costlier case): the motors' within friction_ok's ranges,
// the joint's the values the HIL tests give the simulated joint.
const Friction kFriction = {real(0.002), real(2e-6)};
const Friction kJointFriction = {real(0.005), real(0.02)};

__attribute__((noinline)) void do_step() {
  g_fence = 0;
  g_out = g_loop.step(g_dcount1, g_dcount2, real(22.2));
  g_fence = 0;
}
__attribute__((noinline)) void do_trajectory() {
  g_fence = 0;
  g_ref = g_traj.at(g_t, g_derivative);
  g_fence = 0;
}
__attribute__((noinline)) void do_torque_law() {
  g_fence = 0;
  torque_law(k().limits, k().ratios, g_mode, g_gain, g_rho, g_sa, g_out.thd, g_out.ref, g_cmd);
  g_fence = 0;
}
__attribute__((noinline)) void do_wheel_rates() {
  g_fence = 0;
  g_v = k().rotor_map.wheel_rates(g_sa.s, g_out.phid);
  g_fence = 0;
}
__attribute__((noinline)) void do_motor_speeds() {
  g_fence = 0;
  g_v = k().rotor_map.motor_speeds(g_sa.s, g_out.cmd.xd);
  g_fence = 0;
}
__attribute__((noinline)) void do_carrier_step() {
  g_fence = 0;
  // hs = v5 dt / 2 and h = w5 dt / 2, as the loop's dead reckoning gives them.
  const real half_dt = real(0.5) * kPeriod;
  carrier_step(g_pose, g_heading, half_dt * k().ratios.half_r * (g_out.thd.a + g_out.thd.b),
               half_dt * k().ratios.r_over_l5 * (g_out.thd.b - g_out.thd.a), true);
  g_fence = 0;
}
__attribute__((noinline)) void do_sincos() {
  g_fence = 0;
  g_sa = sincos_table(g_angle);
  g_fence = 0;
}
__attribute__((noinline)) void do_voltage_law() {
  g_fence = 0;
  const Vec2 tau_f = {friction_torque(kFriction, g_v.a), friction_torque(kFriction, g_v.b)};
  g_terms = g_volt.step(g_coeffs, g_out.tau_rotor, tau_f, g_out.phid, g_out.phid, g_v, false);
  g_fence = 0;
}

// ---- one run ----
enum Stage : uint8_t {
  kLoopStep, kTrajectoryAt, kTorqueLaw, kWheelRates, kMotorSpeeds, kCarrierStep, kSinCos,
  kVoltageLaw, kStages
};
const char* const kNames[kStages] = {"loop_step",    "trajectory_at", "torque_law",
                                     "wheel_rates",  "motor_speeds",  "carrier_step",
                                     "sincos_table", "voltage_law"};
uint16_t g_cycles[kStages];

// Rotor turns the desired wheel rates give over a period, in whole counts; the fraction
// is carried to the next step, as a real encoder's would be.
struct Counter {
  real carry = 0;
  int16_t counts(real phid) {
    const real c = phid * kPeriod / k().rad_per_count + carry;
    const int16_t n = int16_t(c >= 0 ? c + real(0.5) : c - real(0.5));
    carry = c - real(n);
    return n;
  }
};

void run(TrajectoryKind kind, ControllerMode mode) {
  const real rho = kind == TrajectoryKind::Step ? real(2.78) : real(10);
  g_loop.reset_pose(Pose());
  g_loop.set_period(kPeriod);
  g_loop.set_friction(1, kFriction);
  g_loop.set_friction(2, kFriction);
  g_loop.set_friction(dwt::kJointFriction, kJointFriction);
  g_loop.start(kind, mode, rho);
  g_traj = Trajectory(default_spec(kind));
  g_mode = mode;
  g_rho = rho;
  g_gain.configure(gain_scale(mode, rho));
  g_volt.reset();
  g_coeffs = {k().volt.resistance, k().volt.k_emf, k().volt.k_i, k().volt.per_k_tau,
              k().volt.per_k_i,   real(21),        k().volt.i_limit, kPeriod};
  Counter c1, c2;
  Vec2 phid_next = {0, 0};
  for (uint16_t n = 0; n < kMaxSteps; ++n) {
    g_dcount1 = c1.counts(phid_next.a);
    g_dcount2 = c2.counts(phid_next.b);
    g_cycles[kLoopStep] = cycles_of(do_step);
    if (g_loop.state() != LoopState::Trajectory) break;  // Idle: the run ended this step
    g_t = g_out.t;
    g_derivative = mode != ControllerMode::Paper;
    // The Hold phase after the input evaluates no trajectory.
    g_cycles[kTrajectoryAt] = g_loop.holding() ? 0 : cycles_of(do_trajectory);
    g_sa = sincos_table(g_out.pose.alpha);
    g_cycles[kTorqueLaw] = cycles_of(do_torque_law);
    g_cycles[kWheelRates] = cycles_of(do_wheel_rates);
    g_cycles[kMotorSpeeds] = cycles_of(do_motor_speeds);
    g_pose = g_out.pose;
    g_heading = sincos_table(g_pose.th5);
    g_cycles[kCarrierStep] = cycles_of(do_carrier_step);
    g_angle = g_out.pose.th5;
    g_cycles[kSinCos] = cycles_of(do_sincos);
    g_sa = sincos_table(g_out.pose.alpha);
    g_cycles[kVoltageLaw] = cycles_of(do_voltage_law);
    // The robot follows: next period's rotor speeds are those of the desired wheel rates.
    phid_next = k().rotor_map.motor_speeds(g_sa.s, g_out.cmd.xd);
    put(uint32_t(kind));
    put(' ');
    put(uint32_t(mode));
    for (uint8_t s = 0; s < kStages; ++s) {
      put(' ');
      put(uint32_t(g_cycles[s]));
    }
    put('\n');
  }
}
}  // namespace

int main() {
  polled_uart::init();
  TCCR1A = 0;
  TCCR1B = _BV(CS10);  // the CPU clock, no prescaler: 4.1 ms before TCNT1 wraps
  g_overhead = cycles_of(nothing);
  polled_uart::wait_for_host();
  put("stages");
  for (uint8_t s = 0; s < kStages; ++s) {
    put(' ');
    put(kNames[s]);
  }
  put('\n');
  for (uint8_t kind = 1; kind < kTrajectoryCount; ++kind)
    for (uint8_t mode = 0; mode < kControllerModeCount; ++mode)
      run(TrajectoryKind(kind), ControllerMode(mode));
  put("end\n");
  for (;;) {
  }
}
