// Weak stand-ins for the USB/joystick model (sim/max3421e_model.cpp, sim/hid_device.cpp):
// the simulator links and runs without them, and the real definitions win when present.
#include <cstdio>

#include "usb_device.h"

namespace sim {

__attribute__((weak)) bool attach_usb(Board&, const JoystickOptions& opt, SpiBus&) {
  if (opt.chip_present)
    std::fprintf(stderr, "dwt-robot-sim: USB model not linked; the SPI bus has no MAX3421E\n");
  return true;
}

__attribute__((weak)) std::string usb_summary_json() { return "{\"model\": \"absent\"}"; }

}  // namespace sim
