// Timed joystick input for the simulated HID device (format in docs/usb.md):
//   t_s  x  y  rz  throttle  hat  buttons_hex     axes -1..1, hat 0..7 or c, buttons bit n = n+1
//   t_s  raw  HEXBYTES...                         an input report exactly as given
//   t_s  stale                                    no new report: every interrupt IN gets
//                                                 the last packet again (old toggle: TOGERR)
//   t_s  nak                                      every interrupt IN is NAKed (hung device)
// A line holds from its time until the next line's. The values are turned into report
// bytes with the layout the lib's HID parser finds in the device's report descriptor, so
// one script drives every descriptor.
#pragma once
#include <stdint.h>

#include <string>
#include <vector>

#include <dwt/hid_parser.h>

namespace sim {

struct JoystickInput {
  double t = 0;
  bool raw = false;
  bool stale = false;          // retransmit the last packet instead of reporting
  bool nak = false;            // NAK every interrupt IN
  std::vector<uint8_t> bytes;  // raw report
  double x = 0, y = 0, rz = 0, throttle = 0;  // -1..1 over the logical range
  int hat = -1;                // 0 = N .. 7 = NW, -1 = centred
  uint32_t buttons = 0;        // bit n = button n+1
};

// A token of a file for an error message: printable ASCII as it is, any other byte as
// \xNN, at most 24 bytes of it then "...": a binary file given by mistake stays readable.
std::string printable_token(const std::string& tok);

class JoystickScript {
 public:
  // Empty file name: one neutral line at t = 0. Returns false with *err on a bad line.
  bool load(const std::string& file, std::string* err);
  // The line in force at time t (the neutral default before the first line).
  const JoystickInput& at(double t) const;
  size_t size() const { return lines_.size(); }

 private:
  std::vector<JoystickInput> lines_;
  JoystickInput neutral_;
};

// Report bytes (report ID first when the layout has one) for an input line.
std::vector<uint8_t> encode_report(const JoystickInput& in, const dwt::hid::Layout& layout);

}  // namespace sim
