// The alpha sensor fitted to the simulated robot (--alpha-sensor): the AS5047P model
// (as5047p.h) on the SPI bus (spi_bus.h), its CSn on D8 (pins::kAlphaCs), its angle the
// plant's true alpha. Not fitted, nothing is built: D8 drives nothing and MISO reads 0.
#pragma once
#include <functional>

#include "as5047p.h"
#include "board.h"
#include "spi_bus.h"

namespace sim {

class AlphaSensor {
 public:
  // alpha: the joint's true angle now [rad]. The chip keeps its state over AVR resets
  // (its own supply); after one, D8 is an input again and CSn high.
  AlphaSensor(Board& b, SpiBus& bus, const As5047p::Options& o, std::function<double()> alpha);
  AlphaSensor(const AlphaSensor&) = delete;
  const As5047p& chip() const { return chip_; }

 private:
  static void on_pin(avr_irq_t* irq, uint32_t v, void* param);
  static void on_ddr(avr_irq_t* irq, uint32_t v, void* param);

  Board& b_;
  As5047p chip_;
};

}  // namespace sim
