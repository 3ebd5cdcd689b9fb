// Behavioural model of the MAX3421E in host mode (usb-facts.md §1-3), independent of
// simavr: the simavr glue (attach_usb in max3421e_model.cpp) feeds it SPI bytes, SS and
// RES# edges, and runs its timed events; a native test can do the same by hand.
#pragma once
#include <stdint.h>

#include <functional>
#include <string>

#include "hid_device.h"

namespace sim {

class Max3421eModel {
 public:
  enum Event { kOscOk, kBusResetDone, kXferDone, kFrame, kResumeDone, kEvents };

  struct Hooks {
    std::function<uint64_t()> now;                         // cycles
    std::function<void(Event, uint64_t)> schedule;         // after this many cycles
    std::function<void(Event)> cancel;
    std::function<void(bool)> int_pin;                     // INT level on change
  };

  Max3421eModel(HidDevice* dev, const Hooks& hooks, double cycles_per_s,
                bool chipres_clears_pinctl);

  // SPI: SS edges and one byte exchanged (MOSI in, MISO out).
  void ss(bool high);
  bool selected() const { return selected_; }  // SS low: spi() takes the byte
  uint8_t spi(uint8_t mosi);
  void reset_pin(bool high);  // RES#: low holds the chip in reset
  void event(Event e);
  void plug(bool attached, bool low_speed);

  std::string summary_json() const;
  uint8_t reg(int r) const { return r_[r]; }  // for tests

 private:
  void power_on_reset();
  void chip_reset(bool keep_pinctl);
  uint8_t read_reg(uint8_t r);
  void write_reg(uint8_t r, uint8_t v);
  void launch(uint8_t hxfr);
  void finish_xfer();
  void sample_bus();
  void update_int();
  void update_frame_timer();
  bool osc_ok() const { return osc_running_ && !in_reset_; }
  bool fdup() const { return r_[17] & 0x10; }
  double now_s() const { return double(hooks_.now()) / cps_; }
  uint64_t us(double u) const { return uint64_t(u * cps_ / 1e6); }

  HidDevice* dev_;
  Hooks hooks_;
  double cps_;
  bool chipres_clears_pinctl_;

  uint8_t r_[32] = {0};
  bool in_reset_ = false, osc_running_ = false, chipres_ = false;
  // SPI command in progress
  bool selected_ = false;
  int byte_idx_ = 0;
  uint8_t cmd_reg_ = 0;
  bool cmd_write_ = false;
  // FIFOs: RCVFIFO is double-buffered
  uint8_t rcv_[2][64] = {{0}};
  uint8_t rcv_n_[2] = {0, 0};
  int rcv_count_ = 0, rcv_pos_ = 0;
  uint8_t snd_[64] = {0};
  int snd_pos_ = 0;
  uint8_t sud_[8] = {0};
  int sud_pos_ = 0;
  // SIE
  bool busy_ = false, bus_reset_ = false, resume_ = false, sample_rd_ = false;
  uint8_t xfer_tok_ = 0, rcv_tog_ = 0, snd_tog_ = 0, jk_ = 0;
  bool attached_ = false, dev_low_speed_ = false, frame_on_ = false;
  bool int_level_ = true;
  uint16_t frame_ = 0;

  struct Stats {
    uint64_t spi_cmds = 0, burst_violations = 0, xfers = 0, hxfr_while_busy = 0;
    uint64_t results[16] = {0};
    uint64_t setups = 0, ins = 0, outs = 0, hs = 0, frames = 0, chip_resets = 0;
    uint64_t bus_resets = 0, plugs = 0, unplugs = 0, rcv_overruns = 0;
    uint64_t int_packets = 0, int_reports = 0, int_report_bytes = 0;
    double first_report_s = -1, last_report_s = -1, enumerated_s = -1, last_enumerated_s = -1;
    uint64_t enumerations_seen = 0;
  } st_;
};

}  // namespace sim
