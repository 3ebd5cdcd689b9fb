// HID report-descriptor parser and report decoder (issue 4). The expected layouts are the
// hand-checked tables of usb-facts.md §6.2-6.4; the descriptors are read at run time from
// test/data/joystick (copies of the shared notes' data/hid, with where each comes from).
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#include <dwt/hid_parser.h>
#include <dwt/hid_report.h>

#include "../hex_file.h"

#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

using namespace dwt::hid;
typedef std::vector<uint8_t> Bytes;

namespace {

Error parse_all(const Bytes& d, Layout& l) { return parse(d.data(), uint16_t(d.size()), l); }

void check_field(const Field& f, unsigned offset, unsigned size, long min, long max,
                 bool is_signed = false, bool null = false) {
  REQUIRE(f.present());
  CHECK(f.offset() == offset);
  CHECK(f.size() == size);
  CHECK(f.logical_min() == min);
  CHECK(f.logical_max() == max);
  CHECK(f.is_signed() == is_signed);
  CHECK(f.has_null() == null);
}

void check_run(const ButtonRun& r, unsigned offset, unsigned first, unsigned count) {
  CHECK(r.offset() == offset);
  CHECK(r.first == first);
  CHECK(r.count() == count);
}

// Every shorter prefix is refused, whether the declared length is the real one
// (Truncated) or the prefix's own (the last item, a collection or a field is missing).
void check_prefixes(const Bytes& d) {
  int refused = 0;  // counted, not CHECKed one by one: `pio test` prints every assertion
  for (size_t n = 0; n < d.size(); ++n) {
    Layout l;
    Parser p(l, uint16_t(d.size()));
    p.feed(d.data(), uint16_t(n));
    const bool truncated = p.finish() == Error::Truncated && !l.valid();
    const bool short_ok = parse(d.data(), uint16_t(n), l) != Error::Ok && !l.valid();
    if (truncated && short_ok) ++refused;
    else FAIL_CHECK("prefix of " << n << " bytes not refused");
  }
  CHECK(refused == int(d.size()));
}

}  // namespace

TEST_CASE("F310 gamepad: layout of usb-facts §6.2") {
  const Bytes d = load_hex("logitech-f310.hex");
  REQUIRE(d.size() == 99);
  Layout l;
  REQUIRE(parse_all(d, l) == Error::Ok);
  CHECK(l.report_id == 0);
  CHECK(l.report_bytes == 8);
  check_field(l.x, 0, 8, 0, 255);
  check_field(l.y, 8, 8, 0, 255);
  check_field(l.rz, 24, 8, 0, 255);  // Z at 16 is not used
  check_field(l.hat, 32, 4, 0, 7, false, true);
  check_run(l.buttons[0], 36, 1, 12);
  CHECK(l.buttons[1].count() == 0);
  CHECK(!l.throttle.present());  // 16 vendor bits (FF00:01) are not a throttle
  check_prefixes(d);
}

TEST_CASE("Saitek X52: layout of usb-facts §6.3 (hat 1..8, 0 = null)") {
  const Bytes d = load_hex("saitek-x52.hex");
  REQUIRE(d.size() == 119);
  Layout l;
  REQUIRE(parse_all(d, l) == Error::Ok);
  CHECK(l.report_id == 0);
  CHECK(l.report_bytes == 14);
  check_field(l.x, 0, 11, 0, 2047);
  check_field(l.y, 11, 11, 0, 2047);
  check_field(l.rz, 22, 10, 0, 1023);
  check_field(l.throttle, 56, 8, 0, 255);  // Slider after Z, Rx, Ry
  check_field(l.hat, 100, 4, 1, 8, false, true);
  check_run(l.buttons[0], 64, 1, 16);  // buttons 1-34; the mask keeps 1-16
  check_prefixes(d);
}

TEST_CASE("synthetic Freedom 2.4: layout of usb-facts §6.4") {
  const Bytes d = load_hex("freedom24-synthetic.hex");
  REQUIRE(d.size() == 98);
  Layout l;
  REQUIRE(parse_all(d, l) == Error::Ok);
  CHECK(l.report_id == 0);
  CHECK(l.report_bytes == 7);
  check_field(l.x, 0, 10, 0, 1023);
  check_field(l.y, 10, 10, 0, 1023);
  check_field(l.hat, 20, 4, 0, 7, false, true);
  check_field(l.rz, 24, 8, 0, 255);
  check_run(l.buttons[0], 32, 1, 10);
  check_field(l.throttle, 48, 8, 0, 255);
  check_prefixes(d);
}

TEST_CASE("streaming: any packet split gives the same layout") {
  const Bytes d = load_hex("saitek-x52.hex");
  Layout whole;
  REQUIRE(parse_all(d, whole) == Error::Ok);
  for (uint16_t chunk = 1; chunk <= 64; chunk = uint16_t(chunk * 2)) {
    Layout l;
    Parser p(l, uint16_t(d.size()));
    for (size_t i = 0; i < d.size(); i += chunk) {
      const size_t n = d.size() - i < chunk ? d.size() - i : chunk;
      p.feed(d.data() + i, uint16_t(n));
    }
    REQUIRE(p.finish() == Error::Ok);
    CHECK(std::memcmp(&l, &whole, sizeof l) == 0);
  }
}

// Extreme 3D Pro shape (usb-facts §5.3) written by hand, plus report IDs: report 1 is a
// vendor report that opens before and resumes after the joystick's report 3, Feature and
// Output items named X sit between the Input items (their bits count elsewhere), and the
// button blocks are wrapped in Push/Pop so the slider between them is GD Slider, 8 bits,
// 0..255 again (a parser without Pop would read it as "button 54").
const uint8_t kExtreme3d[] = {
    0x05, 0x01, 0x09, 0x04, 0xA1, 0x01,              // GD Joystick, Application
    0x85, 0x01, 0x06, 0x00, 0xFF, 0x09, 0x01,        // report 1, vendor page
    0x15, 0x00, 0x26, 0xFF, 0x00, 0x75, 0x08, 0x95, 0x02, 0x81, 0x02,  // 16 bits
    0x85, 0x03, 0x05, 0x01, 0x09, 0x01, 0xA1, 0x00,  // report 3, Pointer, Physical
    0x09, 0x30, 0x09, 0x31, 0x26, 0xFF, 0x03, 0x75, 0x0A, 0x95, 0x02, 0x81, 0x02,  // X Y
    0xC0,
    0x09, 0x39, 0x25, 0x07, 0x35, 0x00, 0x46, 0x3B, 0x01, 0x65, 0x14,  // hat, 0..7
    0x75, 0x04, 0x95, 0x01, 0x81, 0x42, 0x65, 0x00,
    0x09, 0x30, 0x75, 0x08, 0x95, 0x01, 0xB1, 0x02,  // Feature "X": not in the Input report
    0x09, 0x30, 0x91, 0x02,                          // Output "X": neither
    0x09, 0x35, 0x26, 0xFF, 0x00, 0x75, 0x08, 0x95, 0x01, 0x81, 0x02,  // Rz
    0xA4,                                                              // Push
    0x05, 0x09, 0x19, 0x01, 0x29, 0x08, 0x25, 0x01, 0x75, 0x01, 0x95, 0x08, 0x81, 0x02,
    0xB4,                                                              // Pop
    0x09, 0x36, 0x81, 0x02,                                            // Slider
    0xA4,
    0x05, 0x09, 0x19, 0x09, 0x29, 0x0C, 0x25, 0x01, 0x75, 0x01, 0x95, 0x04, 0x81, 0x02,
    0x75, 0x04, 0x95, 0x01, 0x81, 0x01,                                // padding
    0xB4,
    0x85, 0x01, 0x06, 0x00, 0xFF, 0x09, 0x02, 0x81, 0x02,              // report 1 again
    0xC0};

TEST_CASE("report IDs and Push/Pop around the buttons (Extreme 3D Pro shape)") {
  Layout l;
  REQUIRE(parse(kExtreme3d, sizeof kExtreme3d, l) == Error::Ok);
  CHECK(l.report_id == 3);
  CHECK(l.report_bytes == 8);  // ID + 56 bits
  check_field(l.x, 0, 10, 0, 1023);
  check_field(l.y, 10, 10, 0, 1023);
  check_field(l.hat, 20, 4, 0, 7, false, true);
  check_field(l.rz, 24, 8, 0, 255);
  check_run(l.buttons[0], 32, 1, 8);
  check_field(l.throttle, 40, 8, 0, 255);
  check_run(l.buttons[1], 48, 9, 4);

  // X right, Y full forward (0), hat E (2), Rz 0x40, buttons 1 and 10, throttle 0xC0.
  const uint8_t rep[] = {0x03, 0xFF, 0x03, 0x20, 0x40, 0x01, 0xC0, 0x02};
  Report r;
  REQUIRE(decode(l, rep, sizeof rep, r) == Error::Ok);
  CHECK(r.raw_x == 1023);
  CHECK(r.raw_y == 0);
  CHECK(r.x == 127);
  CHECK(r.y == 127);  // HID Y 0 = pushed away from the user = forward
  CHECK(r.hat == 2);
  CHECK(r.raw_rz == 0x40);
  CHECK(r.throttle == 0xC0);
  CHECK(r.buttons == ((1u << 0) | (1u << 9)));
  CHECK(!r.asleep);
  const uint8_t other[] = {0x01, 0xFF, 0x03, 0x20, 0x40, 0x01, 0xC0, 0x02};
  CHECK(decode(l, other, sizeof other, r) == Error::WrongReport);
  CHECK(decode(l, rep, sizeof rep - 1, r) == Error::ShortReport);
  CHECK(decode(l, rep, 0, r) == Error::WrongReport);
}

TEST_CASE("malformed descriptors are refused") {
  const Bytes good = load_hex("freedom24-synthetic.hex");
  Layout l;
  SUBCASE("item past the end") {
    Bytes d = good;
    d.push_back(0x26);  // Logical Max with 2 data bytes, only 1 present
    d.push_back(0xFF);
    CHECK(parse_all(d, l) == Error::ItemPastEnd);
    Bytes e = good;
    e.insert(e.end(), {0xFE, 0x04, 0x10, 0xAA});  // long item, 4 data bytes, 1 present
    CHECK(parse_all(e, l) == Error::ItemPastEnd);
  }
  SUBCASE("more bytes than declared") {
    Parser p(l, uint16_t(good.size() - 1));
    CHECK(p.feed(good.data(), uint16_t(good.size())) == Error::TooLong);
    CHECK(p.finish() == Error::TooLong);
  }
  SUBCASE("Pop without Push") {
    Bytes d = good;
    d.insert(d.begin() + 6, 0xB4);
    CHECK(parse_all(d, l) == Error::PopWithoutPush);
  }
  SUBCASE("End Collection without Collection") {
    Bytes d = good;
    d.push_back(0xC0);
    CHECK(parse_all(d, l) == Error::Unbalanced);
  }
  SUBCASE("collection left open") {
    Bytes d(good.begin(), good.end() - 1);
    CHECK(parse_all(d, l) == Error::Unbalanced);
  }
  SUBCASE("5-deep Push") {
    Bytes d = good;
    d.insert(d.begin() + 6, {0xA4, 0xA4, 0xA4, 0xA4, 0xA4, 0xB4, 0xB4, 0xB4, 0xB4, 0xB4});
    CHECK(parse_all(d, l) == Error::StackOverflow);
  }
  SUBCASE("report size over 32 for X") {
    Bytes d = good;
    REQUIRE(d[19] == 0x75);
    d[20] = 33;
    CHECK(parse_all(d, l) == Error::FieldSize);
  }
  SUBCASE("no Y") {
    Bytes d = good;
    REQUIRE(d[12] == 0x09);
    d[13] = 0x32;  // Z instead of Y
    CHECK(parse_all(d, l) == Error::NoLayout);
  }
  SUBCASE("no button 1") {
    Bytes d = good;
    REQUIRE(d[62] == 0x19);
    d[63] = 0x02;  // buttons 2..10
    CHECK(parse_all(d, l) == Error::NoLayout);
  }
  SUBCASE("Report ID 0") {
    Bytes d = good;
    d.insert(d.begin() + 6, {0x85, 0x00});
    CHECK(parse_all(d, l) == Error::BadReportId);
  }
  SUBCASE("joystick report longer than 255 bytes (its bit count saturates at 0xFFFF)") {
    Bytes d = good;
    REQUIRE(d.back() == 0xC0);
    // Report Size 255, Report Count 255, two constant Inputs: 2 x 65025 padding bits.
    d.insert(d.end() - 1, {0x75, 0xFF, 0x95, 0xFF, 0x81, 0x01, 0x81, 0x01});
    // Padding up to exactly 2040 bits (255 bytes, no report ID) is accepted; one bit more is not.
    Layout base;
    REQUIRE(parse_all(good, base) == Error::Ok);
    REQUIRE(base.report_id == 0);
    const int pad = 2040 - 8 * base.report_bytes - 7 * 255;  // the good report is whole bytes
    REQUIRE(pad > 0);
    REQUIRE(pad < 255);
    for (int extra : {0, 1}) {
      Bytes e = good;
      e.insert(e.end() - 1, {0x75, 0xFF, 0x95, 0x07, 0x81, 0x01, 0x75, uint8_t(pad + extra),
                             0x95, 0x01, 0x81, 0x01});
      CAPTURE(extra);
      CHECK(parse_all(e, l) == (extra ? Error::ReportTooLong : Error::Ok));
      if (!extra) CHECK(l.report_bytes == 255);
    }
    CHECK(parse_all(d, l) == Error::ReportTooLong);  // last: l is checked below
  }
  SUBCASE("Usage Min without Usage Max") {
    Bytes d = good;
    REQUIRE(d[64] == 0x29);
    d[64] = 0x09;  // Usage 0x0A instead of Usage Max
    CHECK(parse_all(d, l) == Error::BadUsage);
  }
  CHECK(!l.valid());
}

TEST_CASE("Push/Pop nested to the supported depth is fine") {
  Bytes d = load_hex("freedom24-synthetic.hex");
  d.insert(d.begin() + 6, {0xA4, 0xA4, 0x05, 0x09, 0x75, 0x02, 0xB4, 0xB4});
  Layout l;
  CHECK(parse_all(d, l) == Error::Ok);
  check_field(l.x, 0, 10, 0, 1023);
}

TEST_CASE("Delimiter sets: only the first usage of a set names the field") {
  const uint8_t d[] = {
      0x05, 0x01, 0x09, 0x04, 0xA1, 0x01,
      0xA9, 0x01, 0x09, 0x30, 0x09, 0x32, 0xA9, 0x00,  // {X, alternative Z}: one field
      0x09, 0x31, 0x15, 0x00, 0x26, 0xFF, 0x00, 0x75, 0x08, 0x95, 0x02, 0x81, 0x02,
      0x05, 0x09, 0x19, 0x01, 0x29, 0x08, 0x25, 0x01, 0x75, 0x01, 0x95, 0x08, 0x81, 0x02,
      0xC0};
  Layout l;
  REQUIRE(parse(d, sizeof d, l) == Error::Ok);
  CHECK(l.x.offset() == 0);
  CHECK(l.y.offset() == 8);
  uint8_t open[sizeof d];
  std::memcpy(open, d, sizeof d);
  open[13] = 0x01;  // the set is never closed (a second open)
  CHECK(parse(open, sizeof open, l) == Error::BadUsage);
}

TEST_CASE("Logical Max is unsigned while Logical Min >= 0 (Linux's reading of 25 FF)") {
  Bytes d = load_hex("freedom24-synthetic.hex");
  REQUIRE(d[51] == 0x26);  // Rz: 26 FF 00 -> 25 FF
  d.erase(d.begin() + 53);
  d[51] = 0x25;
  Layout l;
  REQUIRE(parse_all(d, l) == Error::Ok);
  check_field(l.rz, 24, 8, 0, 255);
  d[50] = 0x81;  // Logical Min -127: now 25 FF is -1
  REQUIRE(parse_all(d, l) == Error::Ok);
  check_field(l.rz, 24, 8, -127, -1, true);
  d[50] = 0x7F;  // ... and after 15 7F it is 255 again, so min 127 .. max 255
  REQUIRE(parse_all(d, l) == Error::Ok);
  check_field(l.rz, 24, 8, 127, 255);
  REQUIRE(d[49] == 0x15);
  d[50] = 0x10;  // 15 10 25 05: min 16 > max 5 for a used field
  d[52] = 0x05;
  CHECK(parse_all(d, l) == Error::BadRange);
}

TEST_CASE("a mouse is not a joystick") {
  const uint8_t mouse[] = {
      0x05, 0x01, 0x09, 0x02, 0xA1, 0x01, 0x09, 0x01, 0xA1, 0x00,  // Mouse, Pointer
      0x05, 0x09, 0x19, 0x01, 0x29, 0x03, 0x15, 0x00, 0x25, 0x01,
      0x95, 0x03, 0x75, 0x01, 0x81, 0x02, 0x95, 0x01, 0x75, 0x05, 0x81, 0x01,
      0x05, 0x01, 0x09, 0x30, 0x09, 0x31, 0x15, 0x81, 0x25, 0x7F,
      0x75, 0x08, 0x95, 0x02, 0x81, 0x06, 0xC0, 0xC0};  // X, Y relative
  Layout l;
  CHECK(parse(mouse, sizeof mouse, l) == Error::NoLayout);
}

// Signed ranges, zero-length items, 4-byte extended usages, a long item, 16-bit axes.
TEST_CASE("encoding corner cases") {
  const uint8_t d[] = {
      0x05, 0x01, 0x09, 0x05, 0xA1, 0x01,                    // GD Game Pad
      0xFE, 0x02, 0x10, 0xAA, 0xBB,                          // long item: skipped
      0x05, 0x09,                                            // page Button ...
      0x0B, 0x30, 0x00, 0x01, 0x00, 0x0B, 0x31, 0x00, 0x01, 0x00,  // ... but GD X, GD Y
      0x15, 0x81, 0x25, 0x7F, 0x34, 0x75, 0x08, 0x95, 0x02, 0x81, 0x02,  // -127..127
      0x05, 0x01, 0x09, 0x35, 0x16, 0x00, 0x80, 0x26, 0xFF, 0x7F, 0x75, 0x10, 0x95, 0x01,
      0x81, 0x02,                                            // Rz -32768..32767
      0x05, 0x02, 0x09, 0xBB, 0x14, 0x27, 0xFF, 0xFF, 0x00, 0x00, 0x81, 0x02,  // 0..65535
      0x05, 0x09, 0x09, 0x01, 0x09, 0x02, 0x09, 0x03, 0x14, 0x25, 0x01, 0x75, 0x01,
      0x95, 0x03, 0x81, 0x02, 0x95, 0x05, 0x81, 0x03,        // buttons 1-3 one by one
      0xC0};
  Layout l;
  REQUIRE(parse(d, sizeof d, l) == Error::Ok);
  check_field(l.x, 0, 8, -127, 127, true);
  check_field(l.y, 8, 8, -127, 127, true);
  check_field(l.rz, 16, 16, -32768, 32767, true);
  REQUIRE(l.throttle.present());
  CHECK(l.throttle.offset() == 32);
  CHECK(l.throttle.size() == 16);
  CHECK(l.throttle.shift() == 1);  // 0..65535 is stored as 0..32767
  check_run(l.buttons[0], 48, 1, 3);
  CHECK(l.report_bytes == 7);

  const uint8_t rep[] = {0x81, 0x7F, 0x00, 0x80, 0xFF, 0xFF, 0x05};
  Report r;
  REQUIRE(decode(l, rep, sizeof rep, r, 0) == Error::Ok);
  CHECK(r.raw_x == -127);
  CHECK(r.x == -127);
  CHECK(r.raw_y == 127);
  CHECK(r.y == -127);  // inverted: HID +Y is toward the user
  CHECK(r.raw_rz == -32768);
  CHECK(r.twist == -127);
  CHECK(r.raw_throttle == 65535);
  CHECK(r.throttle == 255);
  CHECK(r.buttons == 0x5);
  CHECK(r.hat == kHatCentred);  // no hat
}

TEST_CASE("decoder: sleeping receiver report of the synthetic layout") {
  Layout l;
  REQUIRE(parse_all(load_hex("freedom24-synthetic.hex"), l) == Error::Ok);
  const uint8_t rep[] = {0x00, 0x02, 0x88, 0x80, 0x00, 0x00, 0x00};
  Report r;
  REQUIRE(decode(l, rep, sizeof rep, r) == Error::Ok);
  CHECK(r.raw_x == 512);
  CHECK(r.raw_y == 512);
  CHECK(r.raw_hat == 8);
  CHECK(r.hat == kHatCentred);
  CHECK(r.raw_rz == 128);
  CHECK(r.buttons == 0);
  CHECK(r.raw_throttle == 0);
  CHECK(r.x == 0);
  CHECK(r.y == 0);
  CHECK(r.twist == 0);
  CHECK(r.asleep);
  CHECK(decode(l, rep, 6, r) == Error::ShortReport);

  uint8_t held[sizeof rep];
  std::memcpy(held, rep, sizeof rep);
  held[4] = 0x01;  // button 1: a person is holding the stick
  REQUIRE(decode(l, held, sizeof held, r) == Error::Ok);
  CHECK(!r.asleep);
  std::memcpy(held, rep, sizeof rep);
  held[0] = 0x03;  // X = 515: outside centre +-2
  REQUIRE(decode(l, held, sizeof held, r) == Error::Ok);
  CHECK(!r.asleep);
}

TEST_CASE("decoder: axis scaling, dead zone and hat conventions") {
  Layout l;
  REQUIRE(parse_all(load_hex("freedom24-synthetic.hex"), l) == Error::Ok);
  auto with_x = [&](int x, uint8_t dz, uint8_t hat_nibble = 8) {
    // X bits 0-9, Y = 512 (bit 19), hat bits 20-23, Rz 128, button 1 held.
    const uint8_t rep[7] = {uint8_t(x), uint8_t((x >> 8) & 3), uint8_t(0x08 | hat_nibble << 4),
                            0x80, 0x01, 0, 0};
    Report r;
    REQUIRE(decode(l, rep, sizeof rep, r, dz) == Error::Ok);
    return r;
  };
  CHECK(with_x(0, 0).x == -127);
  CHECK(with_x(1023, 0).x == 127);
  CHECK(with_x(511, 0).x == 0);
  CHECK(with_x(512, 0).x == 0);
  CHECK(with_x(600, 0).x == 21);   // (1200 - 1023) * 127 / 1023
  CHECK(with_x(600, 8).x == 13);   // (21 - 8) * 127 / 119
  CHECK(with_x(540, 8).x == 0);    // 7 of 127: inside the dead zone
  CHECK(with_x(1023, 8).x == 127); // full travel survives the dead zone
  CHECK(with_x(0, 8).x == -127);
  CHECK(with_x(512, 0, 0).hat == 0);
  CHECK(with_x(512, 0, 7).hat == 7);
  CHECK(with_x(512, 0, 8).hat == kHatCentred);
  CHECK(with_x(512, 0, 15).hat == kHatCentred);

  // The X52's hat: 1..8 with 0 = null.
  Layout x52;
  REQUIRE(parse_all(load_hex("saitek-x52.hex"), x52) == Error::Ok);
  uint8_t rep[14] = {};
  Report r;
  REQUIRE(decode(x52, rep, sizeof rep, r) == Error::Ok);
  CHECK(r.hat == kHatCentred);
  rep[12] = 0x10;  // bits 100-103 = byte 12, high nibble: 1 = N
  REQUIRE(decode(x52, rep, sizeof rep, r) == Error::Ok);
  CHECK(r.hat == 0);
  rep[12] = 0x80;
  REQUIRE(decode(x52, rep, sizeof rep, r) == Error::Ok);
  CHECK(r.hat == 7);
}

// decode() has no 32-bit division (8-step quotients): every X value and dead zone must give
// exactly what the plain integer formulas of the contract give.
TEST_CASE("decoder: division-free scaling is exact over the whole 10-bit range") {
  Layout l;
  REQUIRE(parse_all(load_hex("freedom24-synthetic.hex"), l) == Error::Ok);
  for (int dz = 0; dz <= 127; dz += 9) {
    for (int x = 0; x < 1024; ++x) {
      const uint8_t rep[7] = {uint8_t(x), uint8_t((x >> 8) & 3), 0x88, 0x80, 0x01, 0, 0x80};
      Report r;
      REQUIRE(decode(l, rep, sizeof rep, r, uint8_t(dz)) == Error::Ok);
      const long n = (2L * x - 1023) * 127 / 1023;  // C division: truncates toward zero
      const long m = n < 0 ? -n : n, z = dz > 126 ? 126 : dz;
      const long d = m <= z ? 0 : (m - z) * 127 / (127 - z);
      CHECK(r.x == (n < 0 ? -d : d));
    }
  }
}

TEST_CASE("decoder: without a throttle there is no asleep pattern (F310 at rest)") {
  Layout l;
  REQUIRE(parse_all(load_hex("logitech-f310.hex"), l) == Error::Ok);
  REQUIRE(!l.throttle.present());
  // X, Y, Z, Rz centred (128), hat null (8), no buttons: a gamepad nobody touches.
  const uint8_t rep[8] = {0x80, 0x80, 0x80, 0x80, 0x08, 0, 0, 0};
  Report r;
  REQUIRE(decode(l, rep, sizeof rep, r) == Error::Ok);
  CHECK(r.x == 0);
  CHECK(r.y == 0);
  CHECK(r.hat == kHatCentred);
  CHECK(r.buttons == 0);
  CHECK(!r.asleep);
}

// Mutated descriptors (a fixed pseudo-random sequence): whatever is accepted must describe
// fields inside the report it says, so decode() never reads past report_bytes.
TEST_CASE("mutated descriptors never give a layout outside its report") {
  const char* names[] = {"logitech-f310.hex", "saitek-x52.hex", "freedom24-synthetic.hex"};
  uint32_t seed = 12345;
  auto rnd = [&seed]() { return seed = seed * 1103515245u + 12345u, seed >> 16; };
  int accepted = 0;
  for (const char* name : names) {
    const Bytes base = load_hex(name);
    for (int i = 0; i < 3000; ++i) {
      Bytes d = base;
      for (int k = 0, n = 1 + int(rnd() % 4); k < n; ++k) d[rnd() % d.size()] = uint8_t(rnd());
      Layout l;
      if (parse_all(d, l) != Error::Ok) {
        if (l.valid()) FAIL_CHECK("refused but valid");
        continue;
      }
      ++accepted;
      const unsigned bits = 8u * (l.report_bytes - (l.report_id ? 1u : 0u));
      bool inside = true;
      for (const Field* f : {&l.x, &l.y, &l.rz, &l.throttle, &l.hat})
        if (f->present() && f->offset() + f->size() > bits) inside = false;
      for (const ButtonRun& b : l.buttons)
        if (b.count() && (b.offset() + b.count() > bits || b.first < 1 ||
                          b.first + b.count() - 1 > kMaxButtons))
          inside = false;
      std::vector<uint8_t> rep(l.report_bytes, 0xA5);
      rep[0] = l.report_id ? l.report_id : rep[0];
      Report r;
      if (!inside || decode(l, rep.data(), uint16_t(rep.size()), r) != Error::Ok)
        FAIL_CHECK(name << " mutation " << i << " gives a bad layout");
    }
  }
  CHECK(accepted > 100);  // the mutations do not only produce garbage
}

namespace {

// X, Y (bytes 0-1), a 16-bit null-state hat with Logical 0..lmax (bytes 2-3, no report ID)
// and 8 buttons (byte 4), as in a joystick whose hat reports degrees; `unit` adds
// Unit = English Rotation, degrees (65 14).
Layout hat_layout(uint16_t lmax, bool unit) {
  Bytes d = {0x05, 0x01, 0x09, 0x04, 0xA1, 0x01, 0x09, 0x30, 0x09, 0x31, 0x15, 0x00,
             0x26, 0xFF, 0x00, 0x75, 0x08, 0x95, 0x02, 0x81, 0x02, 0x09, 0x39, 0x15,
             0x00, 0x26, uint8_t(lmax), uint8_t(lmax >> 8)};
  if (unit) d.insert(d.end(), {0x65, 0x14});
  d.insert(d.end(), {0x75, 0x10, 0x95, 0x01, 0x81, 0x42, 0x05, 0x09, 0x19, 0x01, 0x29,
                     0x08, 0x15, 0x00, 0x25, 0x01, 0x75, 0x01, 0x95, 0x08, 0x81, 0x02, 0xC0});
  Layout l;
  REQUIRE(parse_all(d, l) == Error::Ok);
  REQUIRE(l.hat.present());
  return l;
}

uint8_t hat_of(const Layout& l, unsigned v) {
  const uint8_t rep[5] = {0x80, 0x80, uint8_t(v), uint8_t(v >> 8), 0};
  Report r;
  REQUIRE(decode(l, rep, sizeof rep, r) == Error::Ok);
  return r.hat;
}

}  // namespace

// HID 1.11 hat switch: the value is a direction clockwise from North. With a logical range
// of a few positions it counts positions; a range as wide as 0..315 or 0..359 is degrees.
// Directions 0 = N, 2 = E, 4 = S, 6 = W (hid_report.h's 8-way convention).
TEST_CASE("decoder: hat in degrees (0..315, 4-way 0..270, 0..359) and in positions") {
  for (bool unit : {false, true}) {
    CAPTURE(unit);
    const Layout a = hat_layout(315, unit);  // 8-way, 45° steps
    CHECK(hat_of(a, 0) == 0);
    CHECK(hat_of(a, 45) == 1);
    CHECK(hat_of(a, 90) == 2);
    CHECK(hat_of(a, 180) == 4);
    CHECK(hat_of(a, 270) == 6);
    CHECK(hat_of(a, 315) == 7);
    CHECK(hat_of(a, 316) == kHatCentred);  // outside the logical range: null
    CHECK(hat_of(a, 0xFFFF) == kHatCentred);

    const Layout b = hat_layout(270, unit);  // 4-way, 90° steps
    CHECK(hat_of(b, 0) == 0);
    CHECK(hat_of(b, 90) == 2);
    CHECK(hat_of(b, 180) == 4);
    CHECK(hat_of(b, 270) == 6);
    CHECK(hat_of(b, 271) == kHatCentred);
  }
  const Layout c = hat_layout(359, false);  // any angle: the nearest of 8
  CHECK(hat_of(c, 0) == 0);
  CHECK(hat_of(c, 90) == 2);
  CHECK(hat_of(c, 200) == 4);  // 20° past S
  CHECK(hat_of(c, 330) == 7);  // 15° from NW, 30° from N
  CHECK(hat_of(c, 350) == 0);  // 10° from N
  CHECK(hat_of(c, 360) == kHatCentred);

  const Layout p = hat_layout(7, false);  // 8 positions
  CHECK(hat_of(p, 0) == 0);
  CHECK(hat_of(p, 4) == 4);
  CHECK(hat_of(p, 7) == 7);
  CHECK(hat_of(p, 8) == kHatCentred);
}

namespace {

// X, Y (bytes 0-1) and buttons 1-4, 5-8, 9-12 as three Input items of 4 bits each from
// bit 16; `pad` puts 4 bits of padding before the second and third run.
Bytes three_runs(bool pad) {
  Bytes d = {0x05, 0x01, 0x09, 0x04, 0xA1, 0x01, 0x09, 0x30, 0x09, 0x31, 0x15, 0x00, 0x26,
             0xFF, 0x00, 0x75, 0x08, 0x95, 0x02, 0x81, 0x02, 0x05, 0x09, 0x15, 0x00, 0x25,
             0x01, 0x75, 0x01, 0x95, 0x04};
  const Bytes padding = {0x75, 0x04, 0x95, 0x01, 0x81, 0x01, 0x75, 0x01, 0x95, 0x04};
  for (uint8_t first : {1, 5, 9}) {
    if (pad && first > 1) d.insert(d.end(), padding.begin(), padding.end());
    d.insert(d.end(), {0x19, first, 0x29, uint8_t(first + 3), 0x81, 0x02});
  }
  d.push_back(0xC0);
  return d;
}

}  // namespace

TEST_CASE("buttons in three runs: consecutive runs join, others are refused") {
  Layout l;
  REQUIRE(parse_all(three_runs(false), l) == Error::Ok);
  CHECK(l.report_bytes == 4);  // 16 + 12 bits
  Report r;
  const uint8_t b9_10[4] = {0x80, 0x80, 0x00, 0x03};  // bits 24, 25: buttons 9, 10
  REQUIRE(decode(l, b9_10, 4, r) == Error::Ok);
  CHECK(r.buttons == ((1u << 8) | (1u << 9)));
  const uint8_t b1_8[4] = {0x80, 0x80, 0x81, 0x08};  // bits 16, 23, 27: buttons 1, 8, 12
  REQUIRE(decode(l, b1_8, 4, r) == Error::Ok);
  CHECK(r.buttons == ((1u << 0) | (1u << 7) | (1u << 11)));

  // With padding no run continues another: buttons 9-12 have no place, and 9 and 10
  // start trajectories.
  CHECK(parse_all(three_runs(true), l) == Error::NoLayout);
  CHECK(!l.valid());

  // A third run of buttons the robot does not use (13-16) may be left out.
  Bytes d = three_runs(true);
  d[d.size() - 6] = 13;
  d[d.size() - 4] = 16;
  REQUIRE(parse_all(d, l) == Error::Ok);
  const uint8_t b5[5] = {0x80, 0x80, 0x00, 0x01, 0x00};  // bit 24: button 5
  REQUIRE(decode(l, b5, 5, r) == Error::Ok);
  CHECK(r.buttons == (1u << 4));
}
