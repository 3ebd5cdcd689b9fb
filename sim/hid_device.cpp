#include "hid_device.h"

#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace sim {

namespace {

void put16(std::vector<uint8_t>& v, unsigned x) {
  v.push_back(uint8_t(x));
  v.push_back(uint8_t(x >> 8));
}

std::vector<uint8_t> string_desc(const char* s) {
  std::vector<uint8_t> d{0, 3};
  for (; *s; ++s) put16(d, uint8_t(*s));
  d[0] = uint8_t(d.size());
  return d;
}

// `# usb: maxpkt0=64 ep_mps=8 interval=4 ...` inside a descriptor file. Each value must
// fit its descriptor field: a wider one would be cut (maxpkt0=264 would become 8).
bool apply_config(const std::string& text, UsbDeviceConfig* c, std::string* bad) {
  std::istringstream in(text);
  std::string kv;
  while (in >> kv) {
    size_t eq = kv.find('=');
    if (eq == std::string::npos) return *bad = "unknown usb setting " + kv, false;
    std::string k = kv.substr(0, eq);
    // The largest value each setting's field holds; 0: no such setting.
    const unsigned long max = k == "vid" || k == "pid" ? 0xFFFF
                              : k == "maxpkt0" || k == "ep" || k == "ep_mps" || k == "interval"
                                  ? 0xFF
                              : k == "extra_iface" ? 1
                                                   : 0;
    if (!max) return *bad = "unknown usb setting " + kv, false;
    const char* s = kv.c_str() + eq + 1;
    char* end = nullptr;
    unsigned long v = std::strtoul(s, &end, 0);  // strtoul takes "-1" as ULONG_MAX
    if (end == s || *end || *s == '-' || v > max)
      return *bad = "usb setting " + kv + ": not a number in 0.." + std::to_string(max), false;
    if (k == "vid") c->vid = uint16_t(v);
    else if (k == "pid") c->pid = uint16_t(v);
    else if (k == "maxpkt0") c->maxpkt0 = uint8_t(v);
    else if (k == "ep") c->ep = uint8_t(v);
    else if (k == "ep_mps") c->ep_mps = uint8_t(v);
    else if (k == "interval") c->interval = uint8_t(v);
    else c->extra_iface = v != 0;
  }
  return true;
}

}  // namespace

bool HidDevice::load(const std::string& descriptor_file, const std::string& script_file,
                     std::string* err) {
  struct stat st;
  if (::stat(descriptor_file.c_str(), &st) == 0 && !S_ISREG(st.st_mode))
    return *err = "joystick descriptor " + descriptor_file + ": not a regular file", false;
  std::ifstream f(descriptor_file);
  if (!f) return *err = "cannot read joystick descriptor " + descriptor_file, false;
  report_desc_.clear();  // a second load() replaces the device, it does not append
  cfg_ = UsbDeviceConfig();
  std::string line;
  while (std::getline(f, line)) {
    size_t h = line.find('#');
    if (h != std::string::npos) {
      std::string c = line.substr(h + 1);
      size_t u = c.find("usb:");
      std::string bad;
      if (u != std::string::npos && !apply_config(c.substr(u + 4), &cfg_, &bad))
        return *err = descriptor_file + ": " + bad, false;
      line.resize(h);
    }
    std::istringstream in(line);
    std::string tok;
    while (in >> tok) {
      char* end = nullptr;
      unsigned long v = std::strtoul(tok.c_str(), &end, 16);
      if (*end || tok.size() > 2)
        return *err = descriptor_file + ": bad hex " + printable_token(tok), false;
      report_desc_.push_back(uint8_t(v));
    }
  }
  if (report_desc_.empty()) return *err = descriptor_file + ": no bytes", false;
  if (cfg_.maxpkt0 != 8 && cfg_.maxpkt0 != 16 && cfg_.maxpkt0 != 32 && cfg_.maxpkt0 != 64)
    return *err = descriptor_file + ": maxpkt0 must be 8, 16, 32 or 64", false;
  if (cfg_.ep_mps == 0 || cfg_.ep_mps > 64 || !(cfg_.ep & 0x80))
    return *err = descriptor_file + ": ep must be IN, ep_mps 1..64", false;

  dwt::hid::Error e = dwt::hid::parse(report_desc_.data(), uint16_t(report_desc_.size()), layout_);
  if (e != dwt::hid::Error::Ok)  // still a device: the firmware must refuse it
    std::fprintf(stderr, "usb: %s: HID parser error %d; only raw script lines give reports\n",
                 descriptor_file.c_str(), int(e));
  if (!script_.load(script_file, err)) return false;

  device_desc_ = {18, 1, 0x10, 0x01, 0, 0, 0, cfg_.maxpkt0};
  put16(device_desc_, cfg_.vid);
  put16(device_desc_, cfg_.pid);
  put16(device_desc_, 0x0100);
  device_desc_.insert(device_desc_.end(), {1, 2, 0, 1});

  hid_iface_ = cfg_.extra_iface ? 1 : 0;
  config_desc_ = {9, 2, 0, 0, uint8_t(hid_iface_ + 1), 1, 0, 0x80, 15};
  if (cfg_.extra_iface)  // vendor interface with an interrupt-OUT endpoint: must be skipped
    config_desc_.insert(config_desc_.end(), {9, 4, 0, 0, 1, 0xFF, 0, 0, 0, 7, 5, 0x02, 3, 8, 0, 10});
  config_desc_.insert(config_desc_.end(), {9, 4, hid_iface_, 0, 1, 3, 0, 0, 0});
  config_desc_.insert(config_desc_.end(), {9, 0x21, 0x11, 0x01, 0, 1, 0x22});
  put16(config_desc_, unsigned(report_desc_.size()));
  config_desc_.insert(config_desc_.end(), {7, 5, cfg_.ep, 3, cfg_.ep_mps, 0, cfg_.interval});
  config_desc_[2] = uint8_t(config_desc_.size());
  config_desc_[3] = uint8_t(config_desc_.size() >> 8);
  return true;
}

double HidDevice::rand01() {  // xorshift64: repeatable runs
  rng_ ^= rng_ << 13;
  rng_ ^= rng_ >> 7;
  rng_ ^= rng_ << 17;
  return double(rng_ >> 11) / double(1ull << 53);
}

void HidDevice::power(bool on) {
  powered_ = on;
  was_reset_ = false;
  stats_.report_desc_read = false;
  addr_ = config_ = 0;
  ctl_active_ = false;
}

void HidDevice::bus_reset() {
  if (!powered_) return;
  ++stats_.bus_resets;
  was_reset_ = true;
  stats_.report_desc_read = false;
  addr_ = config_ = 0;
  ctl_active_ = false;
  ep_tog_ = 0;
  idle_ms_ = -2;
  pending_.clear();
  last_sent_.clear();
  last_pkt_.clear();
}

Answer HidDevice::setup(uint8_t addr, const uint8_t p[8]) {
  if (!responds(addr)) return Answer::None;
  ++stats_.setups;
  std::copy(p, p + 8, req_);
  ctl_active_ = true;
  ctl_in_ = p[0] & 0x80;
  ctl_stall_ = false;
  ctl_nak_once_ = true;  // every data stage starts with one NAK: "preparing the data"
  ctl_pos_ = 0;
  ctl_tog_ = 1;
  ctl_last_full_ = false;
  ctl_data_.clear();
  uint8_t type = p[3], index = p[2];
  unsigned windex = p[4] | (p[5] << 8), wlength = p[6] | (p[7] << 8);
  uint16_t rq = uint16_t(p[0] << 8 | p[1]);
  switch (rq) {
    case 0x8006:  // GET_DESCRIPTOR, device recipient
      if (type == 1) ctl_data_ = device_desc_;
      else if (type == 2 && index == 0) ctl_data_ = config_desc_;
      else if (type == 3 && index == 0) ctl_data_ = {4, 3, 0x09, 0x04};
      else if (type == 3 && index == 1) ctl_data_ = string_desc("Logitech");
      else if (type == 3 && index == 2) ctl_data_ = string_desc("Logitech Freedom 2.4");
      else ctl_stall_ = true;
      break;
    case 0x8106:  // GET_DESCRIPTOR, interface recipient: HID class descriptors
      if (windex == hid_iface_ && type == 0x22) ctl_data_ = report_desc_;
      else if (windex == hid_iface_ && type == 0x21)
        ctl_data_.assign(config_desc_.end() - 16, config_desc_.end() - 7);
      else ctl_stall_ = true;
      break;
    case 0x8000: ctl_data_ = {0, 0}; break;        // GET_STATUS
    case 0x8008: ctl_data_ = {config_}; break;     // GET_CONFIGURATION
    case 0x0005: ctl_stall_ = index > 127; break;  // SET_ADDRESS
    case 0x0009: ctl_stall_ = index > 1; break;    // SET_CONFIGURATION
    case 0x210A:                                   // SET_IDLE
      stats_.set_idle_seen = true;
      ctl_stall_ = stall_set_idle_ || windex != hid_iface_;
      break;
    case 0x210B: ctl_stall_ = windex != hid_iface_; break;  // SET_PROTOCOL
    case 0xA102: ctl_data_ = {uint8_t(idle_ms_ > 0 ? idle_ms_ / 4 : 0)}; break;  // GET_IDLE
    default: ctl_stall_ = true; break;  // GET_REPORT too: the Extreme 3D Pro times out
  }
  if (ctl_data_.size() > wlength) ctl_data_.resize(wlength);
  return Answer::Ack;  // a SETUP is always ACKed; refusals STALL the next stage
}

void HidDevice::control_status_done() {
  ctl_active_ = false;
  ++stats_.control_done;
  uint16_t rq = uint16_t(req_[0] << 8 | req_[1]);
  if (rq == 0x0005) addr_ = req_[2] & 0x7F;  // the new address counts after the status stage
  if (rq == 0x0009) {
    config_ = req_[2];
    ep_tog_ = 0;  // SET_CONFIGURATION resets the data toggle to DATA0
    pending_.clear();
    last_sent_.clear();
    last_pkt_.clear();
  }
  if (rq == 0x210A) stats_.idle_ms = idle_ms_ = req_[3] * 4;
  if (rq == 0x8106 && req_[3] == 0x22 && ctl_pos_ >= report_desc_.size()) {
    stats_.report_desc_read = true;
    if (config_) ++stats_.enumerations;
  }
}

Answer HidDevice::in(uint8_t addr, uint8_t ep, double t, uint8_t* buf, uint8_t* n,
                     uint8_t* tog) {
  *n = 0;
  if (!responds(addr)) return Answer::None;
  if (ep == 0) {
    if (!ctl_active_) return Answer::Stall;
    if (ctl_stall_) return ++stats_.stalls, Answer::Stall;
    if (!ctl_in_) {  // status stage of a write or no-data request: zero-length DATA1
      *tog = 1;
      control_status_done();
      return Answer::Data;
    }
    if (ctl_nak_once_) {
      ctl_nak_once_ = false;
      return ++stats_.naks, Answer::Nak;
    }
    size_t k = std::min(ctl_data_.size() - ctl_pos_, size_t(cfg_.maxpkt0));
    std::copy(ctl_data_.begin() + ctl_pos_, ctl_data_.begin() + ctl_pos_ + k, buf);
    ctl_pos_ += k;
    *n = uint8_t(k);
    *tog = ctl_tog_;
    ctl_tog_ ^= 1;
    return Answer::Data;
  }
  ended_report_ = false;
  if (ep != (cfg_.ep & 0x0F) || config_ == 0) return Answer::Stall;
  ++stats_.int_polls;
  if (pending_.empty()) {
    const JoystickInput& now = script_.at(t);
    if (now.nak) return ++stats_.naks, Answer::Nak;  // a "nak" line: the device hung
    const bool stale = now.stale;  // a "stale" script line: lost ACKs for good
    if (!stale && rand01() < nak_rate_) return ++stats_.naks, Answer::Nak;
    if (!last_pkt_.empty() && (stale || rand01() < nak_rate_ / 10)) {
      // Our ACK of the last packet was "lost": the same data and toggle again, which
      // the host must discard (HRSL TOGERR).
      std::copy(last_pkt_.begin(), last_pkt_.end(), buf);
      *n = uint8_t(last_pkt_.size());
      *tog = last_pkt_tog_;
      return ++stats_.retransmits, Answer::Data;
    }
    std::vector<uint8_t> r = encode_report(script_.at(t), layout_);
    bool send = idle_ms_ == -2 || r != last_sent_ ||
                (idle_ms_ > 0 && t - last_sent_t_ >= idle_ms_ / 1000.0 - 1e-9);
    if (!send) return Answer::Nak;  // idle: nothing new to say
    last_sent_ = r;
    last_sent_t_ = t;
    pending_ = r;
    pending_pos_ = 0;
    ++stats_.reports;
    stats_.report_bytes += uint32_t(r.size());
  }
  size_t k = std::min(pending_.size() - pending_pos_, size_t(cfg_.ep_mps));
  std::copy(pending_.begin() + pending_pos_, pending_.begin() + pending_pos_ + k, buf);
  pending_pos_ += k;
  // A report of exactly n * ep_mps bytes ends without a short packet; HID hosts know
  // the report length from the descriptor.
  if (pending_pos_ >= pending_.size()) {
    pending_.clear();
    ended_report_ = true;
  }
  *n = uint8_t(k);
  last_pkt_.assign(buf, buf + k);
  last_pkt_tog_ = *tog = ep_tog_;
  ep_tog_ ^= 1;
  return Answer::Data;
}

Answer HidDevice::out(uint8_t addr, uint8_t ep, uint8_t, const uint8_t*, uint8_t) {
  if (!responds(addr)) return Answer::None;
  if (ep != 0 || !ctl_active_) return Answer::Stall;
  if (ctl_stall_) return ++stats_.stalls, Answer::Stall;
  if (ctl_in_) control_status_done();  // zero-length status OUT of a control read
  return Answer::Ack;                  // (data of a control write is ignored)
}

}  // namespace sim
