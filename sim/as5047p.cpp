// AS5047P model: frames, pipelined answers, ERRFL, the registers the firmware reads, SPI
// mode errors (as5047p.h says what was chosen where the facts leave it open).
#include "as5047p.h"

#include <cmath>

namespace sim {

namespace {
const uint8_t kCpol = 1u << 3, kCpha = 1u << 2, kDord = 1u << 5;  // SPCR

bool odd_parity(uint16_t v) {
  int n = 0;
  for (; v; v &= uint16_t(v - 1)) ++n;
  return n & 1;
}

uint8_t reversed_bits(uint8_t b) {
  uint8_t r = 0;
  for (int i = 0; i < 8; ++i) r = uint8_t(r | (((b >> i) & 1) << (7 - i)));
  return r;
}
}  // namespace

uint16_t As5047p::reading(double alpha, uint16_t zero, bool reversed) {
  const double counts = (reversed ? -alpha : alpha) * 16384.0 / (2 * M_PI);
  const double f = std::floor(double(zero) + counts);
  return uint16_t(int64_t(f - 16384.0 * std::floor(f / 16384.0)) & 0x3FFF);
}

bool As5047p::magnet_lost() const { return o_.fail_at >= 0 && h_.now_s() >= o_.fail_at; }

void As5047p::cs(bool high) {
  if (high != selected_) return;  // no edge
  const double now = h_.now_s();
  if (high) {
    selected_ = false;
    rose_s_ = now;
    end_frame();
    return;
  }
  selected_ = true;
  if (rose_s_ >= 0 && (st_.csn_high_min_s < 0 || now - rose_s_ < st_.csn_high_min_s))
    st_.csn_high_min_s = now - rose_s_;
  fell_s_ = now;
  shift_ = answer_;
  bits_ = 0;
  miso_bit_ = false;  // MISO leaves high impedance low, before the first rising edge
}

uint8_t As5047p::exchange(uint8_t mosi, uint8_t spcr) {
  if (!selected_) return 0;
  if (bits_ == 0) {
    const double lead = h_.now_s() - fell_s_;
    if (st_.csn_lead_min_s < 0 || lead < st_.csn_lead_min_s) st_.csn_lead_min_s = lead;
  }
  const bool lsb_first = spcr & kDord;
  const bool cpol = spcr & kCpol, cpha = spcr & kCpha;
  const bool late = cpol || !cpha;  // any mode but 1: MISO one bit late (as5047p.h)
  if (lsb_first || late) ++st_.mode_errors;
  // Both directions in wire order, the first bit on the wire as bit 7.
  const uint8_t mosi_wire = lsb_first ? reversed_bits(mosi) : mosi;
  const uint8_t in = (cpol && cpha) ? uint8_t((mosi_bit_ << 7) | (mosi_wire >> 1)) : mosi_wire;
  mosi_bit_ = mosi_wire & 1;
  const uint8_t out = uint8_t(shift_ >> 8);
  const uint8_t miso_wire = late ? uint8_t((miso_bit_ << 7) | (out >> 1)) : out;
  miso_bit_ = out & 1;
  shift_ = uint16_t((shift_ << 8) | in);
  bits_ += 8;
  return lsb_first ? reversed_bits(miso_wire) : miso_wire;
}

// CSn rose: a whole 16-bit frame is executed, anything else is a framing error.
void As5047p::end_frame() {
  ++st_.frames;
  if (bits_ == 16) {
    execute(shift_);
    return;
  }
  ++st_.framing_errors;
  errfl_ |= kFrerr;
  latch(0, true);
}

void As5047p::execute(uint16_t command) {
  if (odd_parity(command)) {
    ++st_.parity_errors;
    errfl_ |= kParerr;
    latch(0, true);
    return;
  }
  const uint16_t address = command & 0x3FFF;
  if (!(command & 0x4000)) {  // a write: not modelled, but 0x0000 is the NOP
    if (address != kNop) {
      ++st_.invalid_commands;
      errfl_ |= kInvcomm;
    }
    latch(0, errfl_ != 0);
    return;
  }
  if (address == kErrfl) {  // reading ERRFL clears it; its answer still says it was set
    const uint16_t e = errfl_;
    errfl_ = 0;
    latch(e, e != 0);
    return;
  }
  const uint16_t data = read_register(address);
  latch(data, errfl_ != 0);
}

uint16_t As5047p::read_register(uint16_t address) {
  const bool lost = magnet_lost();
  switch (address) {
    case kNop: return 0;
    case kDiaagc: return lost ? uint16_t(kLf | kMagl | 0xFF) : uint16_t(kLf | kAgcHealthy);
    case kMag: return lost ? 0 : kMagHealthy;
    case kAngleUnc:
    case kAngleCom:
      ++st_.angle_reads;
      if (lost) {
        noise_ ^= noise_ << 13;
        noise_ ^= noise_ >> 17;
        noise_ ^= noise_ << 5;
        return uint16_t(noise_ & 0x3FFF);
      }
      return reading(h_.alpha(), o_.zero, o_.reversed);
    default:
      ++st_.invalid_commands;
      errfl_ |= kInvcomm;
      return 0;
  }
}

void As5047p::latch(uint16_t data, bool ef) {
  uint16_t v = uint16_t((data & 0x3FFF) | (ef ? 0x4000 : 0));
  if (odd_parity(v)) v |= 0x8000;
  answer_ = v;
}

}  // namespace sim
