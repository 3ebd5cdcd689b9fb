// Glue between the USB host (usb_host.cpp) and lib/dwt's HID parser, report decoder and
// joystick driver: usb_host.cpp streams the report descriptor and the input reports in
// here; joystick::state() (usb_host.h) is what the rest of the firmware reads.
#pragma once
#include <stdint.h>

#include "usb_host.h"

namespace joystick {

const uint8_t kMaxReport = 16;  // report bytes kept (X52: 14); larger reports are cut

// The report descriptor, byte by byte (length = wDescriptorLength).
void descriptor_begin(uint16_t length);
void descriptor_byte(uint8_t b);
// True if the layout has what the robot needs (X, Y, button 1) within kMaxReport bytes.
bool descriptor_end();
// Length of the joystick's input report (including its report ID byte), 0 before a
// descriptor was parsed; and its report ID (0: the device uses none).
uint8_t report_size();
uint8_t report_id();

// Where usb_host.cpp assembles an input report (kMaxReport bytes). It shares RAM with the
// parser, which is done by the time reports are polled.
uint8_t* report_buffer();
// One complete input report as received (report ID first, if the descriptor uses IDs).
void report(const uint8_t* data, uint8_t n, uint32_t now_us);
// The device NAKed a poll: nothing changed, but it is there (keeps the link alive: the
// last report is fed to the JoystickDriver again). With an idle rate only for 100 ms
// after the last report: a device that NAKs for longer has hung (reports must come).
void alive(uint32_t now_us);

// The USB side's view: state for telemetry, fault bits it owns (kFaultUsb,
// kFaultHidLayout), attached = a parsed joystick is being polled. Also runs the
// report timeout, so usb_host.cpp calls it once per usb::task().
void update(uint8_t usb_state, uint16_t usb_faults, bool attached, uint32_t now_us);

}  // namespace joystick
