#include "eeprom_file.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <vector>

#include <simavr/avr_eeprom.h>

namespace sim {
namespace {
bool fail(std::string* why, const std::string& what) {
  *why = what + ": " + std::strerror(errno);
  return false;
}
}  // namespace

bool load_eeprom(avr_t* avr, const std::string& path, std::string* why) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) {
    if (errno != ENOENT) return fail(why, "cannot read " + path);
    // Not there yet: it is created at the end, so check now that it can be.
    FILE* w = std::fopen(path.c_str(), "wb");
    if (!w) return fail(why, "cannot create " + path);
    std::fclose(w);
    std::remove(path.c_str());
    return true;
  }
  std::vector<uint8_t> bytes(kEepromSize + 1);
  const size_t n = std::fread(bytes.data(), 1, bytes.size(), f);
  const bool bad = std::ferror(f);
  std::fclose(f);
  if (bad) return fail(why, "cannot read " + path);
  if (n > kEepromSize) {
    *why = path + " is longer than the EEPROM (" + std::to_string(kEepromSize) + " bytes)";
    return false;
  }
  FILE* w = std::fopen(path.c_str(), "r+b");  // written back at the end
  if (!w) return fail(why, "cannot write " + path);
  std::fclose(w);
  if (n == 0) return true;
  // simavr's avr_ioctl returns -1 here even when the EEPROM module took the request (it
  // reports whether every module did): the result is not an error indication.
  avr_eeprom_desc_t d = {bytes.data(), 0, uint32_t(n)};
  avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
  return true;
}

bool save_eeprom(avr_t* avr, const std::string& path, std::string* why) {
  // Copied into our buffer (simavr copies when ee is set); its result is not checked, as
  // in load_eeprom.
  std::vector<uint8_t> bytes(kEepromSize, 0xFF);
  avr_eeprom_desc_t d = {bytes.data(), 0, kEepromSize};
  avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return fail(why, "cannot write " + path);
  const bool ok = std::fwrite(bytes.data(), 1, kEepromSize, f) == kEepromSize;
  if (std::fclose(f) != 0 || !ok) return fail(why, "cannot write " + path);
  return true;
}

}  // namespace sim
