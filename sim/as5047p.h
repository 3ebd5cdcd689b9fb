// Behavioural model of the AS5047P magnetic angle sensor's SPI side: the alpha sensor on
// the carrier-chassis joint (firmware/pins.h kAlphaCs). Independent of simavr: the glue
// (alpha_sensor.cpp) feeds it CSn edges and the bus's bytes; a native test does the same
// by hand (test/test_as5047p_model).
//
// Frames (16 bits, MSB first, CSn low): a command is bit 15 PARC (even parity over bits
// 0-14), bit 14 RW (1 = read), bits 0-13 the address; an answer is bit 15 PARD, bit 14 EF,
// bits 0-13 the data. The answer to a command comes in the next frame: it is latched when
// the command's frame ends (CSn rising) and shifted out during the next one.
//
// Modelling choices where the datasheet facts leave it open:
//  - The interface is a 16-bit shift register: loaded with the latched answer when CSn
//    falls, it shifts MISO out and MOSI in, so past 16 bits MISO carries the frame's own
//    first bits (as in a daisy chain). A frame of other than 16 bits sets FRERR; its
//    command is not executed and the next frame answers 0 (with EF).
//  - A write (RW = 0) is not modelled (the firmware never writes): INVCOMM, answer 0.
//    0x0000 (a NOP written) is a NOP.
//  - SPI mode: the chip drives MISO on SCK's rising edges and samples MOSI on its falling
//    ones (mode 1). In another mode, where the master and the chip act on the same edge,
//    the sampling side gets the bit from before the edge (hold time met, the new bit not
//    yet there). Worked through the edges, every other mode (0, 2, 3) gives the master
//    MISO one bit late: the byte shifted right by one, its top bit the MISO level before
//    the byte (the previous byte's last bit in the frame, 0 at its start) and its last bit
//    lost; mode 3 also gives the chip MOSI one bit late (its top bit the MOSI level left
//    by the byte before). DORD = 1 (LSB first) reverses the bits of both. Each such byte
//    is a mode error.
//  - Magnet lost (fail_at): DIAAGC reads MAGL with AGC = 0xFF (LF stays 1), MAG 0, the
//    angle noise (a fixed-seed xorshift, the same every run): a CORDIC fed no field.
//  - The sensor has its own supply: nothing here resets with the AVR.
#pragma once
#include <stdint.h>

#include <functional>

namespace sim {

class As5047p {
 public:
  enum : uint16_t { kNop = 0x0000, kErrfl = 0x0001, kDiaagc = 0x3FFC, kMag = 0x3FFD,
                    kAngleUnc = 0x3FFE, kAngleCom = 0x3FFF };
  enum : uint16_t { kFrerr = 1u << 0, kInvcomm = 1u << 1, kParerr = 1u << 2 };
  enum : uint16_t { kLf = 1u << 8, kCof = 1u << 9, kMagh = 1u << 10, kMagl = 1u << 11 };
  static const uint16_t kAgcHealthy = 0x80, kMagHealthy = 0x1000;

  struct Options {
    uint16_t zero = 0;     // the angle read at alpha = 0, 0..16383
    bool reversed = false;  // the angle grows as alpha decreases
    double fail_at = -1;   // [s] the magnet lost from then on (< 0: never)
  };
  struct Hooks {
    std::function<double()> now_s;  // simulated time [s]
    std::function<double()> alpha;  // the joint's true alpha [rad]
  };
  struct Stats {
    uint64_t frames = 0, angle_reads = 0, mode_errors = 0, parity_errors = 0;
    uint64_t framing_errors = 0, invalid_commands = 0;
    // The shortest CSn high between two frames and CSn falling to the frame's first byte
    // (the byte's SPDR write) [s]; < 0 until seen. Measured only: nothing is refused.
    double csn_high_min_s = -1, csn_lead_min_s = -1;
  };

  As5047p(const Options& o, const Hooks& h) : o_(o), h_(h) {}

  void cs(bool high);  // a CSn level (the same level again is no edge)
  bool selected() const { return selected_; }
  uint8_t exchange(uint8_t mosi, uint8_t spcr);  // one byte while selected

  const Stats& stats() const { return st_; }
  uint16_t errfl() const { return errfl_; }
  bool magnet_lost() const;
  // ANGLECOM for a given alpha: floor(zero + dir * alpha * 16384 / 2 pi) mod 16384.
  static uint16_t reading(double alpha, uint16_t zero, bool reversed);

 private:
  void end_frame();
  void execute(uint16_t command);
  uint16_t read_register(uint16_t address);
  void latch(uint16_t data, bool ef);

  Options o_;
  Hooks h_;
  bool selected_ = false;
  uint16_t shift_ = 0;   // the interface's shift register
  int bits_ = 0;         // clocked in this frame
  uint16_t answer_ = 0;  // latched for the next frame (0 after power-up)
  uint16_t errfl_ = 0;
  bool miso_bit_ = false, mosi_bit_ = false;  // the levels the last byte left
  uint32_t noise_ = 0x2545F491u;
  double rose_s_ = -1, fell_s_ = -1;
  Stats st_;
};

}  // namespace sim
