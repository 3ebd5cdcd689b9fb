// The JSON summary printed at the end (last line of stdout, and --summary FILE).
#pragma once
#include <stdint.h>

#include <string>
#include <vector>

#include "as5047p.h"
#include "faults.h"
#include "ls7184.h"
#include "plant.h"
#include "probes.h"
#include "serial_link.h"
#include "tick_test.h"

namespace sim {

// A minimal JSON object writer: keys in insertion order, numbers printed exactly enough.
class Json {
 public:
  Json& num(const char* k, double v);
  Json& num(const char* k, int64_t v);
  Json& num(const char* k, uint64_t v) { return num(k, int64_t(v)); }
  Json& num(const char* k, uint32_t v) { return num(k, int64_t(v)); }
  Json& num(const char* k, int v) { return num(k, int64_t(v)); }
  Json& boolean(const char* k, bool v);
  Json& str(const char* k, const std::string& v);
  Json& raw(const char* k, const std::string& json);  // an already-formatted value
  std::string done() const { return "{" + body_ + "}"; }
  static std::string quote(const std::string& s);

 private:
  void key(const char* k);
  std::string body_;
};

struct RunInfo {
  std::string elf, end_state;
  double wall_seconds = 0;
  double sim_seconds = 0;
  uint64_t cycles = 0;
  int ls7184_mode = 1;
  double plant_hz = 0;
  double backlash_deg = 0;  // --backlash
  double tick_test_hz = 0;
  uint32_t flash_bytes = 0, data_bytes = 0, bss_bytes = 0;
  const Probes* probes = nullptr;
  Probes* probes_rw = nullptr;
  const Ls7184* enc[2] = {nullptr, nullptr};
  Plant* plant = nullptr;
  const SerialLink* link = nullptr;
  const Faults* faults = nullptr;
  const TickTest* tick = nullptr;
  std::string usb_json;
  const As5047p* alpha_sensor = nullptr;  // --alpha-sensor, else not fitted
  uint64_t spi_conflicts = 0;             // SpiBus::conflicts()
  uint32_t watchdog_forced = 0;  // see watchdog.h
  double watchdog_feed_max_us = 0, watchdog_timeout_us = 0;  // see watchdog.h
  double watchdog_feed_max_ratio = 0, watchdog_feed_late_max_us = 0;
  uint32_t open_resets = 0;     // --reset-on-open: resets by a host's open (open_reset.h)
  double reset_on_open_s = -1;  // its hold; < 0: off
};

std::string make_summary(const RunInfo& r);

}  // namespace sim
