// simavr glue of the alpha sensor (alpha_sensor.h): CSn from D8, bytes from the bus.
#include "alpha_sensor.h"

extern "C" {
#include <avr_ioport.h>
}

#include "avr_regs.h"  // last: it defines short register macros

namespace sim {

namespace {
const uint8_t kCsMask = uint8_t(1u << pins::kAlphaCs.bit);
}

// CSn as the chip sees it: D8's PORT bit while it is an output; an input leaves CSn to
// the pull-up assumed on the sensor's board (high: deselected).
void AlphaSensor::on_pin(avr_irq_t*, uint32_t v, void* param) {
  AlphaSensor& s = *static_cast<AlphaSensor*>(param);
  const bool output = s.b_.data(reg::ddr_of(pins::kAlphaCs.port)) & kCsMask;
  s.chip_.cs(!output || (v & 1));
}

// DDRB written: raised with the new value before it is stored, and D8's pin IRQ does not
// follow when D8 becomes an input, so the level is worked out from the value here.
void AlphaSensor::on_ddr(avr_irq_t*, uint32_t v, void* param) {
  AlphaSensor& s = *static_cast<AlphaSensor*>(param);
  const bool port_high = s.b_.data(reg::port_of(pins::kAlphaCs.port)) & kCsMask;
  s.chip_.cs(!(v & kCsMask) || port_high);
}

AlphaSensor::AlphaSensor(Board& b, SpiBus& bus, const As5047p::Options& o,
                         std::function<double()> alpha)
    : b_(b), chip_(o, As5047p::Hooks{[&b] { return b.seconds(); }, std::move(alpha)}) {
  As5047p* chip = &chip_;
  bus.add({[chip] { return chip->selected(); },
           [chip](uint8_t mosi, uint8_t spcr) { return chip->exchange(mosi, spcr); }});
  avr_irq_register_notify(b.pin_irq(pins::kAlphaCs), on_pin, this);
  avr_irq_register_notify(avr_io_getirq(b.avr, AVR_IOCTL_IOPORT_GETIRQ(pins::kAlphaCs.port),
                                        IOPORT_IRQ_DIRECTION_ALL), on_ddr, this);
  // A reset makes every pin an input (CSn high), without an IRQ: a frame cut short by it
  // ends there, as the chip would see it.
  b.rearm.push_back([chip] { chip->cs(true); });
}

}  // namespace sim
