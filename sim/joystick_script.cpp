#include "joystick_script.h"

#include <sys/stat.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace sim {

namespace {

bool parse_hex_bytes(std::istringstream& in, std::vector<uint8_t>* out) {
  std::string tok;
  while (in >> tok) {
    if (tok[0] == '#') break;
    for (size_t i = 0; i < tok.size(); i += 2) {  // "0a0b" or "0a" "0b"
      std::string two = tok.substr(i, 2);
      char* end = nullptr;
      unsigned long v = std::strtoul(two.c_str(), &end, 16);
      if (two.size() != 2 || *end) return false;
      out->push_back(uint8_t(v));
    }
  }
  return true;
}

// Writes the low `size` bits of v at bit `off` (LSB first, HID bit order).
void put_bits(std::vector<uint8_t>& r, size_t base, unsigned off, unsigned size, uint32_t v) {
  for (unsigned i = 0; i < size; ++i) {
    size_t bit = base * 8 + off + i;
    if (bit / 8 >= r.size()) return;
    if ((v >> i) & 1) r[bit / 8] |= uint8_t(1u << (bit % 8));
  }
}

void put_axis(std::vector<uint8_t>& r, size_t base, const dwt::hid::Field& f, double v) {
  if (!f.present()) return;
  if (std::isnan(v)) v = 0;  // load() refuses NaN; never cast one to an integer
  if (v < -1) v = -1;
  if (v > 1) v = 1;
  double lo = f.logical_min(), hi = f.logical_max();
  // Round half up: 0.0 on 0..1023 gives 512, on 0..255 gives 128 (the Freedom's centres).
  int64_t x = int64_t(std::floor(lo + (v + 1) / 2 * (hi - lo) + 0.5));
  put_bits(r, base, f.offset(), f.size(), uint32_t(x));
}

void put_hat(std::vector<uint8_t>& r, size_t base, const dwt::hid::Field& f, int hat) {
  if (!f.present()) return;
  // 64 bits: hi + 1 or hi - lo + 1 of a range such as INT32_MIN..0x10000 (the parser
  // takes it) and a 32-bit field's 1 << size overflow 32.
  const int64_t lo = f.logical_min(), hi = f.logical_max();
  int64_t v;
  if (hat < 0) {
    // Centred is a value outside the logical range: above it if the field holds it, else
    // below. One step of the decoder's shift (Field::shift): hi + 1 would read as hi.
    // What the field holds: two's complement when the range is signed, and never past
    // INT32_MAX (the decoder reads 32 bits as int32).
    const unsigned n = f.size();
    const int64_t step = int64_t(1) << f.shift();
    const int64_t top = f.is_signed() || n == 32 ? (int64_t(1) << (n - 1)) - 1
                                                 : (int64_t(1) << n) - 1;
    const int64_t bottom = f.is_signed() ? -(int64_t(1) << (n - 1)) : 0;
    v = hi + step <= top ? hi + step : lo - step >= bottom ? lo - step : lo - 1;
  } else {
    const int64_t steps = hi - lo + 1;  // 8 positions, or 4 for a 4-way hat
    v = lo + (steps >= 8 ? hat : hat * steps / 8);
  }
  put_bits(r, base, f.offset(), f.size(), uint32_t(uint64_t(v)));
}

// A whole token as a finite number (strtod alone takes "abc" as 0 and "nan", "inf").
bool finite_number(const std::string& w, double* out) {
  char* end = nullptr;
  *out = std::strtod(w.c_str(), &end);
  return end != w.c_str() && !*end && std::isfinite(*out);
}

}  // namespace

std::string printable_token(const std::string& tok) {
  const size_t kMax = 24;
  std::string out;
  for (size_t i = 0; i < tok.size() && i < kMax; ++i) {
    const unsigned char c = static_cast<unsigned char>(tok[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += char(c);
    } else {
      char hex[5];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
    }
  }
  if (tok.size() > kMax) out += "...";
  return out;
}

bool JoystickScript::load(const std::string& file, std::string* err) {
  lines_.clear();
  if (file.empty()) return true;
  struct stat st;
  if (::stat(file.c_str(), &st) == 0 && !S_ISREG(st.st_mode)) {
    *err = "joystick script " + file + ": not a regular file";  // a directory reads as empty
    return false;
  }
  std::ifstream f(file);
  if (!f) {
    *err = "cannot read joystick script " + file;
    return false;
  }
  std::string line;
  int no = 0;
  double last_t = -1e300;
  while (std::getline(f, line)) {
    ++no;
    size_t h = line.find('#');
    if (h != std::string::npos) line.resize(h);
    std::istringstream in(line);
    JoystickInput j;
    if (!(in >> j.t)) {
      std::string rest;
      if (std::istringstream(line) >> rest) goto bad;
      continue;  // blank or comment
    }
    {
      std::string w;
      if (!(in >> w)) goto bad;
      if (w == "stale") {
        j.stale = true;
      } else if (w == "nak") {
        j.nak = true;
      } else if (w == "raw") {
        j.raw = true;
        if (!parse_hex_bytes(in, &j.bytes) || j.bytes.empty() || j.bytes.size() > 64) goto bad;
      } else {
        if (!finite_number(w, &j.x)) {
          *err = file + ":" + std::to_string(no) + ": x is not a finite number: " + printable_token(w);
          return false;
        }
        std::string hat, buttons;
        if (!(in >> j.y >> j.rz >> j.throttle >> hat >> buttons)) goto bad;
        if (hat == "c" || hat == "-1") j.hat = -1;
        else if (hat.size() == 1 && hat[0] >= '0' && hat[0] <= '7') j.hat = hat[0] - '0';
        else goto bad;
        char* end = nullptr;
        j.buttons = uint32_t(std::strtoul(buttons.c_str(), &end, 16));
        if (*end) goto bad;
      }
    }
    if (j.t < last_t) goto bad;  // times must not go backwards
    last_t = j.t;
    lines_.push_back(j);
    continue;
  bad:
    *err = file + ":" + std::to_string(no) + ": bad joystick script line";
    return false;
  }
  return true;
}

const JoystickInput& JoystickScript::at(double t) const {
  const JoystickInput* cur = &neutral_;
  for (const JoystickInput& j : lines_) {
    if (j.t > t) break;
    cur = &j;
  }
  return *cur;
}

std::vector<uint8_t> encode_report(const JoystickInput& in, const dwt::hid::Layout& l) {
  if (in.raw) return in.bytes;
  std::vector<uint8_t> r(l.report_bytes, 0);
  size_t base = 0;
  if (r.empty()) return r;  // a refused descriptor (report_id may be set): no layout
  if (l.report_id) {
    r[0] = l.report_id;
    base = 1;
  }
  put_axis(r, base, l.x, in.x);
  put_axis(r, base, l.y, in.y);
  put_axis(r, base, l.rz, in.rz);
  put_axis(r, base, l.throttle, in.throttle);
  put_hat(r, base, l.hat, in.hat);
  for (const dwt::hid::ButtonRun& run : l.buttons) {
    for (unsigned i = 0; i < run.count(); ++i) {
      unsigned b = run.first - 1 + i;
      put_bits(r, base, run.offset() + i, 1, (in.buttons >> b) & 1);
    }
  }
  return r;
}

}  // namespace sim
