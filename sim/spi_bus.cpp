// simavr glue of the SPI bus (spi_bus.h): the master's side of each byte.
#include "spi_bus.h"

#include <cstdio>

extern "C" {
#include <avr_spi.h>
#include <sim_avr.h>
#include <sim_cycle_timers.h>
#include <sim_io.h>
}

#include "board.h"

namespace sim {

// The byte is complete: simavr's input path sets SPDR's read value and SPIF.
avr_cycle_count_t SpiBus::on_done(avr_t*, avr_cycle_count_t, void* param) {
  SpiBus* bus = static_cast<SpiBus*>(param);
  avr_raise_irq(bus->spi_in_, bus->reply_);
  return 0;
}

// Replaces simavr 1.6's SPDR write handler, which completes every byte after a fixed
// 100 us whatever the clock: at the real fosc/2 a byte takes 16 cycles, and the firmware's
// usb::task() budget (< 200 us) can only be measured with real SPI timing. The slaves
// see the byte when SPDR is written, with the chip selects and SPCR as they are then.
void SpiBus::on_spdr_write(avr_t* avr, avr_io_addr_t addr, uint8_t v, void* param) {
  SpiBus* bus = static_cast<SpiBus*>(param);
  avr_spi_t* spi = bus->spi_;
  avr_regbit_clear(avr, spi->spi.raised);
  avr_core_watch_write(avr, addr, v);
  if (!avr_regbit_get(avr, spi->spe) || !avr_regbit_get(avr, spi->mstr)) return;
  static const uint8_t kDiv[4] = {4, 16, 64, 128};
  const uint8_t spcr = avr->data[spi->r_spcr];
  unsigned div = kDiv[spcr & 3];
  if (avr_regbit_get(avr, spi->spr[2])) div /= 2;  // SPI2X
  bus->reply_ = bus->exchange(v, spcr);
  avr_cycle_timer_register(avr, div * 8, on_done, bus);
}

bool SpiBus::attach(Board& b) {
  avr_t* avr = b.avr;
  // Keep simavr's read side (SPDR's value, SPIF, the interrupt); take over the write.
  spi_in_ = avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT);
  const avr_io_addr_t spdr = 0x4E;  // ATmega328P SPDR, data space
  auto& slot = avr->io[AVR_DATA_TO_IO(spdr)].w;
  spi_ = static_cast<avr_spi_t*>(slot.param);
  if (!spi_ || !spi_in_) {
    std::fprintf(stderr, "dwt-robot-sim: no SPI in this simavr core\n");
    return false;
  }
  slot.c = on_spdr_write;
  slot.param = this;
  return true;
}

}  // namespace sim
