// sincos_fast: the control step's only trigonometry; and positive().
#include "dwt/real.h"

#include <string.h>
#if defined(__AVR__)
#include <avr/pgmspace.h>
#else  // the table also builds natively, so that its accuracy is tested there
#define PROGMEM
#define pgm_read_word(p) (*(p))
#endif

namespace dwt {

bool positive(real x) { return x > 0; }

namespace {

// round(65536 sin(k pi / 256)), k = 0..128 (the last one held to 65535): a quarter wave
// in 128 intervals.
const uint16_t kQuarterSine[129] PROGMEM = {
    0, 804, 1608, 2412, 3216, 4019, 4821, 5623, 6424, 7224, 8022, 8820,
    9616, 10411, 11204, 11996, 12785, 13573, 14359, 15143, 15924, 16703, 17479, 18253,
    19024, 19792, 20557, 21320, 22078, 22834, 23586, 24335, 25080, 25821, 26558, 27291,
    28020, 28745, 29466, 30182, 30893, 31600, 32303, 33000, 33692, 34380, 35062, 35738,
    36410, 37076, 37736, 38391, 39040, 39683, 40320, 40951, 41576, 42194, 42806, 43412,
    44011, 44604, 45190, 45769, 46341, 46906, 47464, 48015, 48559, 49095, 49624, 50146,
    50660, 51166, 51665, 52156, 52639, 53114, 53581, 54040, 54491, 54934, 55368, 55794,
    56212, 56621, 57022, 57414, 57798, 58172, 58538, 58896, 59244, 59583, 59914, 60235,
    60547, 60851, 61145, 61429, 61705, 61971, 62228, 62476, 62714, 62943, 63162, 63372,
    63572, 63763, 63944, 64115, 64277, 64429, 64571, 64704, 64827, 64940, 65043, 65137,
    65220, 65294, 65358, 65413, 65457, 65492, 65516, 65531, 65535,
};

// sin of table step `step` (512 per turn) plus frac/512 of a step, times 65536. Linear
// interpolation error <= (2 pi / 512)^2 / 8 = 1.9e-5.
int32_t quarter_lookup(uint16_t step, uint16_t frac) {
  const uint8_t j = step & 127;
  const bool falling = step & 128;  // second and fourth quarters run the table backwards
  const uint16_t a = pgm_read_word(&kQuarterSine[falling ? 128 - j : j]);
  const uint16_t b = pgm_read_word(&kQuarterSine[falling ? 127 - j : j + 1]);
  const int32_t v = int32_t(a) + ((int32_t(int16_t(b - a)) * frac) >> 9);
  return (step & 256) ? -v : v;
}

// v / 65536 as a float: convert, then take 16 off the exponent instead of multiplying.
float from_q16(int32_t v) {
  float f = float(v);
  uint32_t bits;
  memcpy(&bits, &f, 4);
  if (bits & 0x7f800000UL) bits -= uint32_t(16) << 23;
  memcpy(&f, &bits, 4);
  return f;
}

// |x| < 2^30 (false for NaN); on the AVR from the bits, without a float compare.
#if defined(__AVR__)
bool below_2e30(float x) {
  uint32_t bits;
  memcpy(&bits, &x, 4);
  return (bits & 0x7fffffffUL) < 0x4e800000UL;
}
#else
bool below_2e30(real x) { return x > -1073741824.0 && x < 1073741824.0; }
#endif

}  // namespace

// The phase is in units of 2 pi / (512 * 512), half a table step's 1/256: unsigned
// wrap-around is the reduction mod 2 pi and the truncation to a unit adds less than
// 2.4e-5 rad, so |error| < 6e-5 in all (with the interpolation's 1.9e-5 and the table's
// and the interpolation's rounding, 7.6e-6 and 1.5e-5).
// Next to the float routines (DWT_NEAR_FLOAT).
DWT_NEAR_FLOAT SinCos sincos_table(real angle) {
  const real per_unit = real(512.0 * 512.0 / 6.283185307179586);
  real x = angle * per_unit;
  if (!below_2e30(x)) {  // beyond 4000 turns: reduce first
    if (!(x == x)) return {angle, angle};          // NaN in, NaN out
    if (!(angle > real(-1e9) && angle < real(1e9))) return {0, 1};  // no phase left
    angle -= kTwoPi * real(int32_t(angle * real(1 / 6.283185307179586)));
    x = angle * per_unit;
  }
  // int32_t() truncates towards zero: less than one unit either way.
  const uint32_t phase = uint32_t(int32_t(x));
  const uint16_t step = uint16_t(phase >> 9) & 511;
  const uint16_t frac = uint16_t(phase) & 511;
  return {from_q16(quarter_lookup(step, frac)), from_q16(quarter_lookup((step + 128) & 511, frac))};
}

#if defined(__AVR__)
SinCos sincos_fast(real angle) { return sincos_table(angle); }
#else
SinCos sincos_fast(real angle) { return sincos_of(angle); }
#endif

}  // namespace dwt
