// The Uno pin map: the one place that says which pin drives what. The simulated robot
// (sim/) includes this header too and wires its models from it.
//
// Constraints (../shared/notes/pins.md):
//  - The USB Host Shield owns D10 (SS), D9 (INT), D11-D13 (SPI), D7 (MAX_RESET), D8 (GPX).
//    That rules out Timer1's outputs (D9/D10) and Timer2's (D11, and D3 = INT1).
//  - The LS7184 clocks need the two external interrupts, INT0 = D2 and INT1 = D3.
//  - So the two PWM outputs are Timer0's OC0A = D6 and OC0B = D5. Timer0 runs
//    phase-correct 8-bit PWM with no prescaler: 16 MHz / 510 = 31.37 kHz, the nearest an
//    8-bit timer gets to the report's 31.25 kHz. The Arduino millis() clock is given up.
//  - Timer1 (no output pins connected) is the control-period time base (CTC, /64).
//  - D4 is the only other free digital pin, so the analog header doubles as digital I/O.
#pragma once
#include <stdint.h>

namespace pins {

// Register addresses are given as data-space addresses (as simavr's avr->data uses them)
// next to the Arduino pin number, so firmware and simulator cannot disagree.
struct PortPin {
  uint8_t arduino;  // Arduino pin number (A0 = 14)
  char port;        // 'B', 'C' or 'D'
  uint8_t bit;      // bit in PORTx / PINx / DDRx
};

// LS7184 encoder-to-counter chips (custom shield): CLK pulses on INT0/INT1, UP/DN levels.
constexpr PortPin kEnc1Clock = {2, 'D', 2};   // INT0
constexpr PortPin kEnc2Clock = {3, 'D', 3};   // INT1
constexpr PortPin kEnc1UpDn = {4, 'D', 4};    // high = count up
constexpr PortPin kEnc2UpDn = {16, 'C', 2};   // A2, high = count up

// DRV8801 motor drivers (Rugged Circuits shield, rewired as the report did).
constexpr PortPin kMotor1Enable = {6, 'D', 6};  // OC0A, PWM
constexpr PortPin kMotor2Enable = {5, 'D', 5};  // OC0B, PWM
constexpr PortPin kMotor1Phase = {17, 'C', 3};  // A3, high = forward for motor 1
constexpr PortPin kMotor2Phase = {18, 'C', 4};  // A4, high = forward for motor 2
constexpr PortPin kMotorSleep = {19, 'C', 5};   // A5, nSLEEP of both drivers, high = awake
constexpr uint8_t kMotor1SenseAdc = 0;          // A0 <- VPROPI of driver 1 (magnitude only)
constexpr uint8_t kMotor2SenseAdc = 1;          // A1 <- VPROPI of driver 2
// VPROPI volts per amp after the report's shield modification (2 of 3 resistors removed).
// Measure yours; the simulated robot uses the same figure.
constexpr float kSenseVoltsPerAmp = 1.0f;

// USB Host Shield (MAX3421E), SparkFun DEV-09947 layout (usb-facts.md §1.1).
constexpr PortPin kUsbSs = {10, 'B', 2};
constexpr PortPin kUsbInt = {9, 'B', 1};
constexpr PortPin kUsbReset = {7, 'D', 7};
constexpr PortPin kUsbGpx = {8, 'B', 0};  // an input the firmware never reads
// The alpha sensor (AS5047P magnetic angle sensor on the carrier-chassis joint, beyond the
// report: its §5) shares the SPI bus with the MAX3421E; its CSn is D8, the only pin left,
// once the shield's GPX trace to D8 is cut (GPX is an output of the MAX3421E: with the
// trace in place both would drive D8). D8 is an output only while the sensor is enabled
// (the host's AlphaSensor command, kept in EEPROM), so an unmodified shield is safe.
constexpr PortPin kAlphaCs = {8, 'B', 0};
constexpr PortPin kSpiMosi = {11, 'B', 3};
constexpr PortPin kSpiMiso = {12, 'B', 4};
constexpr PortPin kSpiSck = {13, 'B', 5};

// Serial link to the host through the Uno's USB-serial chip. 500 kbaud is exact at 16 MHz
// and carries one 120-byte telemetry frame every 5 ms with room to spare.
constexpr uint32_t kBaud = 500000;

// Timer0 compare registers hold the duty (0..255) of ENABLE1 (OCR0A) and ENABLE2 (OCR0B).
constexpr uint8_t kPwmTop = 255;

// GPIOR0 (I/O 0x1E, data 0x3E) carries markers for the simulator's exact cycle counts:
// a 1-cycle OUT on the chip, no pin. Bit 0 is set while the control step runs, bit 1
// while the USB task runs.
constexpr uint8_t kMarkerStep = 1u << 0;
constexpr uint8_t kMarkerUsb = 1u << 1;

}  // namespace pins
