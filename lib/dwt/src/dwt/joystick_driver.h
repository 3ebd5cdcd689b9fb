// Joystick driving logic (issue 4, report §4): turns decoded reports into one action per
// call for the control loop. Pure logic with an injected clock, like ros2's
// diff_drive_controller limiters, so every rule below is a unit test.
//
// Buttons (Freedom 2.4: 10 buttons; 1 is the trigger):
//   | button | action                                                               |
//   | 1      | dead-man: every motion needs it held; a press (edge) arms, release stops |
//   | 2      | controller mode Paper          (eq. 132)                             |
//   | 3      | controller mode Feedforward    (§4 open loop)                        |
//   | 4      | controller mode ComputedTorque                                       |
//   | 5      | toggles chassis driving: the stick then sets the chassis' (v6, w6)   |
//   | 6      | start Step      (App. B.1)                                           |
//   | 7      | start Straight  (report §4, App. B.2)                                |
//   | 8      | start Rotation  (B.3)                                                |
//   | 9      | start Circle    (B.4)                                                |
//   | 10     | start Parking   (B.5)                                                |
// Starts are edge-triggered (a held button starts once) and need button 1 held; with
// several pressed in one report the lowest number wins. Mode buttons work any time; the
// mode is carried by every Manual and Start action and applies from the next one. So does
// button 5 (edge-triggered, kept like the mode): with it on, Manual actions carry
// `chassis` and the stick's (v, w) are the chassis' (ControlLoop::manual_chassis); the
// chassis goes backwards only while alpha is measured (chassis_reverse, which the firmware
// sets from ControlLoop::alpha_sensed), so otherwise the stick pulled back gives v = 0.
//
// Manual drive (button 1 held, no reference input running): stick Y -> v5 in
// [-v_max, v_max] (pushed forward = positive), stick X -> w5 in [-w_max, w_max] with X
// right = turn right = negative w5 (th5 grows counter-clockwise). Changes are rate-limited
// (accel_v, accel_w; 0 = off) so a flicked stick does not jerk the DWT; stopping through
// the dead-man is immediate, never ramped. After a Start the stick is ignored and the
// driver returns None (the loop runs the reference input) until button 1 is released,
// even once the run has ended: release, press again and drive by hand.
//
// Link loss -> Stop once and kFaultJoystickLost until a good report arrives: no report for
// timeout_us (200 ms), the receiver's asleep report (Report::asleep), or detach(). After a
// loss every button counts as held, so a button still down when the link returns starts
// nothing, and motion needs a fresh press of button 1.
//
// Call update() with each decoded report, and with nullptr whenever there is none (each
// USB task or control step) so that the timeout can fire. A HID device NAKs an interrupt
// poll when nothing changed: feed the previous report again on a NAK, else a stick held
// still looks like a lost link. Whether that NAK also proves the link is the caller's
// word (`fresh`); the firmware's is no: reports must keep coming, and a device that only
// NAKs (a receiver whose firmware hung) is lost timeout_us after its last real report.
//
// disarm(): someone else took control (the host's Stop, a command timeout, a fault):
// stop driving and need a fresh press of button 1, as after a loss, without the fault.
#pragma once
#include "control.h"
#include "hid_report.h"
#include "trajectory.h"

namespace dwt {

struct JoystickConfig {
  real v_max = real(1.0);     // [m/s] full stick Y (the link's and the loop's limit)
  real w_max = real(5.0);     // [rad/s] full stick X (the rotation trajectory's v_max)
  real accel_v = real(3.0);   // [m/s^2] manual v5 rate limit (straight's a_max); 0 = off
  real accel_w = real(10.0);  // [rad/s^2] manual w5 rate limit (rotation's); 0 = off
  uint32_t timeout_us = 200000;
};

struct JoystickAction {
  enum Type : uint8_t { None, Manual, Start, SetMode, Stop };
  Type type;
  TrajectoryKind kind;   // Start
  ControllerMode mode;   // Manual, Start, SetMode
  real v5, w5;           // Manual [m/s, rad/s] (the chassis' v6, w6 when `chassis`)
  bool chassis;          // Manual: chassis driving (button 5)
};

class JoystickDriver {
 public:
  // constexpr: the firmware's global driver is constant-initialized (no start-up code).
  constexpr explicit JoystickDriver(const JoystickConfig& c = JoystickConfig()) : cfg_(c) {}

  // report: a decoded report, or nullptr when none arrived; now_us: a free-running clock
  // (wraps every 71 min; only differences are used).
  JoystickAction update(const hid::Report* report, uint32_t now_us, bool fresh = true);
  JoystickAction detach();  // device gone: Stop, link lost
  void disarm();

  // kFaultJoystickLost while the link is lost; kFaultDeadman from a release of button 1
  // during motion until the next press. The firmware ORs these into Telemetry::faults.
  uint16_t faults() const { return faults_; }
  bool armed() const { return armed_; }      // button 1 held since a fresh press
  bool moving() const { return motion_ != kIdle; }
  ControllerMode mode() const { return mode_; }
  bool chassis() const { return chassis_; }  // button 5's toggle
  // The chassis may reverse (alpha is measured): the stick pulled back then gives v < 0.
  bool chassis_reverse = false;

 private:
  enum Motion : uint8_t { kIdle, kManual, kTrajectory };
  void lose();
  void drive(JoystickAction& a, const hid::Report* r, uint16_t b, uint16_t pressed,
             bool mode_changed, uint32_t since);
  JoystickAction act(JoystickAction::Type t) const;
  static real slew(real from, real to, real rate, real dt);

  JoystickConfig cfg_;
  uint16_t prev_buttons_ = 0xFFFF;  // all "held": nothing held at power-up fires
  uint16_t faults_ = 0;
  uint32_t last_us_ = 0;            // time of the last report fed (rate limiter's dt)
  uint32_t link_us_ = 0;            // time of the last fresh one (the timeout's start)
  bool have_report_ = false;        // timeout armed
  bool armed_ = false;
  Motion motion_ = kIdle;
  ControllerMode mode_ = ControllerMode::Paper;
  bool chassis_ = false;
  real v5_ = 0, w5_ = 0;            // last manual output (rate-limiter state)
};

}  // namespace dwt
