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

real alpha_of_reading(uint16_t angle, uint16_t zero, bool reversed) {
  uint16_t d = uint16_t((angle - zero) & 0x3FFF);
  if (reversed) d = uint16_t(-d & 0x3FFF);
  // 0..8191 ahead of zero, 8192..16383 behind it: [-8192, 8192) counts, [-pi, pi).
  const int16_t signed_counts = d >= 8192 ? int16_t(d - 16384) : int16_t(d);
  return real(signed_counts) * real(6.283185307179586 / 16384);
}

}  // namespace dwt
