// The HID report descriptors of test/data/joystick (`*.hex`): hex bytes separated by white
// space, `#` to the end of a line a comment (the files say where each descriptor comes
// from), as the simulated joystick reads them too (sim/hid_device.cpp). Read from the repo
// root, the native tests' working directory.
#pragma once
#include <doctest/doctest.h>
#include <stdint.h>

#include <fstream>
#include <string>
#include <vector>

inline std::vector<uint8_t> load_hex(const char* name) {
  const std::string path = std::string("test/data/joystick/") + name;
  std::ifstream in(path.c_str());
  REQUIRE_MESSAGE(in.good(), "cannot open " << path << " (run from the repo root)");
  std::vector<uint8_t> out;
  std::string line;
  while (std::getline(in, line)) {
    const std::string::size_type hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    size_t at = 0;
    while (at < line.size()) {
      const size_t start = line.find_first_not_of(" \t\r", at);
      if (start == std::string::npos) break;
      size_t end = line.find_first_of(" \t\r", start);
      if (end == std::string::npos) end = line.size();
      out.push_back(uint8_t(std::stoul(line.substr(start, end - start), nullptr, 16)));
      at = end;
    }
  }
  return out;
}
