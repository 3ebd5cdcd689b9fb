// The simulated AS5047P (sim/as5047p.cpp) and the SPI bus it shares (sim/spi_bus.h),
// without simavr: frames clocked by hand as the firmware's driver clocks them, with
// lib/dwt's frame helpers (dwt/alpha_sensor.h) as the firmware side. Expected frames are
// worked out here from the datasheet's layout: parities by counting bits, angles from
// reading = floor(zero + dir * alpha * 16384 / 2 pi) mod 16384.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include "../../sim/as5047p.cpp"
#include "../../sim/spi_bus.h"

#include <cmath>
#include <vector>

#include "dwt/alpha_sensor.h"

using namespace sim;
namespace as = dwt::as5047;

namespace {

// SPCR: SPE | MSTR, and CPOL (bit 3), CPHA (bit 2), DORD (bit 5) as a mode asks.
const uint8_t kMode0 = 0x50, kMode1 = 0x54, kMode2 = 0x58, kMode3 = 0x5C;
const uint8_t kLsbFirst = 0x20;

int ones(uint16_t v) {
  int n = 0;
  for (int i = 0; i < 16; ++i) n += (v >> i) & 1;
  return n;
}
// A frame with bit 15 set when bits 0-14 hold an odd number of ones (even parity).
uint16_t with_parity(uint16_t v15) {
  return uint16_t(ones(v15 & 0x7FFF) % 2 ? (v15 | 0x8000) : (v15 & 0x7FFF));
}
uint16_t read_of(uint16_t address) { return with_parity(uint16_t(0x4000 | address)); }
uint16_t answer(uint16_t data, bool ef) { return with_parity(uint16_t(data | (ef ? 0x4000 : 0))); }

struct Bench {
  double now = 0, alpha = 0;
  As5047p chip;
  explicit Bench(As5047p::Options o = As5047p::Options())
      : chip(o, As5047p::Hooks{[this] { return now; }, [this] { return alpha; }}) {
    chip.cs(true);  // CSn idles high
  }
  // bytes.size() bytes with CSn low; returns what came back, MSB first.
  uint32_t frame_bytes(const std::vector<uint8_t>& bytes, uint8_t spcr = kMode1) {
    chip.cs(false);
    now += 1e-6;
    uint32_t got = 0;
    for (uint8_t b : bytes) got = (got << 8) | chip.exchange(b, spcr);
    chip.cs(true);
    now += 1e-6;
    return got;
  }
  uint16_t frame(uint16_t command, uint8_t spcr = kMode1) {
    return uint16_t(frame_bytes({uint8_t(command >> 8), uint8_t(command)}, spcr));
  }
  // The firmware's reading of a control step: ERRFL, DIAAGC, ANGLECOM, NOP.
  std::vector<uint16_t> step() {
    return {frame(as::read_command(as::kErrfl)), frame(as::read_command(as::kDiaagc)),
            frame(as::read_command(as::kAngleCom)), frame(as::read_command(as::kNop))};
  }
};

}  // namespace

TEST_CASE("the commands the firmware sends are the datasheet's") {
  CHECK(read_of(As5047p::kErrfl) == 0x4001);
  CHECK(read_of(As5047p::kDiaagc) == 0xFFFC);
  CHECK(read_of(As5047p::kAngleCom) == 0xFFFF);
  CHECK(read_of(As5047p::kNop) == 0xC000);
  for (uint16_t a : {As5047p::kErrfl, As5047p::kDiaagc, As5047p::kMag, As5047p::kAngleCom})
    CHECK(as::read_command(a) == read_of(a));
}

TEST_CASE("answers come one frame late; the first frame after power-up answers 0") {
  Bench t;
  t.alpha = 1.0;  // 16384 / 2 pi = 2607.59... counts, floored: 2607
  CHECK(t.frame(read_of(As5047p::kDiaagc)) == 0x0000);
  CHECK(t.frame(read_of(As5047p::kMag)) == answer(0x0180, false));  // LF, AGC 0x80
  CHECK(t.frame(read_of(As5047p::kAngleCom)) == answer(0x1000, false));
  CHECK(t.frame(read_of(As5047p::kAngleUnc)) == answer(2607, false));
  CHECK(t.frame(read_of(As5047p::kNop)) == answer(2607, false));
  CHECK(t.frame(read_of(As5047p::kErrfl)) == 0x0000);  // NOP reads 0
  CHECK(t.frame(read_of(As5047p::kNop)) == 0x0000);    // no error so far: ERRFL 0
  CHECK(t.chip.stats().frames == 7);
  CHECK(t.chip.stats().angle_reads == 2);
  // Worked by hand: DIAAGC 0x0180 has 2 ones (PARD 0), MAG 0x1000 one (PARD 1).
  CHECK(answer(0x0180, false) == 0x0180);
  CHECK(answer(0x1000, false) == 0x9000);
}

TEST_CASE("the angle: zero, direction, wrap and floor") {
  struct Case { uint16_t zero; bool reversed; double alpha; uint16_t want; };
  const Case cases[] = {
      {5000, false, M_PI / 2, 9096},   // 5000 + 4096
      {5000, true, M_PI / 2, 904},     // 5000 - 4096
      {16000, false, M_PI / 2, 3712},  // 20096 - 16384
      {100, false, -M_PI / 2, 12388},  // -3996 + 16384
      {0, false, 1.0, 2607},           // 16384 / 2 pi = 2607.59..., floored
      {0, true, 1.0, 13776},           // floor(-2607.59) = -2608, + 16384
      {7, false, 2 * M_PI, 7},         // a whole turn
  };
  for (const Case& c : cases) {
    As5047p::Options o;
    o.zero = c.zero;
    o.reversed = c.reversed;
    Bench t(o);
    t.alpha = c.alpha;
    t.frame(read_of(As5047p::kAngleCom));
    const uint16_t f = t.frame(read_of(As5047p::kNop));
    CAPTURE(c.zero);
    CAPTURE(c.alpha);
    CHECK(f == answer(c.want, false));
    REQUIRE(as::data_of(f) == c.want);
    // The firmware's inverse gives alpha back within one count (on its [-pi, pi) branch).
    const double back = dwt::alpha_of_reading(uint16_t(as::data_of(f)), c.zero, c.reversed);
    CHECK(std::fabs(std::remainder(back - c.alpha, 2 * M_PI)) <= 2 * M_PI / 16384 + 1e-6);
  }
  CHECK(As5047p::reading(M_PI / 2, 5000, false) == 9096);
}

TEST_CASE("the angle is sampled when the ANGLECOM frame ends, not when it is shifted out") {
  Bench t;
  t.alpha = M_PI / 2;
  t.frame(read_of(As5047p::kAngleCom));
  t.alpha = M_PI;  // moves before the answer's frame
  CHECK(t.frame(read_of(As5047p::kNop)) == answer(4096, false));
}

TEST_CASE("a firmware step on a healthy sensor: every answer sound, DIAAGC ok") {
  As5047p::Options o;
  o.zero = 5000;
  Bench t(o);
  t.alpha = M_PI / 2;
  t.step();  // the first step's ERRFL answer is the power-up 0
  const std::vector<uint16_t> f = t.step();
  CHECK(f[0] == answer(0, false));  // the previous step's NOP
  CHECK(as::data_of(f[1]) == 0);    // ERRFL
  CHECK(as::diag_ok(uint16_t(as::data_of(f[2]))));
  CHECK(as::data_of(f[3]) == 9096);
  CHECK(t.chip.stats().mode_errors == 0);
  CHECK(t.chip.stats().parity_errors == 0);
  CHECK(t.chip.stats().framing_errors == 0);
}

TEST_CASE("a command with bad parity: PARERR, EF, ignored; reading ERRFL clears it") {
  Bench t;
  t.alpha = 1.0;
  const uint16_t bad = uint16_t(read_of(As5047p::kAngleCom) ^ 0x8000);  // PARC flipped
  t.frame(bad);
  CHECK(t.chip.stats().parity_errors == 1);
  CHECK(t.chip.stats().angle_reads == 0);  // not executed
  CHECK(t.chip.errfl() == As5047p::kParerr);
  // The next frame answers 0 with EF; the ones after it carry EF until ERRFL is read.
  CHECK(t.frame(read_of(As5047p::kDiaagc)) == answer(0, true));
  CHECK(t.frame(read_of(As5047p::kErrfl)) == answer(0x0180, true));
  CHECK(t.frame(read_of(As5047p::kDiaagc)) == answer(As5047p::kParerr, true));  // bit 2
  CHECK(t.chip.errfl() == 0);
  CHECK(t.frame(read_of(As5047p::kNop)) == answer(0x0180, false));
  // Worked by hand: 0 with EF is 0xC000 (one 1: PARD set); PARERR with EF, 0x4004.
  CHECK(answer(0, true) == 0xC000);
  CHECK(answer(As5047p::kParerr, true) == 0x4004);
}

TEST_CASE("after an earlier error the firmware's step sees EF on the ERRFL answer only") {
  Bench t;
  t.alpha = M_PI / 2;
  t.frame(uint16_t(read_of(As5047p::kNop) ^ 0x0001));  // a flipped bit: parity error
  const std::vector<uint16_t> f = t.step();
  CHECK(f[0] == answer(0, true));                     // the bad frame's answer
  CHECK(f[1] == answer(As5047p::kParerr, true));      // ERRFL, EF set
  CHECK(as::data_of(f[1]) == -1);
  CHECK(f[2] == answer(0x0180, false));               // clean from here
  CHECK(f[3] == answer(4096, false));
  CHECK(as::diag_ok(uint16_t(as::data_of(f[2]))));
}

TEST_CASE("a frame of other than 16 bits: FRERR, its command not executed") {
  for (size_t n : {size_t(0), size_t(1), size_t(3)}) {
    CAPTURE(n);
    Bench t;
    t.frame(read_of(As5047p::kMag));
    const std::vector<uint8_t> bytes = {0x7F, 0xFD, 0x12};  // READ MAG (14 ones, PARC 0)
    CHECK(read_of(As5047p::kMag) == 0x7FFD);
    const uint32_t got = t.frame_bytes(std::vector<uint8_t>(bytes.begin(), bytes.begin() + n));
    if (n == 3) CHECK((got & 0xFF) == 0x7F);  // past 16 bits: the frame's own first byte
    CHECK(t.chip.stats().framing_errors == 1);
    CHECK(t.chip.errfl() == As5047p::kFrerr);
    CHECK(t.frame(read_of(As5047p::kErrfl)) == answer(0, true));
    CHECK(t.frame(read_of(As5047p::kNop)) == answer(As5047p::kFrerr, true));
    CHECK(t.frame(read_of(As5047p::kNop)) == answer(0, false));
  }
}

TEST_CASE("any other address, or a write: INVCOMM, answer 0 with EF") {
  Bench t;
  t.frame(read_of(0x1234));
  CHECK(t.chip.errfl() == As5047p::kInvcomm);
  CHECK(t.frame(read_of(As5047p::kErrfl)) == answer(0, true));
  CHECK(t.frame(read_of(As5047p::kNop)) == answer(As5047p::kInvcomm, true));
  t.frame(with_parity(0x0018));  // a write of SETTINGS1: not modelled
  CHECK(t.chip.errfl() == As5047p::kInvcomm);
  CHECK(t.chip.stats().invalid_commands == 2);
  t.frame(read_of(As5047p::kErrfl));
  t.frame(0x0000);  // NOP as a write: no error
  CHECK(t.chip.errfl() == 0);
}

TEST_CASE("SPI modes 0 and 2: MISO one bit late; the command still taken") {
  for (uint8_t spcr : {kMode0, kMode2}) {
    CAPTURE(int(spcr));
    Bench t;
    t.frame(read_of(As5047p::kDiaagc));
    // The answer 0x0180 arrives shifted right by one, a 0 in front: 0x00C0, which even
    // passes the parity check (2 ones) but not LF.
    const uint16_t got = t.frame(read_of(As5047p::kMag), spcr);
    CHECK(got == (answer(0x0180, false) >> 1));
    CHECK(as::data_of(got) == 0x00C0);
    CHECK_FALSE(as::diag_ok(uint16_t(as::data_of(got))));
    CHECK(t.chip.stats().mode_errors == 2);
    CHECK(t.frame(read_of(As5047p::kNop)) == answer(0x1000, false));  // MAG was read
    CHECK(t.chip.stats().parity_errors == 0);
  }
}

TEST_CASE("SPI mode 3: MOSI one bit late as well: another command, or a parity error") {
  Bench t;
  t.frame(read_of(As5047p::kDiaagc));  // leaves MOSI low (0xFFFC's last bit)
  // READ DIAAGC 0xFFFC taken as 0x7FFE: READ ANGLEUNC with sound parity (14 ones).
  t.alpha = M_PI / 2;
  const uint16_t got = t.frame(read_of(As5047p::kDiaagc), kMode3);
  CHECK(got == (answer(0x0180, false) >> 1));  // MISO late as in modes 0 and 2
  CHECK(t.chip.stats().angle_reads == 1);
  CHECK(t.frame(read_of(As5047p::kNop)) == answer(4096, false));
  // READ ERRFL 0x4001 taken as 0x2000 (MOSI left low): one 1, a parity error.
  t.frame(read_of(As5047p::kErrfl), kMode3);
  CHECK(t.chip.stats().parity_errors == 1);
  CHECK(t.chip.stats().mode_errors == 4);
}

TEST_CASE("LSB first: every byte reversed both ways") {
  Bench t;
  t.frame(read_of(As5047p::kDiaagc));
  // 0x01 0x80 comes back as 0x80 0x01; READ ERRFL's 0x40 0x01 arrives as 0x02 0x80, a
  // write of 0x0280 (2 ones, sound parity): INVCOMM.
  CHECK(t.frame(read_of(As5047p::kErrfl), kMode1 | kLsbFirst) == 0x8001);
  CHECK(t.chip.errfl() == As5047p::kInvcomm);
  CHECK(t.chip.stats().mode_errors == 2);
}

TEST_CASE("the magnet lost: MAGL with AGC 0xFF, MAG 0, a noisy angle") {
  As5047p::Options o;
  o.fail_at = 1.0;
  Bench t(o);
  t.alpha = 0.5;
  t.step();
  std::vector<uint16_t> f = t.step();
  CHECK(as::diag_ok(uint16_t(as::data_of(f[2]))));
  t.now = 1.0;
  f = t.step();
  const uint16_t diag = uint16_t(as::data_of(f[2]));
  CHECK(diag == 0x09FF);  // MAGL (bit 11) | LF (bit 8) | AGC 0xFF
  CHECK_FALSE(as::diag_ok(diag));
  CHECK(f[2] == 0x09FF);  // 10 ones: PARD 0
  t.frame(read_of(As5047p::kMag));
  CHECK(t.frame(read_of(As5047p::kNop)) == 0x0000);
  // The angle: sound frames, but not alpha's, and not frozen.
  std::vector<int> angles;
  for (int i = 0; i < 4; ++i) angles.push_back(as::data_of(t.step()[3]));
  const int healthy = As5047p::reading(0.5, 0, false);
  CHECK(angles[0] >= 0);
  CHECK(angles[0] != angles[1]);
  CHECK(angles[1] != angles[2]);
  CHECK((angles[0] != healthy || angles[1] != healthy));
  CHECK(t.chip.errfl() == 0);  // not a communication error
}

TEST_CASE("CSn times: the shortest high time between frames and lead to the first byte") {
  Bench t;
  CHECK(t.chip.stats().csn_high_min_s < 0);  // none yet
  t.frame(read_of(As5047p::kNop));  // 1 us low before the bytes, 1 us high after
  t.now += 0.5e-6;
  t.frame(read_of(As5047p::kNop));
  t.now += 4e-6;
  t.frame(read_of(As5047p::kNop));
  CHECK(t.chip.stats().csn_high_min_s == doctest::Approx(1.5e-6));
  CHECK(t.chip.stats().csn_lead_min_s == doctest::Approx(1e-6));
}

TEST_CASE("the bus: the selected slave's MISO, 0 with none, the AND and a conflict with two") {
  Bench t;
  bool other_selected = false;
  SpiBus bus;
  bus.add({[&] { return t.chip.selected(); },
           [&](uint8_t m, uint8_t s) { return t.chip.exchange(m, s); }});
  bus.add({[&] { return other_selected; }, [](uint8_t, uint8_t) { return uint8_t(0xF0); }});
  CHECK(bus.exchange(0xC0, kMode1) == 0);
  other_selected = true;
  CHECK(bus.exchange(0xC0, kMode1) == 0xF0);
  CHECK(bus.conflicts() == 0);
  other_selected = false;
  t.chip.cs(false);
  t.chip.exchange(0x7F, kMode1);  // READ MAG, through the chip directly
  t.chip.exchange(0xFD, kMode1);
  t.chip.cs(true);
  t.chip.cs(false);
  CHECK(bus.exchange(0xC0, kMode1) == 0x90);  // MAG's answer 0x9000, high byte
  other_selected = true;
  CHECK(bus.exchange(0x00, kMode1) == (0x00 & 0xF0));
  CHECK(bus.conflicts() == 1);
  t.chip.cs(true);
}
