// The alpha sensor: an AS5047P magnetic angle sensor on the carrier-chassis joint, on the
// SPI bus that the MAX3421E shares, its CSn on D8 (pins.h). Frames: lib/dwt's
// dwt/alpha_sensor.h.
#pragma once
#include <stdint.h>

namespace as5047 {

// enabled: D8 becomes CSn, an output held high; else D8 is left an input (on a shield
// whose GPX trace is not cut, the MAX3421E drives it).
void init(bool enabled);

// The angle register (0..16383) read now, its diagnostics checked: true with *angle set,
// false when a frame's parity or error flag, or DIAAGC, says the reading is not to be
// trusted. From the control step only (the USB task never holds the bus then:
// time_base::hold_tick); takes about 260 cycles.
bool read(uint16_t* angle);

}  // namespace as5047
