// The serial link: CRC catalogue value, COBS round trips, rejection of damaged frames.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <dwt/link.h>

#include <string.h>
#include <vector>

using namespace dwt::link;

namespace {

std::vector<uint8_t> encode(const std::vector<uint8_t>& p) {
  std::vector<uint8_t> out(p.size() + 5 + p.size() / 254);
  out.resize(encode_frame(p.data(), p.size(), out.data()));
  return out;
}

// Feeds a whole byte stream; returns the payloads of the good frames.
std::vector<std::vector<uint8_t>> decode(FrameDecoderBase& d, const std::vector<uint8_t>& s) {
  std::vector<std::vector<uint8_t>> frames;
  for (uint8_t b : s)
    if (d.feed(b)) frames.emplace_back(d.payload(), d.payload() + d.size());
  return frames;
}

void round_trip(const std::vector<uint8_t>& p) {
  const auto enc = encode(p);
  CHECK(enc.back() == 0);
  for (size_t i = 0; i + 1 < enc.size(); ++i) CHECK(enc[i] != 0);  // COBS: no zero inside
  CHECK(enc.size() <= p.size() + 5 + p.size() / 254);
  FrameDecoder d;
  const auto frames = decode(d, enc);
  REQUIRE(frames.size() == 1);
  CHECK(frames[0] == p);
  CHECK(d.errors() == 0);
}

}  // namespace

TEST_CASE("CRC-16/XMODEM catalogue check value") {
  const char* s = "123456789";
  CHECK(crc16_xmodem(reinterpret_cast<const uint8_t*>(s), 9) == 0x31C3);
  CHECK(crc16_xmodem(nullptr, 0) == 0);
}

TEST_CASE("frame layout: COBS(payload || CRC little-endian) 0x00") {
  const std::vector<uint8_t> p = {0x12};  // a Stop command
  const uint16_t crc = crc16_xmodem(p.data(), 1);
  const auto enc = encode(p);
  // No zero in 0x12, crc: one block of three bytes.
  REQUIRE((crc & 0xFF) != 0);  // else this layout check would not apply
  REQUIRE((crc >> 8) != 0);
  {
    REQUIRE(enc.size() == 5);
    CHECK(enc[0] == 4);
    CHECK(enc[1] == 0x12);
    CHECK(enc[2] == (crc & 0xFF));
    CHECK(enc[3] == (crc >> 8));
    CHECK(enc[4] == 0);
  }
}

TEST_CASE("COBS round trips") {
  round_trip({0x01});
  round_trip({0x00});
  round_trip({0x00, 0x00, 0x00});
  round_trip({0x11, 0x00, 0x22, 0x00});
  std::vector<uint8_t> p;
  for (size_t n : {1, 2, 100, 114, 126, 127, 128}) {  // 128 = kMaxPayload
    p.assign(n, 0);
    for (size_t i = 0; i < n; ++i) p[i] = uint8_t(i * 37 + 1);
    round_trip(p);
    p.assign(n, 0);
    round_trip(p);
  }
}

TEST_CASE("COBS runs of 254 and more non-zero bytes") {
  // The decoder only holds kMaxPayload bytes, so long runs go through the encoder and a
  // reference COBS decoder here; runs that fit go through FrameDecoder too.
  auto cobs_decode = [](const std::vector<uint8_t>& e) {
    std::vector<uint8_t> out;
    size_t i = 0;
    while (i < e.size() - 1) {
      const uint8_t code = e[i++];
      REQUIRE(code != 0);
      for (uint8_t k = 1; k < code; ++k) out.push_back(e[i++]);
      if (code != 0xFF && i < e.size() - 1) out.push_back(0);
    }
    return out;
  };
  for (size_t n : {252, 253, 254, 255, 256, 508, 600}) {
    std::vector<uint8_t> p(n, 0xA5);
    const auto enc = encode(p);
    CHECK(enc.size() <= n + 5 + n / 254);
    for (size_t i = 0; i + 1 < enc.size(); ++i) CHECK(enc[i] != 0);
    const auto dec = cobs_decode(enc);
    REQUIRE(dec.size() == n + 2);
    CHECK(std::vector<uint8_t>(dec.begin(), dec.begin() + n) == p);
    const uint16_t crc = crc16_xmodem(p.data(), n);
    CHECK(dec[n] == (crc & 0xFF));
    CHECK(dec[n + 1] == (crc >> 8));
  }
  // Exactly 254 non-zero bytes of payload+CRC: one 0xFF block, no trailing code byte.
  std::vector<uint8_t> p(252, 0x5A);
  const uint16_t crc = crc16_xmodem(p.data(), p.size());
  REQUIRE((crc & 0xFF) != 0);  // else the 254 bytes would not all be non-zero
  REQUIRE((crc >> 8) != 0);
  {
    const auto enc = encode(p);
    CHECK(enc.size() == 256);
    CHECK(enc[0] == 0xFF);
  }
}

TEST_CASE("in-place encoding gives the same frame") {
  for (size_t n : {1, 2, 13, 114, 200, 252}) {
    for (int pattern = 0; pattern < 4; ++pattern) {
      std::vector<uint8_t> p(n);
      for (size_t i = 0; i < n; ++i)
        p[i] = pattern == 0 ? 0 : pattern == 1 ? 0x77 : pattern == 2 ? uint8_t(i % 3 ? i : 0)
                                                                     : uint8_t(i * 101);
      std::vector<uint8_t> buf(n + 4, 0xEE);
      memcpy(buf.data() + 1, p.data(), n);
      CHECK(encode_frame_in_place(buf.data(), n) == n + 4);
      CHECK(buf == encode(p));
    }
  }
}

TEST_CASE("decoder: a flipped bit is rejected and counted") {
  std::vector<uint8_t> p = {0x11, 0x01, 0x00, 0x00, 0x20, 0x41, 0, 0, 0, 0, 0, 0, 0, 0};
  const auto good = encode(p);
  size_t rejected = 0;
  for (size_t byte = 0; byte + 1 < good.size(); ++byte)
    for (int bit = 0; bit < 8; ++bit) {
      auto bad = good;
      bad[byte] ^= uint8_t(1u << bit);
      FrameDecoder d;
      const auto frames = decode(d, bad);
      // A flipped bit may turn a byte into a delimiter (two fragments) or break the COBS
      // structure; in no case may a frame other than the original come out.
      for (const auto& f : frames) CHECK(f == p);
      if (frames.empty()) ++rejected;
      CHECK(d.errors() >= 1);
    }
  CHECK(rejected == (good.size() - 1) * 8);
}

TEST_CASE("decoder: overlong, too short, truncated; resync after garbage") {
  FrameDecoder d;
  std::vector<uint8_t> big(kMaxPayload + 1, 0x33);
  CHECK(decode(d, encode(big)).empty());
  CHECK(d.errors() == 1);
  std::vector<uint8_t> max(kMaxPayload, 0x44);
  CHECK(decode(d, encode(max)).size() == 1);
  CHECK(d.errors() == 1);
  CHECK(decode(d, {0x01, 0x00}).empty());              // empty payload, no CRC
  CHECK(decode(d, {0x03, 0x12, 0x34, 0x00}).empty());  // two bytes: CRC only
  CHECK(d.errors() == 3);
  CHECK(decode(d, {0x05, 0x12, 0x00}).empty());  // block cut short by the delimiter
  CHECK(d.errors() == 4);
  CHECK(decode(d, {0x00, 0x00, 0x00}).empty());  // idle delimiters are not frames
  CHECK(d.errors() == 4);
  // Garbage then a good frame: the delimiter resynchronizes.
  std::vector<uint8_t> s = {0x07, 0x99, 0x98};
  const std::vector<uint8_t> stop = {0x12};
  const auto e = encode(stop);
  s.push_back(0);
  s.insert(s.end(), e.begin(), e.end());
  const auto frames = decode(d, s);
  REQUIRE(frames.size() == 1);
  CHECK(frames[0] == stop);
  CHECK(d.errors() == 5);
}

TEST_CASE("the robot's command-sized decoder") {
  BasicFrameDecoder<kMaxCommandPayload> d;
  CHECK(sizeof(d) < sizeof(FrameDecoder));
  std::vector<uint8_t> manual(sizeof(ManualCommand), 0x11);
  CHECK(decode(d, encode(manual)).size() == 1);
  std::vector<uint8_t> telemetry(sizeof(Telemetry), 0x01);
  CHECK(decode(d, encode(telemetry)).empty());  // overlong for a command: refused
  CHECK(d.errors() == 1);
  CHECK(decode(d, encode(manual)).size() == 1);  // and the next frame is fine
}

TEST_CASE("decoder: back-to-back frames") {
  FrameDecoder d;
  std::vector<uint8_t> s;
  std::vector<std::vector<uint8_t>> sent;
  for (uint8_t k = 0; k < 20; ++k) {
    std::vector<uint8_t> p(1 + k * 5, k);
    sent.push_back(p);
    const auto e = encode(p);
    s.insert(s.end(), e.begin(), e.end());
  }
  CHECK(decode(d, s) == sent);
  CHECK(d.errors() == 0);
}

TEST_CASE("message layouts") {
  CHECK(sizeof(Telemetry) == 116);
  CHECK(sizeof(StartCommand) == 7);
  CHECK(sizeof(ManualCommand) == 14);
  CHECK(sizeof(StopCommand) == 1);
  CHECK(sizeof(ConfigCommand) == 3);
  CHECK(offsetof(Telemetry, t) == 20);
  CHECK(offsetof(Telemetry, i1_mA) == 88);
  CHECK(offsetof(Telemetry, status_page) == 113);
  CHECK(offsetof(Telemetry, alpha_sensor) == 114);
  CHECK(sizeof(Telemetry) + 2 <= kMaxPayload + 2);
  CHECK(sizeof(FrictionCommand) == 10);
  CHECK(offsetof(FrictionCommand, coulomb) == 2);
  CHECK(offsetof(FrictionCommand, viscous) == 6);
  CHECK(sizeof(AlphaSensorRecord) == 4);
  CHECK(sizeof(AlphaSensorCommand) == 4);
  CHECK(offsetof(AlphaSensorCommand, zero) == 2);
  CHECK(sizeof(AlphaSensorCommand) <= kMaxCommandPayload);
}

// 64 consecutive frames give the 24-byte friction record and the 4-byte alpha sensor record
// back whole, nibble by nibble, with the status in every frame's low nibble and zeros past
// the records; the page follows seq % 64 across seq's wrap.
TEST_CASE("status_page: the friction and alpha sensor records a nibble per frame, the status beside it") {
  const FrictionRecord r = {0.0021f, 1.9e-6f, 0.0032f, 7.5e-7f, 0.006f, 0.025f};
  static_assert(sizeof r == 24, "two motors and the joint, c and b each");
  const AlphaSensorRecord a = {0x2a5c, kAlphaEnabled | kAlphaReversed, 0};
  const uint8_t* bytes = reinterpret_cast<const uint8_t*>(&r);
  const uint8_t* alpha = reinterpret_cast<const uint8_t*>(&a);
  for (uint16_t start : {uint16_t(0), uint16_t(7), uint16_t(65530)}) {
    uint8_t rebuilt[32] = {};
    for (uint16_t i = 0; i < 64; ++i) {
      const uint16_t seq = uint16_t(start + i);
      const uint8_t page = status_page(12, bytes, alpha, seq);
      CHECK((page & 0x0f) == 12);
      const uint8_t k = seq % 64;
      rebuilt[k / 2] = uint8_t(rebuilt[k / 2] | ((k % 2) ? (page & 0xf0) : (page >> 4)));
    }
    CHECK(memcmp(rebuilt, bytes, 24) == 0);
    // docs/protocol.md: the alpha record's u16 zero (little-endian), then its flags.
    CHECK(rebuilt[24] == 0x5c);
    CHECK(rebuilt[25] == 0x2a);
    CHECK(rebuilt[26] == 3);
    for (int j = 27; j < 32; ++j) CHECK(rebuilt[j] == 0);
  }
  CHECK((status_page(0x1b, bytes, alpha, 0) & 0x0f) == 0x0b);  // only 4 bits of status
}
