// Scalar type and 2-vector / 2x2-matrix helpers shared by every part of the model.
// On the AVR `double` is 32 bits anyway; naming the type makes the intent explicit.
#pragma once
#include <math.h>
#include <stdint.h>

namespace dwt {

#if defined(__AVR__)
typedef float real;
#else
typedef double real;
#endif

// Marks a helper that the step calls from several places: one out-of-line copy costs the
// AVR a call per use instead of a float-call sequence per use (flash is the scarce resource).
// Also marks a stage that the step calls once, but whose float temporaries, inlined, would
// outgrow the AVR's registers and the 64 bytes of frame that it reaches from Y: every
// spill beyond those costs an address adjustment before and after it.
#define DWT_OUTLINE __attribute__((noinline))
// Places one of the control step's float-heavy functions after the rest of the code, next
// to avr-libc's float routines: the linker script puts the .text.* input sections after
// .text, which holds all of LTO's output, and the libraries' .text.* come after ours.
// Within 4 KB of a routine, relaxation turns a call of it into an rcall, 2 bytes shorter
// (and a cycle faster). Kept to the functions with the most float calls per byte: past
// about 3.3 KB the section's first functions lose the reach.
#if defined(__AVR__)
#define DWT_NEAR_FLOAT __attribute__((section(".text.dwt_float")))
#else
#define DWT_NEAR_FLOAT
#endif

constexpr real kPi = real(3.14159265358979323846);
constexpr real kTwoPi = real(6.28318530717958647692);
constexpr real kHalfPi = real(1.57079632679489661923);

struct Vec2 {
  real a, b;  // [0], [1]: wheel 1/2, motor 1/2, or (v5, w5) depending on context
};

struct Mat2 {
  real m11, m12, m21, m22;
};

// sin and cos of one angle, carried together so that code which needs both (or needs
// them again next step) pays for the trigonometry once. On the AVR a sin() costs about
// as much as a dozen float multiplies.
struct SinCos {
  real s, c;
};
inline SinCos sincos_of(real angle) { return {real(sin(angle)), real(cos(angle))}; }
// The same for the control step. On the AVR: a quarter-wave table (129 entries, 258 bytes
// of flash) with linear interpolation, |error| < 6e-5 (a direction error that does not
// accumulate: the angle itself is integrated exactly), at a fraction of the cost of libm's
// sin() + cos(). Elsewhere it is sincos_of.
SinCos sincos_fast(real angle);
// The table method itself, on every platform (so that its accuracy is tested natively).
SinCos sincos_table(real angle);

constexpr Vec2 operator+(Vec2 x, Vec2 y) { return {x.a + y.a, x.b + y.b}; }
constexpr Vec2 operator-(Vec2 x, Vec2 y) { return {x.a - y.a, x.b - y.b}; }
constexpr Vec2 operator*(real s, Vec2 x) { return {s * x.a, s * x.b}; }
constexpr Vec2 operator*(const Mat2& m, Vec2 x) {
  return {m.m11 * x.a + m.m12 * x.b, m.m21 * x.a + m.m22 * x.b};
}
constexpr Mat2 operator*(real s, const Mat2& m) {
  return {s * m.m11, s * m.m12, s * m.m21, s * m.m22};
}
constexpr Mat2 operator*(const Mat2& p, const Mat2& q) {
  return {p.m11 * q.m11 + p.m12 * q.m21, p.m11 * q.m12 + p.m12 * q.m22,
          p.m21 * q.m11 + p.m22 * q.m21, p.m21 * q.m12 + p.m22 * q.m22};
}
constexpr real det(const Mat2& m) { return m.m11 * m.m22 - m.m12 * m.m21; }
// k adj(m): with k = 1 / det(m) the inverse.
constexpr Mat2 scaled_adjugate(const Mat2& m, real k) {
  return {k * m.m22, -k * m.m12, -k * m.m21, k * m.m11};
}
// Caller guarantees det(m) != 0 (I(alpha) and the motor-speed map never are singular).
constexpr Mat2 inverse(const Mat2& m) { return scaled_adjugate(m, real(1) / det(m)); }
constexpr real dot(Vec2 x, Vec2 y) { return x.a * y.a + x.b * y.b; }
// The smaller / larger of two (y when the compare fails, e.g. for a NaN x).
constexpr real min_of(real x, real y) { return x < y ? x : y; }
constexpr real max_of(real x, real y) { return x > y ? x : y; }

// Everything below that is constexpr is there so that the firmware, whose parameters are
// fixed, gets the configuration-time arithmetic done by the compiler (no code, no flash),
// while the host and the tests run the same functions at run time.

// x > 0, false for NaN. Out of line: on the AVR a float compare inline costs more flash
// than a call.
bool positive(real x);

// Sign-bit operations (inline bit masks on the AVR, no float compare call). abs_of(NaN)
// is NaN.
constexpr real abs_of(real x) { return __builtin_fabs(x); }

// Magnitude compares against a limit >= 0 (not NaN), false for a NaN x like the float
// compares they stand for. On the AVR they compare the bit patterns as integers (IEEE
// order for non-negative floats): ~10 cycles instead of a ~70-cycle __gtsf2/__ltsf2 call.
#if defined(__AVR__)
inline uint32_t bits_of(float x) {
  uint32_t b;
  __builtin_memcpy(&b, &x, 4);
  return b;
}
inline bool abs_above(float x, float limit) {  // |x| > limit
  const uint32_t m = bits_of(x) & 0x7fffffffUL;
  return m > bits_of(limit) && m <= 0x7f800000UL;
}
inline bool abs_below(float x, float limit) {  // |x| < limit
  return (bits_of(x) & 0x7fffffffUL) < bits_of(limit);
}
inline bool nonzero(float x) { return (bits_of(x) & 0x7fffffffUL) != 0; }  // true for NaN
// x < 0: the sign bit set and a nonzero magnitude (-0 is not negative).
inline bool negative(float x) { return bits_of(x) > 0x80000000UL; }
#else
inline bool abs_above(real x, real limit) { return abs_of(x) > limit; }
inline bool abs_below(real x, real limit) { return abs_of(x) < limit; }
inline bool nonzero(real x) { return x != 0; }
inline bool negative(real x) { return x < 0; }
#endif

// Clamps x to [-limit, limit]; limit >= 0. One compare; NaN passes through.
inline real clamp_abs(real x, real limit) {
  return abs_above(x, limit) ? real(__builtin_copysign(limit, x)) : x;
}
// x and y have the same sign bit.
inline bool same_sign(real x, real y) {
  return __builtin_signbit(x) ? __builtin_signbit(y) != 0 : __builtin_signbit(y) == 0;
}

}  // namespace dwt
