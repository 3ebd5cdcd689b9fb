// The Uno's SPI bus (D11-D13, firmware/pins.h) and the slaves on it: the MAX3421E (SS on
// D10, max3421e_model.cpp) and the alpha sensor (CSn on D8, alpha_sensor.cpp). The AVR is
// the only master. Each byte goes to every slave whose chip select is low; MISO is the
// selected slave's, 0 when none is (MISO floats; the firmware reads 0 today), and the
// AND of all of them when several are selected at once (open-drain-like: any slave
// driving 0 wins), which is counted as a bus conflict: the firmware must never do it.
//
// The selection and the exchange are plain code (a native test drives them); attach()
// is the simavr glue, in spi_bus.cpp.
#pragma once
#include <stdint.h>

#include <functional>
#include <utility>
#include <vector>

struct avr_t;
struct avr_spi_t;
struct avr_irq_t;

namespace sim {

struct Board;

class SpiBus {
 public:
  struct Slave {
    std::function<bool()> selected;  // its chip select is low now
    // One byte clocked with SPCR as it is (mode, bit order): MOSI in, its MISO out.
    std::function<uint8_t(uint8_t mosi, uint8_t spcr)> exchange;
  };

  void add(Slave s) { slaves_.push_back(std::move(s)); }

  // The byte the master reads back for `mosi`.
  uint8_t exchange(uint8_t mosi, uint8_t spcr) {
    int n = 0;
    uint8_t miso = 0xFF;
    for (Slave& s : slaves_) {
      if (!s.selected()) continue;
      miso &= s.exchange(mosi, spcr);
      ++n;
    }
    if (n > 1) ++conflicts_;
    return n ? miso : 0;
  }

  uint64_t conflicts() const { return conflicts_; }  // bytes with two slaves selected

  // Takes over simavr's SPDR writes (spi_bus.cpp says why). False, with a message on
  // stderr, when the core has no SPI.
  bool attach(Board& b);

 private:
  std::vector<Slave> slaves_;
  uint64_t conflicts_ = 0;
  // simavr glue (spi_bus.cpp)
  avr_spi_t* spi_ = nullptr;
  avr_irq_t* spi_in_ = nullptr;
  uint8_t reply_ = 0;  // MISO of the byte in flight, delivered when it completes
  static void on_spdr_write(avr_t* avr, uint16_t addr, uint8_t v, void* param);
  static uint64_t on_done(avr_t* avr, uint64_t when, void* param);
};

}  // namespace sim
