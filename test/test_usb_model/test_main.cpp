// The MAX3421E model and the simulated HID joystick, driven through the register
// interface the firmware uses (no simavr): status byte, half-duplex, CHIPRES and the
// PINCTL conflict, OSCOK timing, bus reset, J/K, FRAMEIRQ, control transfers with NAK,
// toggles and STALL, interrupt-IN toggle errors, script encoding.
#define DOCTEST_CONFIG_IMPLEMENT_WITH_MAIN
#include <doctest/doctest.h>

#define SIM_USB_MODEL_ONLY
#include "../../sim/hid_device.cpp"
#include "../../sim/joystick_script.cpp"
#include "../../sim/max3421e_model.cpp"

#include <cstdio>
#include <fstream>
#include <map>
#include <memory>

using namespace sim;

namespace {

const char* kFreedom =
    "05 01 09 04 A1 01 09 01 A1 00 09 30 09 31 15 00 26 FF 03 75 0A 95 02 81 02 C0\n"
    "09 39 15 00 25 07 35 00 46 3B 01 65 14 75 04 95 01 81 42 65 00\n"
    "09 35 15 00 26 FF 00 75 08 95 01 81 02 05 09 19 01 29 0A 15 00 25 01 75 01 95 0A 81 02\n"
    "75 06 95 01 81 01 05 01 09 36 15 00 26 FF 00 75 08 95 01 81 02 C0\n";

std::string write_tmp(const char* name, const std::string& text) {
  std::string p = std::string(P_tmpdir) + "/" + name;
  std::ofstream(p) << text;
  return p;
}

const double kCps = 16e6;

struct Bench {
  uint64_t now = 0;
  std::map<int, uint64_t> due;
  HidDevice dev;
  std::unique_ptr<Max3421eModel> chip;
  bool int_level = true;
  uint8_t status = 0;

  explicit Bench(bool clears_pinctl = false, const std::string& script = "",
                 double nak = 0, bool stall_idle = false) {
    std::string err;
    std::string sp = script.empty() ? "" : write_tmp("usb_model_script.txt", script);
    REQUIRE(dev.load(write_tmp("usb_model_desc.hex", kFreedom), sp, &err));
    dev.set_faults(nak, stall_idle);
    Max3421eModel::Hooks h;
    h.now = [this] { return now; };
    h.schedule = [this](Max3421eModel::Event e, uint64_t after) { due[e] = now + after; };
    h.cancel = [this](Max3421eModel::Event e) { due.erase(e); };
    h.int_pin = [this](bool l) { int_level = l; };
    chip.reset(new Max3421eModel(&dev, h, kCps, clears_pinctl));
  }
  void run_us(double us) {
    uint64_t end = now + uint64_t(us * kCps / 1e6);
    for (;;) {
      auto first = due.end();
      for (auto it = due.begin(); it != due.end(); ++it)
        if (it->second <= end && (first == due.end() || it->second < first->second)) first = it;
      if (first == due.end()) break;
      now = first->second;
      int e = first->first;
      due.erase(first);
      chip->event(Max3421eModel::Event(e));
    }
    now = end;
  }
  uint8_t rd(uint8_t reg) {
    chip->ss(false);
    status = chip->spi(uint8_t(reg << 3));
    uint8_t v = chip->spi(0);
    chip->ss(true);
    return v;
  }
  void wr(uint8_t reg, uint8_t v) {
    chip->ss(false);
    status = chip->spi(uint8_t(reg << 3 | 2));
    chip->spi(v);
    chip->ss(true);
  }
  void wr_fifo(uint8_t reg, const uint8_t* p, int n) {
    chip->ss(false);
    chip->spi(uint8_t(reg << 3 | 2));
    for (int i = 0; i < n; ++i) chip->spi(p[i]);
    chip->ss(true);
  }
  // HXFR, wait for HXFRDNIRQ, clear it; returns HRSLT.
  uint8_t xfer(uint8_t tok) {
    wr(30, tok);
    CHECK((rd(31) & 0x0F) == 1);  // hrBUSY while the SIE works
    for (int i = 0; i < 100 && !(rd(25) & 0x80); ++i) run_us(10);
    wr(25, 0x80);
    return rd(31) & 0x0F;
  }
  // Chip up in host mode, FS device attached, bus reset done, SOF on.
  void bring_up(bool low_speed = false) {
    wr(17, 0x18);
    wr(15, 0x20);
    wr(15, 0x00);
    run_us(3500);
    REQUIRE((rd(13) & 1) == 1);
    wr(27, low_speed ? 0xC3 : 0xC1);
    chip->plug(true, low_speed);
    wr(29, 0x01);
    run_us(50500);
    wr(25, 0x21);
    wr(27, low_speed ? 0xCB : 0xC9);
  }
  // A control read at PERADDR; returns the data (empty on failure) and the last HRSLT.
  std::vector<uint8_t> control_read(const std::vector<uint8_t>& setup, uint8_t* res) {
    std::vector<uint8_t> out;
    wr_fifo(4, setup.data(), 8);
    if ((*res = xfer(0x10)) != 0) return out;
    wr(29, 0x20);  // RCVTOG1
    unsigned want = setup[6] | setup[7] << 8;
    while (out.size() < want) {
      *res = xfer(0x00);
      if (*res == 4) continue;  // NAK: again
      if (*res != 0) return out;
      int n = rd(6);
      chip->ss(false);
      chip->spi(1 << 3);
      for (int i = 0; i < n; ++i) out.push_back(chip->spi(0));
      chip->ss(true);
      wr(25, 0x04);
      if (n < 8) break;
    }
    *res = xfer(0xA0);
    return out;
  }
  uint8_t control_nodata(const std::vector<uint8_t>& setup) {
    wr_fifo(4, setup.data(), 8);
    uint8_t r = xfer(0x10);
    return r ? r : xfer(0x80);
  }
};

}  // namespace

TEST_CASE("half-duplex at power-on: MISO reads 0 until FDUPSPI") {
  Bench b;
  CHECK(b.rd(18) == 0);
  CHECK(b.status == 0);
  b.wr(17, 0x18);  // writes work in half-duplex (data on MOSI)
  CHECK(b.rd(18) == 0x13);
  CHECK(b.status == 0x08);  // HIRQ: SNDBAVIRQ set at reset (modelling choice)
}

TEST_CASE("OSCOKIRQ ~3 ms after CHIPRES clears; PINCTL kept by default") {
  Bench b;
  b.wr(17, 0x18);
  b.run_us(4000);
  b.wr(13, 0x01);
  b.wr(15, 0x20);
  b.wr(15, 0x00);
  CHECK(b.rd(17) == 0x18);  // still full-duplex
  b.run_us(2500);
  CHECK((b.rd(13) & 1) == 0);
  b.run_us(1000);
  CHECK((b.rd(13) & 1) == 1);
  b.wr(13, 0x01);  // write 1 to clear
  CHECK((b.rd(13) & 1) == 0);
}

TEST_CASE("chipres_clears_pinctl: a driver that does not rewrite PINCTL reads zeros") {
  Bench b(true);
  b.wr(17, 0x18);
  b.wr(15, 0x20);
  b.wr(15, 0x00);
  b.run_us(4000);
  CHECK(b.rd(13) == 0);  // OSCOK is set, but MISO is not driven
  b.wr(17, 0x18);        // the firmware's rewrite after CHIPRES
  CHECK((b.rd(13) & 1) == 1);
}

TEST_CASE("bus reset 50 ms, BUSEVENTIRQ + CONDETIRQ; J/K by speed and MODE.LOWSPEED") {
  Bench b;
  b.wr(17, 0x18);
  b.run_us(4000);
  b.wr(27, 0xC1);
  b.wr(29, 0x04);
  CHECK((b.rd(31) & 0xC0) == 0x00);  // SE0: nothing attached
  b.chip->plug(true, true);
  CHECK((b.rd(25) & 0x20) == 0x20);  // CONDETIRQ
  b.wr(29, 0x04);
  CHECK((b.rd(29) & 0x04) == 0x04);  // SAMPLEBUS reads back 1 (felis polls for it)
  CHECK((b.rd(31) & 0xC0) == 0x40);  // LS device seen in FS mode: K
  b.wr(27, 0xC3);
  b.wr(29, 0x04);
  CHECK((b.rd(31) & 0xC0) == 0x80);  // in LS mode: J
  b.wr(25, 0xFF);
  b.wr(29, 0x01);
  b.run_us(49000);
  CHECK((b.rd(29) & 0x01) == 0x01);
  b.run_us(1500);
  CHECK((b.rd(29) & 0x01) == 0x00);
  CHECK((b.rd(25) & 0x21) == 0x21);
}

TEST_CASE("FRAMEIRQ only while SOFKAENAB and a device is attached") {
  Bench b;
  b.wr(17, 0x18);
  b.run_us(4000);
  b.wr(27, 0xC9);
  b.run_us(3000);
  CHECK((b.rd(25) & 0x40) == 0);
  b.chip->plug(true, false);
  b.run_us(1100);
  CHECK((b.rd(25) & 0x40) == 0x40);
  b.wr(25, 0x40);
  b.wr(27, 0xC1);
  b.run_us(3000);
  CHECK((b.rd(25) & 0x40) == 0);
}

TEST_CASE("INT: level mode, low while an enabled request is pending and IE is set") {
  Bench b;
  b.wr(17, 0x18);
  b.run_us(4000);
  b.wr(26, 0x20);
  CHECK(b.int_level);  // IE off
  b.wr(16, 0x01);
  CHECK(b.int_level);
  b.chip->plug(true, false);
  CHECK_FALSE(b.int_level);
  b.wr(25, 0x20);
  CHECK(b.int_level);
}

TEST_CASE("enumeration steps: NAK, toggles, SET_ADDRESS, STALL on SET_IDLE") {
  Bench b(false, "", 0, true);
  b.bring_up();
  uint8_t r;
  std::vector<uint8_t> d = b.control_read({0x80, 6, 0, 1, 0, 0, 8, 0}, &r);
  CHECK(r == 0);
  REQUIRE(d.size() == 8);
  CHECK(d[7] == 8);
  CHECK(b.dev.stats().naks == 1);  // the device NAKs the first data IN once
  CHECK(b.control_nodata({0x00, 5, 1, 0, 0, 0, 0, 0}) == 0);
  CHECK(b.dev.address() == 1);
  d = b.control_read({0x80, 6, 0, 1, 0, 0, 18, 0}, &r);
  CHECK(r == 0xE);  // still at address 0: the device does not answer
  b.wr(28, 1);
  d = b.control_read({0x80, 6, 0, 1, 0, 0, 18, 0}, &r);
  CHECK(r == 0);
  CHECK(d.size() == 18);
  CHECK((d[8] | d[9] << 8) == 0x046d);
  d = b.control_read({0x80, 6, 0, 2, 0, 0, 34, 0}, &r);
  CHECK(d.size() == 34);
  CHECK(b.control_nodata({0x00, 9, 1, 0, 0, 0, 0, 0}) == 0);
  CHECK(b.control_nodata({0x21, 0x0A, 0, 25, 0, 0, 0, 0}) == 5);  // STALL
  d = b.control_read({0x81, 6, 0, 0x22, 0, 0, 98, 0}, &r);
  CHECK(d.size() == 98);
  CHECK(b.dev.stats().report_desc_read);

  // Interrupt IN: DATA0 first; the wrong toggle is a TOGERR with the data discarded.
  b.wr(29, 0x20);  // RCVTOG1: wrong
  CHECK(b.xfer(0x01) == 6);
  CHECK((b.rd(25) & 0x04) == 0);
  b.wr(29, 0x20);  // the device moved on to DATA1 (it saw our ACK)
  CHECK(b.xfer(0x01) == 0);
  CHECK(b.rd(6) == 7);
  CHECK((b.rd(31) & 0x10) == 0);  // RCVTOGRD: next is DATA0
}

TEST_CASE("burst writes to non-FIFO registers are ignored and counted") {
  Bench b;
  b.wr(17, 0x18);
  b.chip->ss(false);
  b.chip->spi(26 << 3 | 2);
  b.chip->spi(0x20);
  b.chip->spi(0xC9);  // Zephyr-style HIEN+MODE burst
  b.chip->ss(true);
  CHECK(b.rd(26) == 0x20);
  CHECK(b.rd(27) == 0x00);
  CHECK(b.chip->summary_json().find("\"burst_violations\":1") != std::string::npos);
}

TEST_CASE("script lines encode through the parsed layout") {
  std::string err;
  JoystickScript s;
  std::string p = write_tmp("usb_model_s.txt",
                            "0 0 0 0 -1 c 0\n1.5 0 -1 0 0 2 201  # forward\n2 raw 01 02 03\n");
  REQUIRE(s.load(p, &err));
  dwt::hid::Layout l;
  std::vector<uint8_t> desc;
  std::istringstream in(kFreedom);
  std::string t;
  while (in >> t) desc.push_back(uint8_t(std::stoul(t, nullptr, 16)));
  REQUIRE(dwt::hid::parse(desc.data(), uint16_t(desc.size()), l) == dwt::hid::Error::Ok);
  // The sleeping receiver's report (usb-facts.md §6.4).
  CHECK(encode_report(s.at(0.5), l) == std::vector<uint8_t>{0x00, 0x02, 0x88, 0x80, 0, 0, 0});
  std::vector<uint8_t> r = encode_report(s.at(1.7), l);
  CHECK(r[1] == 0x02);                  // X 512, Y low bits 0
  CHECK((r[2] & 0x0F) == 0);            // Y = 0: full forward
  CHECK((r[2] >> 4) == 2);              // hat E
  CHECK(r[4] == 0x01);                  // button 1
  CHECK(r[5] == 0x02);                  // button 10
  CHECK(r[6] == 0x80);                  // throttle 0 -> mid
  CHECK(encode_report(s.at(3), l) == std::vector<uint8_t>{1, 2, 3});
  CHECK_FALSE(s.load(write_tmp("usb_model_bad.txt", "1 0 0\n"), &err));
}

// ---------------------------------------------------------------------------------------
// firmware/usb_host.cpp's state machine on this model: max3421e:: and joystick:: are
// stand-ins here (the SPI bytes go to the model; the joystick side only counts).

#include <cstring>
#include <vector>

#define PROGMEM
#define memcpy_P memcpy
static uint8_t GPIOR0;
#include "../../firmware/usb_host.cpp"

namespace {

struct HostBench {
  Bench* b = nullptr;
  uint8_t forced[16];          // HRSLT for the next interrupt-IN polls (host_forced_n left)
  int forced_n = 0, forced_pos = 0;
  bool fake_xfer = false;      // a forced poll in flight: HXFRDNIRQ without the model
  bool fake_hrsl = false;      // ... and the next HRSL read gives its result
  uint8_t fake_result = 0;
  int cfg9_bytes = -1;         // >= 0: the GET_DESCRIPTOR(configuration, 9) reply is cut
  bool cfg9_active = false;
  std::vector<double> poll_s;  // times of interrupt-IN launches
  int reports = 0;
  std::vector<std::vector<uint8_t>> delivered;  // what reached joystick::report()
};
HostBench hb;

double sim_s() { return double(hb.b->now) / kCps; }

}  // namespace

namespace max3421e {
uint8_t hirq;
void init_pins() {}
void reset_pin(bool asserted) { hb.b->chip->reset_pin(!asserted); }
static void status() {
  hirq = uint8_t(hb.b->status | (hb.fake_xfer ? kHxfrDnIrq : 0));
}
uint8_t read(Reg r) {
  uint8_t v = hb.b->rd(r);
  if (r == kHrsl && hb.fake_hrsl) {
    v = uint8_t((v & 0xF0) | hb.fake_result);
    hb.fake_hrsl = false;
  }
  if (r == kRcvBc && hb.cfg9_active && hb.cfg9_bytes >= 0 && v > hb.cfg9_bytes)
    v = uint8_t(hb.cfg9_bytes);
  status();
  return v;
}
void write(Reg r, uint8_t v) {
  if (r == kHxfr && (v & 0xF0) == 0 && (v & 0x0F) != 0) {  // interrupt IN on EP1..15
    hb.poll_s.push_back(sim_s());
    if (hb.forced_pos < hb.forced_n) {
      hb.fake_xfer = hb.fake_hrsl = true;
      hb.fake_result = hb.forced[hb.forced_pos++];
      status();
      return;
    }
  }
  if (r == kHirq && (v & kHxfrDnIrq)) hb.fake_xfer = false;
  hb.b->wr(r, v);
  status();
}
void read_fifo(Reg r, uint8_t* dst, uint8_t n) {
  hb.b->chip->ss(false);
  hb.b->status = hb.b->chip->spi(uint8_t(r << 3));
  for (uint8_t i = 0; i < n; ++i) dst[i] = hb.b->chip->spi(0);
  hb.b->chip->ss(true);
  status();
}
void write_fifo(Reg r, const uint8_t* src, uint8_t n) {
  if (r == kSudFifo)  // GET_DESCRIPTOR(configuration) for 9 bytes
    hb.cfg9_active = src[0] == 0x80 && src[1] == 6 && src[3] == 2 && src[6] == 9;
  hb.b->wr_fifo(r, src, n);
  status();
}
}  // namespace max3421e

namespace joystick {
static dwt::hid::Layout g_layout;
static dwt::hid::Parser* g_parser;
static uint8_t g_buf[kMaxReport];
void descriptor_begin(uint16_t length) {
  delete g_parser;
  g_parser = new dwt::hid::Parser(g_layout, length);
}
void descriptor_byte(uint8_t b) { g_parser->feed(b); }
bool descriptor_end() { return g_parser->finish() == dwt::hid::Error::Ok; }
uint8_t report_size() { return g_layout.report_bytes; }
uint8_t report_id() { return g_layout.report_id; }
uint8_t* report_buffer() { return g_buf; }
void report(const uint8_t* d, uint8_t n, uint32_t) {
  ++hb.reports;
  hb.delivered.emplace_back(d, d + n);
}
void alive(uint32_t) {}
void update(uint8_t, uint16_t, bool, uint32_t) {}
}  // namespace joystick

namespace {

// usb::task() every 100 us of simulated time, the model's events in between.
struct Host {
  Bench b;
  explicit Host(const std::string& desc = kFreedom, const std::string& script = "")
      : b(false, "", 0, true) {
    if (desc != kFreedom || !script.empty()) {  // another device shape (`# usb:` line)
      std::string err;
      const std::string sp = script.empty() ? "" : write_tmp("usb_model_host.txt", script);
      REQUIRE(b.dev.load(write_tmp("usb_model_host.hex", desc), sp, &err));
      b.dev.set_faults(0, true);
    }
    hb = HostBench();
    hb.b = &b;
    usb::init();
  }
  uint8_t state() const { return usb::h.state; }
  // Runs until the host state is `s` (true) or `s_max` seconds pass (false).
  bool run_until(uint8_t s, double s_max) {
    for (double end = sim_s() + s_max; sim_s() < end;) {
      b.run_us(100);
      usb::task(uint32_t(b.now * 1e6 / kCps));
      if (state() == s) return true;
    }
    return false;
  }
  void run(double s) { run_until(0xFF, s); }
  void plug(bool on) { b.chip->plug(on, false); }
};

}  // namespace

TEST_CASE("host: enumerates the model and polls it") {
  Host h;
  h.plug(true);
  REQUIRE(h.run_until(usb::kRunning, 3.0));
  h.run(0.5);
  CHECK(hb.reports > 0);
}

// errors counts CONSECUTIVE failed polls (kRetries = 3 reset the bus). A NAK (nothing
// new: SET_IDLE was stalled) or a toggle error (the device repeated a packet, §3.5) is an
// answer and ends a run of failures.
TEST_CASE("host: NAKs and toggle errors between poll errors do not reset the bus") {
  for (uint8_t answer : {uint8_t(0x4), uint8_t(0x6)}) {  // hrNAK, hrTOGERR
    CAPTURE(int(answer));
    Host h;
    h.plug(true);
    REQUIRE(h.run_until(usb::kRunning, 3.0));
    const uint32_t resets = h.b.dev.stats().bus_resets;
    const uint8_t seq[] = {0xE, 0xE, answer, 0xE, 0xE, answer, 0xE, 0xE};  // hrTIMEOUT
    std::memcpy(hb.forced, seq, sizeof seq);
    hb.forced_n = sizeof seq;
    h.run(0.5);
    REQUIRE(hb.forced_pos == hb.forced_n);
    CHECK(h.state() == usb::kRunning);
    CHECK(h.b.dev.stats().bus_resets == resets);
    // Three in a row still reset it.
    const uint8_t three[] = {0xE, 0xE, 0xE};
    std::memcpy(hb.forced, three, sizeof three);
    hb.forced_n = 3;
    hb.forced_pos = 0;
    h.run(0.5);
    CHECK(h.b.dev.stats().bus_resets == resets + 1);
  }
}

// JoystickDriver's link times out 200 ms after a report (joystick_driver.h); the host may
// poll an interrupt endpoint more often than bInterval, so it polls at least every 100 ms.
TEST_CASE("host: a 250 ms bInterval is polled at least every 100 ms") {
  Host h(std::string("# usb: interval=250\n") + kFreedom);
  REQUIRE(h.b.dev.config().interval == 250);
  h.plug(true);
  REQUIRE(h.run_until(usb::kRunning, 3.0));
  h.run(1.0);
  REQUIRE(hb.poll_s.size() > 2);
  double gap = 0;
  for (size_t i = 1; i < hb.poll_s.size(); ++i) gap = std::max(gap, hb.poll_s[i] - hb.poll_s[i - 1]);
  CHECK(gap <= 0.1);
}

// wTotalLength is bytes 2-3 of the configuration descriptor (usb-facts §4.2): a reply
// of 2 bytes has none, whatever an earlier device said.
TEST_CASE("host: a configuration reply without wTotalLength fails the step") {
  Host h;
  h.plug(true);
  REQUIRE(h.run_until(usb::kRunning, 3.0));  // a first device: wTotalLength 34
  h.plug(false);
  REQUIRE(h.run_until(usb::kDetached, 0.1));
  hb.cfg9_bytes = 2;
  h.plug(true);
  CHECK(h.run_until(usb::kError, 3.0));
  CHECK((usb::h.faults & dwt::link::kFaultUsb) != 0);
  h.run(0.2);
  CHECK(h.state() != usb::kRunning);
}

// Two input reports, ID 1 the joystick's (4 bytes), ID 2 a vendor one of 16 bytes: with
// 8-byte packets report 2 comes as two full packets, the second one starting with 0x01.
// HID hosts tell reports apart by the ID and the lengths the descriptor gives; a packet
// inside report 2 must not pass for a joystick report.
TEST_CASE("host: a packet inside another report is not taken for the joystick's") {
  const std::string desc =
      "# usb: ep_mps=8\n"
      "05 01 09 04 A1 01 85 01 09 30 09 31 15 81 25 7F 75 08 95 02 81 02\n"
      "05 09 19 01 29 08 15 00 25 01 75 01 95 08 81 02\n"
      "85 02 06 00 FF 09 01 15 00 26 FF 00 75 08 95 0F 81 02 C0\n";
  const std::string script =
      "0.0 raw 01 00 00 00\n"
      "1.0 raw 02 00 00 00 00 00 00 00 01 7F 7F 01 00 00 00 00\n"
      "1.5 raw 01 10 20 01\n";
  Host h(desc, script);
  h.plug(true);
  REQUIRE(h.run_until(usb::kRunning, 3.0));
  h.run(2.0);
  REQUIRE(h.b.dev.stats().reports >= 3);
  std::vector<std::vector<uint8_t>> ones;
  for (const auto& r : hb.delivered)
    if (!r.empty() && r[0] == 1) ones.push_back(r);
  const std::vector<uint8_t> first = {1, 0, 0, 0}, last = {1, 0x10, 0x20, 1};
  REQUIRE(!ones.empty());
  CHECK(ones.front() == first);
  CHECK(ones.back() == last);
  for (const auto& r : ones) CHECK((r == first || r == last));  // nothing from report 2
}

// The bus reset raises CONDETIRQ itself, so check_detach() skips kBusReset: a device pulled
// out during the reset must still be seen as gone when the reset ends (SE0), not after
// three SETUP timeouts and a retry with kFaultUsb.
TEST_CASE("host: a detach during the bus reset is seen when the reset ends") {
  Host h;
  h.plug(true);
  REQUIRE(h.run_until(usb::kBusReset, 1.0));
  h.plug(false);
  CHECK(h.run_until(usb::kDetached, 0.1));  // reset (50 ms) + recovery (20 ms) + slack
  CHECK((usb::h.faults & dwt::link::kFaultUsb) == 0);
}
