// The serial link (dwt/link.h): CRC-16/XMODEM, COBS framing, a byte-at-a-time decoder.
// Written for the AVR first: no heap, no tables (a 512-byte CRC table would cost a
// quarter of the firmware's RAM budget if placed in RAM, and flash is scarce too).
#include "dwt/link.h"

#if defined(__AVR__)
#include <util/crc16.h>
#endif

namespace dwt {
namespace link {

static_assert(sizeof(Telemetry) == 116, "Telemetry of schema version 3: 116 bytes");
static_assert(sizeof(StartCommand) == 7 && sizeof(ManualCommand) == 14 &&
                  sizeof(StopCommand) == 1 && sizeof(ConfigCommand) == 3 &&
                  sizeof(FrictionCommand) == 10,
              "command layouts are part of the protocol");
static_assert(sizeof(FrictionCommand) <= kMaxCommandPayload, "the robot's decoder takes it");
static_assert(sizeof(FrictionRecord) * 2 <= kFrictionPages && (kFrictionPages & 63) == 0,
              "the record's nibbles fit seq % 64 pages, which survive seq's wrap");

static inline uint16_t crc_update(uint16_t crc, uint8_t b) {
#if defined(__AVR__)
  return _crc_xmodem_update(crc, b);  // hand-written asm in avr-libc, ~25 cycles a byte
#else
  crc ^= uint16_t(b) << 8;
  for (uint8_t i = 0; i < 8; ++i)
    crc = (crc & 0x8000u) ? uint16_t((crc << 1) ^ 0x1021u) : uint16_t(crc << 1);
  return crc;
#endif
}

uint16_t crc16_xmodem(const uint8_t* data, size_t n) {
  uint16_t crc = 0;
  while (n--) crc = crc_update(crc, *data++);
  return crc;
}

// COBS over payload || crc(LE), streaming: the CRC is never copied next to the payload,
// so the caller's payload buffer needs no spare room.
size_t encode_frame(const uint8_t* payload, size_t n, uint8_t* out) {
  const uint16_t crc = crc16_xmodem(payload, n);
  const size_t m = n + 2;
  size_t code_at = 0, o = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < m; ++i) {
    const uint8_t b = i < n ? payload[i] : uint8_t(i == n ? crc : crc >> 8);
    if (b == 0) {
      out[code_at] = code;
      code_at = o++;
      code = 1;
    } else {
      out[o++] = b;
      // A full block of 254 bytes has no implied zero; start a new block only if data
      // follows, so the output is canonical COBS (no trailing 0x01 code).
      if (++code == 0xFF && i + 1 < m) {
        out[code_at] = code;
        code_at = o++;
        code = 1;
      }
    }
  }
  out[code_at] = code;
  out[o++] = 0;
  return o;
}

// With the payload one byte up, COBS changes no byte's position when there is no
// 254-byte block: every zero (and the leading slot) becomes the distance to the next zero
// or to the end. One pass from the end, carrying the distance.
size_t encode_frame_in_place(uint8_t* buf, size_t n) {
  const uint16_t crc = crc16_xmodem(buf + 1, n);
  buf[n + 1] = uint8_t(crc);
  buf[n + 2] = uint8_t(crc >> 8);
  buf[n + 3] = 0;
  uint8_t dist = 1;
  for (size_t i = n + 2; i > 0; --i) {
    if (buf[i] == 0) {
      buf[i] = dist;
      dist = 1;
    } else {
      ++dist;
    }
  }
  buf[0] = dist;
  return n + 4;
}

bool FrameDecoderBase::feed(uint8_t byte) {
  if (byte == 0) {  // delimiter: judge the frame
    bool good = false;
    if (len_ == 0 && code_ == 0) {
      // Nothing since the last delimiter: an idle or resync 0x00, not a frame.
    } else if (overflow_ || left_ != 0 || len_ < 3) {
      ++errors_;  // overlong, truncated block, or too short for type + CRC
    } else {
      const size_t n = len_ - 2;
      const uint16_t got = uint16_t(buf_[n] | (uint16_t(buf_[n + 1]) << 8));
      if (crc16_xmodem(buf_, n) == got) {
        size_ = n;
        good = true;
      } else {
        ++errors_;
      }
    }
    len_ = 0;
    code_ = left_ = 0;
    overflow_ = false;
    return good;
  }
  if (overflow_) return false;  // skip to the next delimiter
  if (left_ == 0) {  // a code byte
    // The previous block's implied zero is emitted only now, when we know it was not the
    // last block (the last block's zero is the frame end, not data).
    if (code_ != 0 && code_ != 0xFF) {
      if (len_ >= cap_) { overflow_ = true; return false; }
      buf_[len_++] = 0;
    }
    code_ = byte;
    left_ = uint8_t(byte - 1);
    return false;
  }
  if (len_ >= cap_) { overflow_ = true; return false; }
  buf_[len_++] = byte;
  --left_;
  return false;
}

}  // namespace link
}  // namespace dwt
