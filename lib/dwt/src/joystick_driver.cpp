// Joystick driving rules; the button table and the rules are in dwt/joystick_driver.h.
#include "dwt/joystick_driver.h"

#include "dwt/link.h"

namespace dwt {

namespace {

const uint16_t kButton1 = 1u << 0;
const uint16_t kButton5 = 1u << 4;  // chassis driving on/off

// Mode buttons 2..4 and start buttons 6..10 (bit n = button n + 1).
bool mode_button(uint16_t pressed, ControllerMode& mode) {
  for (uint8_t m = 0; m < kControllerModeCount; ++m) {
    if (pressed & (1u << (1 + m))) {
      mode = ControllerMode(m);
      return true;
    }
  }
  return false;
}

TrajectoryKind start_button(uint16_t pressed) {
  for (uint8_t k = 1; k < kTrajectoryCount; ++k)  // Step = button 6 .. Parking = 10
    if (pressed & (1u << (4 + k))) return TrajectoryKind(k);
  return TrajectoryKind::None;
}

}  // namespace

JoystickAction JoystickDriver::act(JoystickAction::Type t) const {
  JoystickAction a;
  a.type = t;
  a.kind = TrajectoryKind::None;
  a.mode = mode_;
  a.v5 = 0;
  a.w5 = 0;
  a.chassis = chassis_;
  return a;
}

// Every button counts as held until it is seen released: motion needs a fresh press.
void JoystickDriver::disarm() {
  armed_ = false;
  motion_ = kIdle;
  v5_ = w5_ = 0;
  prev_buttons_ = 0xFFFF;
}

// A loss. The caller says Stop only for the first one (kFaultJoystickLost not yet set).
void JoystickDriver::lose() {
  faults_ |= link::kFaultJoystickLost;
  disarm();
}

JoystickAction JoystickDriver::detach() {
  lose();
  have_report_ = false;  // nothing to time out until the next device reports
  return act(JoystickAction::Stop);
}

// One action built in place and returned from each exit (each JoystickAction built and
// copied costs the AVR some 30 instructions).
JoystickAction JoystickDriver::update(const hid::Report* r, uint32_t now_us, bool fresh) {
  const uint32_t since = now_us - last_us_;
  JoystickAction a = act(JoystickAction::None);  // mode: the one before this report
  const bool first = !(faults_ & link::kFaultJoystickLost);
  bool stop = false;
  if (have_report_ && now_us - link_us_ > cfg_.timeout_us) {
    lose();
    stop = first;
  }
  // A stale report (fed again on a NAK) counts only while the link is good: it can
  // neither start a link nor end a loss.
  if (!fresh && (!have_report_ || (faults_ & link::kFaultJoystickLost))) r = nullptr;
  if (r) {
    if (fresh) {
      have_report_ = true;
      link_us_ = now_us;
    }
    last_us_ = now_us;
    if (r->asleep) {
      lose();
      stop = first;
    } else {
      // Only a later report clears the loss, so the fault is seen at least once.
      if (!stop) faults_ &= uint16_t(~link::kFaultJoystickLost);
      const uint16_t b = r->buttons, pressed = uint16_t(b & ~prev_buttons_);
      prev_buttons_ = b;
      const bool mode_changed = mode_button(pressed, mode_);
      if (pressed & kButton5) chassis_ = !chassis_;
      if (!stop) drive(a, r, b, pressed, mode_changed, since);
    }
  }
  if (stop) a.type = JoystickAction::Stop;
  return a;
}

// A report while the link is good: `a` is None with the mode before it.
void JoystickDriver::drive(JoystickAction& a, const hid::Report* r, uint16_t b,
                           uint16_t pressed, bool mode_changed, uint32_t since) {
  a.mode = mode_;
  if (mode_changed) a.type = JoystickAction::SetMode;
  if (!(b & kButton1)) {  // dead-man released
    armed_ = false;
    if (motion_ == kIdle) return;
    motion_ = kIdle;
    v5_ = w5_ = 0;
    faults_ |= link::kFaultDeadman;
    a.type = JoystickAction::Stop;
    return;
  }
  if (pressed & kButton1) {
    armed_ = true;
    faults_ &= uint16_t(~link::kFaultDeadman);
  }
  if (!armed_) return;  // held through a loss: needs a fresh press
  const TrajectoryKind kind = start_button(pressed);
  if (kind != TrajectoryKind::None) {
    motion_ = kTrajectory;
    v5_ = w5_ = 0;
    a.type = JoystickAction::Start;
    a.kind = kind;
    return;
  }
  if (motion_ == kTrajectory) return;
  motion_ = kManual;
  const real dt = real(since) * real(1e-6);
  // Multiplications by the constant 1/127, not divisions by 127: ~1,000 cycles less on the
  // AVR per report (float division is a ~500-cycle call).
  const real v = cfg_.v_max * r->y * (real(1) / 127);
  v5_ = slew(v5_, chassis_ && !chassis_reverse && v < 0 ? real(0) : v, cfg_.accel_v, dt);
  w5_ = slew(w5_, cfg_.w_max * r->x * (real(-1) / 127), cfg_.accel_w, dt);  // X right = turn right
  a.type = JoystickAction::Manual;
  a.v5 = v5_;
  a.w5 = w5_;
  a.chassis = chassis_;
}

real JoystickDriver::slew(real from, real to, real rate, real dt) {
  if (rate <= 0) return to;
  const real step = rate * dt;
  if (to > from + step) return from + step;
  if (to < from - step) return from - step;
  return to;
}

}  // namespace dwt
