// MAX3421E register access over the Uno's hardware SPI (usb-facts.md §1-2).
// Full-duplex SPI: every access returns the chip's status byte (HIRQ in host mode) in
// max3421e::hirq, so callers rarely need a separate HIRQ read.
#pragma once
#include <stdint.h>

namespace max3421e {

// Register numbers (usb-facts.md §2); the command byte is (reg << 3) | 0x02 for writes.
enum Reg : uint8_t {
  kRcvFifo = 1, kSndFifo = 2, kSudFifo = 4, kRcvBc = 6, kSndBc = 7,
  kUsbIrq = 13, kUsbIen = 14, kUsbCtl = 15, kCpuCtl = 16, kPinCtl = 17, kRevision = 18,
  kHirq = 25, kHien = 26, kMode = 27, kPerAddr = 28, kHctl = 29, kHxfr = 30, kHrsl = 31,
};

// HIRQ bits
const uint8_t kHxfrDnIrq = 0x80, kFrameIrq = 0x40, kConDetIrq = 0x20, kRcvDavIrq = 0x04,
              kBusEventIrq = 0x01;
// USBIRQ / USBCTL / CPUCTL / PINCTL bits
const uint8_t kOscOkIrq = 0x01, kChipRes = 0x20, kIe = 0x01;
const uint8_t kFdupSpi = 0x10, kIntLevel = 0x08;
// MODE bits
const uint8_t kDpPullDn = 0x80, kDmPullDn = 0x40, kSofKaEnab = 0x08, kLowSpeed = 0x02,
              kHost = 0x01;
// HCTL bits (commands)
const uint8_t kBusRst = 0x01, kSampleBus = 0x04, kRcvTog0 = 0x10, kRcvTog1 = 0x20;
// HRSL fields
const uint8_t kJStatus = 0x80, kKStatus = 0x40, kRcvTogRd = 0x10, kResultMask = 0x0F;
// HXFR tokens
const uint8_t kTokSetup = 0x10, kTokIn = 0x00, kTokHsIn = 0x80, kTokHsOut = 0xA0;
// HRSLT codes used by the host logic
const uint8_t kHrSuccess = 0x0, kHrBusy = 0x1, kHrNak = 0x4, kHrStall = 0x5,
              kHrTogErr = 0x6;

extern uint8_t hirq;  // status byte clocked out during the last command byte

void init_pins();  // SS high, SPI master fosc/2, MAX_RESET driven low (asserted), INT input
void reset_pin(bool asserted);
uint8_t read(Reg r);
void write(Reg r, uint8_t v);
void read_fifo(Reg r, uint8_t* dst, uint8_t n);
void write_fifo(Reg r, const uint8_t* src, uint8_t n);

}  // namespace max3421e
