// The simulated USB side of the robot: a MAX3421E on the Uno's SPI bus and pins
// (firmware/pins.h), with one HID joystick behind it. Implemented in max3421e_model.cpp
// and hid_device.cpp; the simulator's main attaches it.
#pragma once
#include <string>

namespace sim {

struct Board;
class SpiBus;

struct JoystickOptions {
  bool chip_present = true;      // a MAX3421E is on the bus (the shield is fitted)
  std::string descriptor_file;   // HID report descriptor, hex as in shared/data/hid
  std::string script_file;       // timed axis/hat/button values or raw reports
  bool low_speed = false;        // device speed (J/K state seen by the host)
  double plug_s = 0.0;           // simulated time the device is plugged in (< 0: never)
  double unplug_s = -1.0;        // simulated time it is pulled (< 0: never)
  double replug_s = -1.0;        // plugged again (< 0: never)
  double nak_rate = 0.0;         // fraction of interrupt-IN polls answered NAK at random
  bool stall_set_idle = false;   // answer SET_IDLE with STALL (allowed by HID)
  bool chipres_clears_pinctl = false;  // usb-facts.md §3.1 conflict: the other side
};

// Attaches the model to the simulated AVR, the chip as a slave on `bus` (none with
// chip_present false). Returns false (with a message on stderr) if a file cannot be read
// or parsed. The chip and the device are not reset with the AVR: their pending events
// (plug schedule, transfer, frame, oscillator) are registered again after an AVR reset
// through Board::rearm, on Board's monotonic clock.
bool attach_usb(Board& b, const JoystickOptions& opt, SpiBus& bus);

// JSON object (no trailing newline) for the simulator's summary: enumeration result,
// transactions, NAKs, STALLs, reports delivered, plug events.
std::string usb_summary_json();

}  // namespace sim
