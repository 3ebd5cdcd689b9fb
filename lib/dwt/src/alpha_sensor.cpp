// The AS5047P's frames and the angle it reads (dwt/alpha_sensor.h).
#include "dwt/alpha_sensor.h"

namespace dwt {
namespace as5047 {

int16_t data_of(uint16_t frame) {
  uint8_t x = uint8_t(frame ^ (frame >> 8));  // the parity of 16 bits folded into 8, then 1
  x ^= uint8_t(x >> 4);
  x ^= uint8_t(x >> 2);
  x ^= uint8_t(x >> 1);
  if ((x & 1) || (frame & 0x4000)) return -1;
  return int16_t(frame & 0x3FFF);
}

}  // namespace as5047

namespace {
const real kRadPerCount = real(6.283185307179586 / 16384);

// The counts ahead of zero, mod a turn (0..16383), in alpha's sense.
uint16_t ahead(uint16_t angle, uint16_t zero, bool reversed) {
  const uint16_t d = uint16_t((angle - zero) & 0x3FFF);
  return reversed ? uint16_t(-d & 0x3FFF) : d;
}
// 0..8191 as they are, 8192..16383 as the counts behind: [-8192, 8192).
int16_t nearest(uint16_t d) { return d >= 8192 ? int16_t(d - 16384) : int16_t(d); }
}  // namespace

real alpha_of_reading(uint16_t angle, uint16_t zero, bool reversed) {
  return real(nearest(ahead(angle, zero, reversed))) * kRadPerCount;
}

real AlphaCounter::update(uint16_t angle, uint16_t zero, bool reversed) {
  const uint16_t d = ahead(angle, zero, reversed);
  if (started_) {
    counts_ += nearest(uint16_t((d - last_) & 0x3FFF));
  } else {
    counts_ = nearest(d);
    started_ = true;
  }
  last_ = d;
  return real(counts_) * kRadPerCount;
}

}  // namespace dwt
