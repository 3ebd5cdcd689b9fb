// AS5047P over the shared hardware SPI (spi.h): mode 1 (CPOL 0, CPHA 1) for its frames,
// mode 0 again for the MAX3421E after them; fosc/2 = 8 MHz, within its 10 MHz.
#include "as5047.h"

#include <avr/io.h>
#include <dwt/alpha_sensor.h>

#include "port.h"
#include "spi.h"

namespace as5047 {
namespace {
using namespace dwt::as5047;
// The four commands of a reading, folded by the compiler.
constexpr uint16_t kReadErrfl = read_command(kErrfl);
constexpr uint16_t kReadDiaagc = read_command(kDiaagc);
constexpr uint16_t kReadAngle = read_command(kAngleCom);
constexpr uint16_t kReadNop = read_command(kNop);
static_assert(kReadAngle == 0xFFFF && kReadDiaagc == 0xFFFC, "the datasheet's commands");

using spi::xfer;

// One 16-bit frame: the command out, the answer to the previous frame's command in. The
// chip wants 350 ns from CSn falling to the first clock edge (the SPDR write alone comes
// 250 ns after it: 4 cycles more) and 350 ns of CSn high between frames (the call and
// return alone give 800 ns).
uint16_t frame(uint16_t command) {
  port::write(pins::kAlphaCs, false);
  __builtin_avr_delay_cycles(4);
  const uint8_t hi = xfer(uint8_t(command >> 8));
  const uint8_t lo = xfer(uint8_t(command));
  port::write(pins::kAlphaCs, true);
  return uint16_t((hi << 8) | lo);
}
}  // namespace

void init(bool enabled) {
  if (enabled) {
    port::write(pins::kAlphaCs, true);  // high before it becomes an output
    port::ddr_reg(pins::kAlphaCs) |= port::mask(pins::kAlphaCs);
    spi::init();
  } else {
    port::input(pins::kAlphaCs);
  }
}

bool read(uint16_t* angle) {
  SPCR |= _BV(CPHA);
  // Reading ERRFL clears an error an earlier frame left (a glitch would otherwise keep EF
  // set in every answer); its own answer, one frame later, is not looked at.
  frame(kReadErrfl);
  frame(kReadDiaagc);
  const int16_t diag = data_of(frame(kReadAngle));
  const int16_t a = data_of(frame(kReadNop));
  SPCR &= uint8_t(~_BV(CPHA));
  if (diag < 0 || a < 0 || !diag_ok(uint16_t(diag))) return false;
  *angle = uint16_t(a);
  return true;
}

}  // namespace as5047
