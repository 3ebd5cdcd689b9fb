// The encoder on alpha that the report's §5 lacked: an AS5047P magnetic angle sensor on
// the joint between the planet-carrier and the chassis (14 bits a turn, SPI mode 1).
// Its frames and its angle, as pure functions: the firmware's driver (firmware/as5047.cpp)
// clocks the bits, and the native tests check these against the datasheet's layout.
#pragma once
#include <stdint.h>

#include "real.h"

namespace dwt {
namespace as5047 {

// Command frame: bit 15 even parity over bits 0-14, bit 14 read, bits 0-13 the address.
// Read data frame: bit 15 even parity over bits 0-14, bit 14 EF (the previous command
// had an error), bits 0-13 the data. The answer to a command comes in the next frame.
const uint16_t kErrfl = 0x0001;     // error register, cleared by reading it
const uint16_t kDiaagc = 0x3FFC;    // diagnostics: AGC 0-7, LF 8, COF 9, MAGH 10, MAGL 11
const uint16_t kAngleCom = 0x3FFF;  // the angle with dynamic angle error compensation
const uint16_t kNop = 0x0000;

// The even parity bit of bits 0-14 of v (1 when they hold an odd number of ones).
constexpr uint16_t parity15(uint16_t v, uint8_t bits = 15) {
  return bits == 0 ? 0 : uint16_t(((v & 1) ^ parity15(uint16_t(v >> 1), uint8_t(bits - 1))));
}
// The read command of a register, parity included (ANGLECOM: 0xFFFF, DIAAGC: 0xFFFC).
constexpr uint16_t read_command(uint16_t address) {
  return uint16_t((parity15(uint16_t(0x4000 | address)) << 15) | 0x4000 | address);
}
// A read data frame's 14 data bits, or -1 when the frame is not to be trusted: the parity
// of all 16 bits is odd (a flipped bit), or EF is set.
int16_t data_of(uint16_t frame);
// DIAAGC says the angle is good: the offset loop has finished (LF) and neither the magnet
// (MAGH, MAGL) nor the CORDIC (COF) is out of range. An all-zero frame (MISO held low:
// no sensor) fails on LF.
constexpr bool diag_ok(uint16_t diaagc) { return (diaagc & 0x0F00) == 0x0100; }

}  // namespace as5047

// alpha in [-pi, pi) from an angle reading (0..16383, 16384 a turn), the reading at
// alpha = 0 and whether the sensor's angle grows as alpha decreases.
real alpha_of_reading(uint16_t angle, uint16_t zero, bool reversed);

// alpha continuous over whole turns from successive readings, as ControlLoop::measure_alpha
// takes it: each reading is put on the branch nearest the last one (alpha turns by far
// less than half a turn between two readings, missed ones included), in integers, so that
// the control step pays for one conversion and one multiply. The first reading after
// construction or restart() starts on alpha_of_reading's branch.
class AlphaCounter {
 public:
  void restart() { started_ = false; }
  real update(uint16_t angle, uint16_t zero, bool reversed);

 private:
  int32_t counts_ = 0;  // since zero, whole turns included
  uint16_t last_ = 0;   // the last reading's counts ahead of zero, mod a turn
  bool started_ = false;
};

}  // namespace dwt
