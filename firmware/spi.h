// The hardware SPI, shared by the MAX3421E (USB host shield) and the AS5047P (alpha
// sensor): master, MSB first, mode 0, fosc/2 = 8 MHz (16 CPU cycles a byte, so polling
// SPIF is cheaper than an interrupt). Both drivers call init(), so that each works without
// the other: the firmware also builds without the USB files (usb_weak.cpp), and the alpha
// sensor then needs the bus all the same (without it its first byte waited for an SPIF
// that never came: a watchdog reset every 128 ms).
#pragma once
#include <avr/io.h>
#include <stdint.h>

#include "port.h"

namespace spi {

static_assert(pins::kUsbSs.port == 'B' && pins::kUsbSs.bit == 2,
              "the hardware SS is PB2 (D10), the USB shield's SS");

// Idempotent. SS (D10) goes high before it becomes an output: as an input pulled low it
// would drop the SPI out of master mode (datasheet §19.3.2), and on the shield a low SS
// would select the MAX3421E.
inline void init() {
  port::write(pins::kUsbSs, true);
  DDRB |= port::mask(pins::kUsbSs) | port::mask(pins::kSpiMosi) | port::mask(pins::kSpiSck);
  DDRB &= uint8_t(~port::mask(pins::kSpiMiso));
  SPCR = _BV(SPE) | _BV(MSTR);  // mode 0, fosc/4 ...
  SPSR = _BV(SPI2X);            // ... doubled: fosc/2
}

// One byte out, one in.
__attribute__((always_inline)) inline uint8_t xfer(uint8_t b) {
  SPDR = b;
  while (!(SPSR & _BV(SPIF))) {
  }
  return SPDR;
}

}  // namespace spi
