// MAX3421E over the hardware SPI (spi.h: no Arduino SPI library), mode 0, MSB first,
// fosc/2 = 8 MHz.
#include "max3421e.h"

#include <avr/io.h>

#include "port.h"
#include "spi.h"
#include "time_base.h"

namespace max3421e {

// SS and the SPI pins are the hardware SPI's (spi::init sets them up). GPX (D8) is never
// read, and D8 is left to as5047::init (the alpha sensor's CSn once the GPX trace is cut).
static_assert(pins::kSpiMosi.port == 'B' && pins::kSpiSck.port == 'B' &&
                  pins::kSpiMiso.port == 'B',
              "the hardware SPI's pins are on port B");

uint8_t hirq;

using spi::xfer;

// The tick is held back while SS is low (time_base::hold_tick): the step's alpha sensor
// read must not clock bytes into a MAX3421E access. Each access is short, so that a tick
// waits at most one: FIFO bursts go kBurst bytes at a time (the FIFO pointer is the
// chip's, so the next access reads or writes on from where one stopped).
__attribute__((always_inline)) static inline void select() {
  time_base::hold_tick();
  port::write(pins::kUsbSs, false);
}
__attribute__((always_inline)) static inline void deselect() {
  port::write(pins::kUsbSs, true);
  time_base::release_tick();
}
const uint8_t kBurst = 8;  // 9 bytes with the command: ~13 us a tick may wait

void init_pins() {
  spi::init();  // SS high before it becomes an output: no spurious command
  port::input(pins::kUsbInt);
  port::output_low(pins::kUsbReset);  // RES# asserted until the first usb::task()
}

void reset_pin(bool asserted) { port::write(pins::kUsbReset, !asserted); }

uint8_t read(Reg r) {
  select();
  hirq = xfer(uint8_t(r << 3));
  uint8_t v = xfer(0);
  deselect();
  return v;
}

void write(Reg r, uint8_t v) {
  select();
  hirq = xfer(uint8_t((r << 3) | 0x02));
  xfer(v);
  deselect();
}

// FIFO registers keep their address for the whole burst (usb-facts.md §1.2).
void read_fifo(Reg r, uint8_t* dst, uint8_t n) {
  do {
    uint8_t k = n < kBurst ? n : kBurst;
    n = uint8_t(n - k);
    select();
    hirq = xfer(uint8_t(r << 3));
    while (k--) *dst++ = xfer(0);
    deselect();
  } while (n);
}

void write_fifo(Reg r, const uint8_t* src, uint8_t n) {
  do {
    uint8_t k = n < kBurst ? n : kBurst;
    n = uint8_t(n - k);
    select();
    hirq = xfer(uint8_t((r << 3) | 0x02));
    while (k--) xfer(*src++);
    deselect();
  } while (n);
}

}  // namespace max3421e
