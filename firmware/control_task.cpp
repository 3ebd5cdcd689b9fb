#include "control_task.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <dwt/control_loop.h>
#include <dwt/feedback_monitor.h>
#include <dwt/link.h>
#include <dwt/validate.h>
#include <stddef.h>
#include <string.h>

#include <new>

#include <dwt/alpha_sensor.h>

#include "as5047.h"
#include "atomic.h"
#include "commands.h"
#include "encoders.h"
#include "motor_driver.h"
#include "pins.h"
#include "telemetry.h"
#include "time_base.h"

namespace control_task {
namespace {
using namespace dwt::link;

// The block copies in fill() rely on these layouts.
static_assert(offsetof(Telemetry, w5_ref) == offsetof(Telemetry, v5_ref) + 4 &&
                  offsetof(Telemetry, thd2_ref) == offsetof(Telemetry, thd1_ref) + 4 &&
                  offsetof(Telemetry, thd2) == offsetof(Telemetry, thd1) + 4 &&
                  offsetof(Telemetry, y5_ref) == offsetof(Telemetry, x5_ref) + 4 &&
                  offsetof(Telemetry, alpha) == offsetof(Telemetry, x5) + 12 &&
                  offsetof(Telemetry, tau2) == offsetof(Telemetry, tau1) + 4,
              "Telemetry float pairs");
static_assert(offsetof(Telemetry, vf2_mV) == offsetof(Telemetry, vtau1_mV) + 10 &&
                  offsetof(dwt::VoltageTerms, v_f) == offsetof(dwt::VoltageTerms, v_tau) + 16,
              "voltage terms in order");
static_assert(offsetof(dwt::Pose, y5) == 4 && offsetof(dwt::Pose, th5) == 8 &&
                  offsetof(dwt::Pose, alpha) == 12 && sizeof(dwt::Vec2) == 8,
              "Pose and Vec2 layouts");

// The report's defaults (params.h), checked by the compiler; the loop's constants are
// folded from them, so the firmware carries no code that validates or derives them.
// Battery: there is no sense pin, so the nominal 22.2 V is used.
// params.h's Params, as the loop's constants are (dwt::FixedConstants: folded into the code).
constexpr dwt::Params kParams{};
static_assert(dwt::validate(kParams) == dwt::Status::Ok, "the default Params are valid");
// The loop in .bss, constructed by init() before anything uses it: a FixedControlLoop
// global is constant-initialized, which put it in .data, whose 300-byte image took as much
// flash; zeroing it at boot and storing its few nonzero defaults takes less code.
union LoopStorage {
  constexpr LoopStorage() : bytes{} {}  // all zero: .bss
  uint8_t bytes[sizeof(dwt::FixedControlLoop)];
  dwt::FixedControlLoop loop;
};
LoopStorage g_storage;
dwt::FixedControlLoop& g_loop = g_storage.loop;
dwt::FeedbackMonitor g_monitor(kParams);
static_assert(dwt::kTripSilent1 == kFaultSilent1 >> 11 && dwt::kTripSilent2 == kFaultSilent2 >> 11 &&
                  dwt::kTripReversed1 == kFaultReversed1 >> 11 &&
                  dwt::kTripReversed2 == kFaultReversed2 >> 11,
              "trip bits are the fault bits from 11 on");
bool g_ok = false;                // set_period() accepted the period
uint8_t g_status = 0;             // its Status if not
volatile uint32_t g_steps = 0;
volatile bool g_idle = true;
volatile bool g_alpha_sensed = false;  // g_loop.alpha_sensed() after the last step
uint16_t g_seq = 0;
int16_t g_last1 = 0, g_last2 = 0;  // 16-bit ISR counts at the previous step
int32_t g_total1 = 0, g_total2 = 0;
uint16_t g_latched = 0;            // kFaultWatchdogReset, kFaultCommandTimeout, the
                                   // feedback monitor's and a hung step's kFaultOverrun:
                                   // until a start
uint16_t g_pending = 0;            // raised but not yet in a queued frame
uint16_t g_overruns = 0;
uint16_t g_cycles = 0;             // of the previous step

// Limits derived from the Params (by the compiler) and the period (when it is set), so the
// step compares integers and precomputed floats only.
int16_t g_count_limit = 0;   // implausible |dcount| per step

// A count jump is implausible beyond 3x the counts of the wheel-rate limit: the motor
// speed is at most |thd| + |alpha_dot| (eqs. 41, 72, 103), about 1.6x the wheel rate.
// Saturation: the voltage law limits V to min(limits.voltage, pwm x battery), i.e. the
// duty to min(voltage / battery, pwm); at that duty the compare value is the limit's.
constexpr float kCountsPerUs = kParams.limits.wheel_rate * kParams.gears.gearhead *
                               float(kParams.encoder.counts_per_turn *
                                     kParams.encoder.ls7184_mode) *
                               (3e-6f / dwt::kTwoPi);
static_assert(kCountsPerUs * float(time_base::kMaxPeriodUs) < 32767.0f,
              "the count limit of the longest period fits in int16");
constexpr float kDutyLimit =
    dwt::v_limit_of(kParams.limits, kParams.motor.battery) / kParams.motor.battery;
const int16_t kSatPwm = int16_t(kDutyLimit * float(pins::kPwmTop) + 0.5f);
const float kSatTau = 0.999f * kParams.limits.wheel_torque;  // at the limit, allowing for rounding

void set_limits(uint16_t period_us) { g_count_limit = int16_t(kCountsPerUs * float(period_us)); }

bool implausible(int16_t d) { return d > g_count_limit || d < -g_count_limit; }

// [V] -> [mV], saturated to int16 (NaN reads as the negative limit). Truncates: the
// fields are for logs, and rounding would cost another float add per field. The range is
// judged on the bits (|x| >= 32.767 or NaN), without a float compare.
int16_t to_milli(float x) {
  uint32_t bits;
  memcpy(&bits, &x, 4);
  const uint32_t mag = bits & 0x7fffffffUL;
  if (mag >= 0x42031168UL)  // 32.767f
    return mag > 0x7f800000UL || (bits & 0x80000000UL) ? int16_t(-32767) : int16_t(32767);
  return int16_t(x * 1000.0f);
}

int16_t magnitude(int16_t x) { return x < 0 ? int16_t(-x) : x; }

bool saturated(const dwt::LoopOutput& o) {
  return magnitude(motor::pwm1()) >= kSatPwm || magnitude(motor::pwm2()) >= kSatPwm ||
         !dwt::abs_below(o.cmd.tau.a, kSatTau) || !dwt::abs_below(o.cmd.tau.b, kSatTau);
}

void fill(Telemetry& f, const dwt::LoopOutput& o, const joystick::State& js,
          uint16_t faults) {
  f.type = kTelemetry;
  f.version = kSchemaVersion;
  f.seq = g_seq;
  f.step = g_steps;
  f.period_us = time_base::period_us();
  f.state = g_loop.chassis() ? kStateChassis : uint8_t(g_loop.state());
  f.mode = uint8_t(g_loop.mode());
  f.kind = uint8_t(g_loop.kind());
  f.rx_rejects = commands::rx_rejects();
  f.faults = faults;
  f.overruns = g_overruns;
  f.step_cycles = g_cycles;
  f.t = o.t;
  f.count1 = g_total1;
  f.count2 = g_total2;
  // Float pairs that sit together in both structs: block copies are smaller than 14
  // single-field moves (flash is the scarce resource here).
  memcpy(&f.v5_ref, &o.ref.yd, 8);       // v5_ref, w5_ref
  memcpy(&f.thd1_ref, &o.cmd.xd, 8);     // thd1_ref, thd2_ref
  memcpy(&f.thd1, &o.thd, 8);            // thd1, thd2
  memcpy(&f.x5_ref, &o.ref_pose.x5, 8);  // x5_ref, y5_ref
  memcpy(&f.x5, &o.pose, 16);            // x5, y5, th5, alpha
  memcpy(&f.tau1, &o.cmd.tau, 8);        // tau1, tau2
  f.i1_mA = motor::current1_mA();
  f.i2_mA = motor::current2_mA();
  // v_tau, v_emf, v_f are consecutive Vec2s, as vtau1..vf2 are consecutive int16s: one
  // loop instead of six calls.
  const float* v = &o.volts.v_tau.a;
  uint8_t* mv = reinterpret_cast<uint8_t*>(&f.vtau1_mV);
  for (uint8_t i = 0; i < 6; ++i, mv += 2) {
    const int16_t m = to_milli(v[i]);
    memcpy(mv, &m, 2);
  }
  f.pwm1 = motor::pwm1();
  f.pwm2 = motor::pwm2();
  f.joy_buttons = js.buttons;
  f.joy_x = js.x;
  f.joy_y = js.y;
  f.usb_state = js.usb_state;
  // The last refused dwt::Status (configure or a command), 0 = none: lets the host say why
  // a command or the boot was refused. With a page of the friction record (link.h).
  f.status_page =
      dwt::link::status_page(g_ok ? commands::last_status() : g_status, friction(),
                             alpha_record(), g_seq);
}

// joystick::state() is written by loop() (USB task), which this ISR preempts: copy it
// field by field (each field is at most 16 bits, read with interrupts off).
joystick::State snapshot_joystick() {
  const volatile joystick::State& s = joystick::state();
  joystick::State j;
  const uint8_t sreg = SREG;
  cli();
  j.usb_state = s.usb_state;
  j.faults = s.faults;
  j.buttons = s.buttons;
  j.x = s.x;
  j.y = s.y;
  j.active = s.active;
  SREG = sreg;
  return j;
}
}  // namespace

bool init(uint16_t period_us, uint16_t boot_faults) {
  new (&g_storage.loop) dwt::FixedControlLoop();  // value-initialized: zeroed, then defaulted
  const float period_s = float(period_us) * 1e-6f;
  const dwt::Status s = g_loop.set_period(period_s);
  g_monitor.set_period(period_s);
  g_ok = s == dwt::Status::Ok;
  g_status = uint8_t(s);
  set_limits(period_us);
  g_latched = boot_faults;
  encoders::snapshot(g_last1, g_last2);
  return g_ok;
}

static_assert(sizeof(dwt::Friction) * 3 == sizeof(FrictionRecord) &&
                  offsetof(FrictionRecord, coulomb2) == sizeof(dwt::Friction) &&
                  offsetof(FrictionRecord, coulomb_joint) == 2 * sizeof(dwt::Friction),
              "ControlLoop::frictions() is laid out as a FrictionRecord");

const uint8_t* friction() { return reinterpret_cast<const uint8_t*>(g_loop.frictions()); }

namespace {
AlphaSensorRecord g_alpha = {0, 0, 0};  // the alpha sensor's configuration (off until set)
dwt::AlphaCounter g_alpha_counts;
}  // namespace
const uint8_t* alpha_record() { return reinterpret_cast<const uint8_t*>(&g_alpha); }

bool use_alpha(const uint8_t* record) {
  AlphaSensorRecord r;
  memcpy(&r, record, sizeof r);
  if (!alpha_record_ok(r)) return false;
  g_alpha = r;
  g_alpha_counts.restart();
  g_loop.trust_alpha();
  as5047::init(r.flags & kAlphaEnabled);
  return true;
}

void use_friction(const uint8_t* record) {
  dwt::Friction f[3];
  memcpy(f, record, sizeof f);
  for (uint8_t at = 1; at <= 3; ++at)
    if (!dwt::friction_ok_at(at, f[at - 1])) return;  // all or nothing
  for (uint8_t at = 1; at <= 3; ++at) g_loop.set_friction(at, f[at - 1]);
}

// The AVR is little-endian: the low byte is the first. A byte is read in one instruction.
uint8_t steps_low() { return *reinterpret_cast<volatile uint8_t*>(&g_steps); }

bool idle() { return g_idle; }

bool alpha_sensed() { return g_alpha_sensed; }

// Control is lost: the run stops, `fault` stays in every frame until a Start, and like a
// command time-out it takes a Stop (host) or a fresh press of button 1 (joystick) to move
// again. Returns `fault`, for this step's frame.
namespace {
uint16_t lose_control(uint16_t fault) {
  g_latched |= fault;
  g_loop.stop();
  commands::forget_source();
  commands::require_stop();
  return fault;
}
}  // namespace

// The step below let two ticks go by (time_base.cpp): the motors stay off until the next
// step, which stops the run.
void hung() { motor::hold_off(); }

// The step in two halves around the loop's own. The first out of line: in one function
// with the second, whose LoopOutput takes the first 150 bytes of the frame, its locals were
// pushed beyond the 64 bytes that the AVR reaches from Y, and every access to one of them
// cost an address adjustment. The second is left to be inlined into step(): out of line too
// it saved 26 bytes more but cost the step 100 cycles and the build without USB 120 bytes.
namespace {
// What the first half hands to the second.
struct Staged {
  int16_t d1, d2;         // the counts for the loop
  uint16_t faults;        // this step's so far
  uint16_t alpha_sensor;  // the frame's field
  joystick::State js;     // for the frame
};

__attribute__((noinline)) void before_loop(Staged& st) {
  motor::sense_poll();
  const bool was_hung = motor::release();

  // Counts since the previous step; 16-bit differences are exact across the wrap.
  int16_t c1, c2;
  encoders::snapshot(c1, c2);
  int16_t d1 = int16_t(c1 - g_last1), d2 = int16_t(c2 - g_last2);
  g_last1 = c1;
  g_last2 = c2;
  // alpha at the same instant as the counts (docs/protocol.md, alpha_sensor).
  uint16_t alpha_sensor = uint16_t(kAlphaOff) << 14;
  if (g_alpha.flags & kAlphaEnabled) {
    uint16_t angle;
    if (as5047::read(&angle)) {
      g_loop.measure_alpha(
          g_alpha_counts.update(angle, g_alpha.zero, g_alpha.flags & kAlphaReversed));
      alpha_sensor = uint16_t(angle | (uint16_t(kAlphaOk) << 14));
    } else {
      alpha_sensor = uint16_t(kAlphaError) << 14;
    }
  }
  g_total1 += d1;
  g_total2 += d2;
  uint16_t faults = 0;
  if (time_base::take_overrun()) faults |= kFaultOverrun;
  g_overruns = time_base::overruns();
  // After skipped ticks the counts span several periods: use the mean rate (the pose
  // integration then misses the skipped periods' travel; the overrun is reported).
  if (const uint8_t skipped = time_base::skipped_before()) {
    d1 = int16_t(d1 / (skipped + 1));
    d2 = int16_t(d2 / (skipped + 1));
  }

  // Judged with the limit of the period the counts were taken in (before a Config).
  const bool bad_counts = implausible(d1) || implausible(d2);
  if (bad_counts) d1 = d2 = 0;  // garbage must not reach the pose estimate

  st.js = snapshot_joystick();
  const uint16_t period_us = time_base::period_us();
  commands::Applied a = commands::apply(g_loop, period_us);
  if (a.new_period_us && g_ok) {
    const float period_s = float(a.new_period_us) * 1e-6f;
    const dwt::Status s = g_loop.set_period(period_s);
    if (s == dwt::Status::Ok) {
      g_monitor.set_period(period_s);
      time_base::set_period(a.new_period_us);
      set_limits(a.new_period_us);
    } else {
      commands::reject();
      g_ok = false;  // set_period() failed: the loop is in an unknown state; stay safe
      g_status = uint8_t(s);
    }
  }
  commands::apply_joystick(g_loop, a);  // with the new period
  faults |= a.faults;
  if (a.started) g_latched = 0;
  if (a.faults & kFaultCommandTimeout) g_latched |= kFaultCommandTimeout;

  if (bad_counts) {  // after the commands: a Start in this step must not run either
    faults |= kFaultEncoder;
    g_loop.stop();
    commands::forget_source();
  }
  if (was_hung) faults |= lose_control(kFaultOverrun);  // no control for two periods
  if (!g_ok) g_loop.stop();

  st.d1 = d1;
  st.d2 = d2;
  st.faults = faults;
  st.alpha_sensor = alpha_sensor;
}

void after_loop(const Staged& st, const dwt::LoopOutput& out) {
  uint16_t faults = st.faults;
  uint16_t alpha_sensor = st.alpha_sensor;
  const joystick::State& js = st.js;
  bool run = g_ok && g_loop.state() != dwt::LoopState::Idle;
  if (out.alpha_lost) {
    // The chassis was reversing and the alpha sensor stopped reading (the loop stopped).
    faults |= lose_control(kFaultEncoder);
  }
  if (!run) {
    g_monitor.reset();
  } else if (const uint8_t trip =
                 g_monitor.update(out, kParams.limits.wheel_torque)) {
    // The feedback cannot be right, or a wheel cannot turn.
    const bool stalled = trip & (dwt::kTripStalled1 | dwt::kTripStalled2);
    faults |= lose_control(uint16_t((trip & 0x0f) << 11) | (stalled ? kFaultWheelStalled : 0));
    run = false;
  }
  if (run) {
    motor::drive(out.duty.a, out.duty.b);
    if (saturated(out)) faults |= kFaultSaturated;
  } else {
    motor::safe_stop();
  }
  g_idle = !run;
  g_alpha_sensed = g_loop.alpha_sensed();
  // Read, but refused by the loop (its readings disagreed with the wheels): said so.
  if (g_loop.alpha_refused() && (alpha_sensor >> 14) == kAlphaOk)
    alpha_sensor = uint16_t(alpha_sensor | (uint16_t(kAlphaRefused) << 14));
  // A byte lost to the full RX ring counts as a refused frame: it may have been a whole
  // one (the host resends its Stop until it sees Idle).
  if (commands::take_bad_frame() || telemetry::take_rx_lost()) g_pending |= kFaultBadFrame;

  motor::sense_poll();
  if (Telemetry* f = telemetry::acquire()) {
    fill(*f, out, js, uint16_t(faults | g_pending | g_latched | js.faults));
    f->alpha_sensor = alpha_sensor;
    telemetry::commit();
    g_pending = 0;
  } else {
    g_pending |= faults | kFaultTxOverflow;  // this step's faults go in the next frame
  }
  ++g_seq;
  ++g_steps;
}
}  // namespace

void step() {
  GPIOR0 |= pins::kMarkerStep;
  const uint16_t t0 = time_base::ticks();
  Staged st;
  before_loop(st);
  after_loop(st, g_loop.step(st.d1, st.d2, kParams.motor.battery));

  const uint16_t t1 = time_base::ticks();
  const uint32_t cycles = uint32_t(uint16_t(t1 - t0)) * time_base::kCyclesPerTick;
  g_cycles = t1 < t0 || cycles > 0xFFFF ? 0xFFFF : uint16_t(cycles);
  GPIOR0 &= uint8_t(~pins::kMarkerStep);
}

}  // namespace control_task
