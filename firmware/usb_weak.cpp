// Fallbacks so the firmware links with or without the USB host files (usb_host.cpp,
// max3421e.cpp, joystick.cpp): the real definitions, when linked, override these.
#include "usb_host.h"

namespace usb {
__attribute__((weak)) void init() {}
__attribute__((weak)) void task(uint32_t) {}
__attribute__((weak)) bool busy() { return false; }
}  // namespace usb

namespace joystick {
__attribute__((weak)) const volatile State& state() {
  static const volatile State kNone = {0, 0, 0, 0, 0, false};
  return kNone;
}
__attribute__((weak)) uint8_t take(dwt::JoystickAction&) { return 0; }
__attribute__((weak)) void disarm() {}
}  // namespace joystick
