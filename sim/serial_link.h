// The Uno's serial port as the host sees it: a pseudo-terminal carrying the AVR's UART0.
//
// Why not libsimavrparts' uart_pty: the Debian 1.6 build of it (1) feeds the UART from its
// own thread with no lock (the fix came later upstream), (2) reads the pty master into a
// size_t, so after the host closes the pty the read's -1/EIO turns into a flood of stale
// buffer bytes into the AVR's receiver, and (3) prints to stdout, which here carries the
// `pty:` line and the JSON summary. This bridge does the same job from simavr's own thread:
// a non-blocking master polled by a cycle timer, bytes handed to the UART only while it
// signals XON, so no byte is ever lost or invented by the simulator while a host has the
// port open.
//
// While none has it open, the Uno's USB-serial chip drops what the Uno sends: the host's
// driver stops reading a closed port. The bridge watches the pty's opens and closes
// (inotify) and keeps at most kUnheardBytes for a host that is not there; with one there
// it keeps up to 64 KiB behind the kernel's own buffer while that host is slow to read.
// Else a host opening the port after the simulator had run on alone got seconds of stale
// frames, and gaps where the backlog had overflowed. With --reset-on-open (open_reset.h)
// the open resets the AVR instead, and none of that reaches the host (but the first
// --open-stale-bytes of it).
#pragma once
#include <stdint.h>

#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "board.h"

namespace sim {

// Whether `link` may become the pty's symlink: nothing there yet, or a symlink (a
// previous run's), which is replaced; never a file or directory. Else false with *why.
bool link_path_ok(const std::string& link, std::string* why);

class SerialLink {
 public:
  explicit SerialLink(Board& b) : b_(b) {}
  ~SerialLink();
  // Opens the pty and connects it to UART0; `link` (optional, see link_path_ok) becomes a
  // symlink to it.
  bool open(const std::string& link);
  const std::string& name() const { return name_; }

  // Fault injection: bytes that reach the AVR's RX as if the host had sent them.
  void inject(const std::vector<uint8_t>& bytes);
  // Fault injection: the robot's TX line cut (a broken wire, a dead level shifter): from
  // now on nothing the AVR sends reaches the host, while what the host sends still
  // arrives.
  void cut_to_host() { cut_ = true; }

  // --reset-on-open (open_reset.h): `f` is called (from a cycle timer) when a host opens
  // the pty that no host had open, and what was kept for a host is dropped then: the
  // firmware sent it before the reset. While none has it, nothing goes into the pty's
  // kernel buffer, and what it held is dropped at the last close: a real port's buffer goes
  // with its last close, and a plain open would read it before the bridge saw the open.
  void reset_on_open(std::function<void()> f);
  // --open-stale-bytes N: at such an open, the first N bytes kept (what the firmware sent
  // first after the last close, or since the start) still reach the host, ahead of the
  // reset's silence: what a USB-serial chip held for a host that was not there (the
  // 16U2: its 128-byte ring and 64-byte endpoint) and hands over once one is.
  void stale_on_open(size_t n) { stale_ = n; }
  // Drops what is kept for a host, here and in the pty's kernel buffer, but its first
  // `keep` bytes.
  void discard_unheard(size_t keep = 0);

  uint64_t bytes_to_host() const { return tx_; }
  uint64_t bytes_from_host() const { return rx_; }
  uint64_t bytes_dropped() const { return dropped_; }  // host not reading, pty full
  uint64_t bytes_unheard() const { return unheard_; }  // dropped while no host had it open
  int hosts() const { return hosts_; }  // open descriptions of the pty now (-1: unknown)
  uint32_t first_opens() const { return first_opens_; }  // opens by a host when none had it
  uint64_t bytes_discarded() const { return discarded_; }  // by discard_unheard()
  uint64_t bytes_stale() const { return stale_sent_; }  // kept at opens (--open-stale-bytes)
  uint64_t bytes_injected() const { return injected_; }
  uint64_t bytes_cut() const { return cut_bytes_; }  // sent after cut_to_host()

 private:
  static void on_output(avr_irq_t* irq, uint32_t value, void* param);
  static void on_xon(avr_irq_t* irq, uint32_t value, void* param);
  static void on_xoff(avr_irq_t* irq, uint32_t value, void* param);
  static avr_cycle_count_t on_poll(avr_t* avr, avr_cycle_count_t when, void* param);
  void feed();
  void flush_out();
  void watch_hosts();

  Board& b_;
  int master_ = -1, slave_keep_ = -1;
  int notify_ = -1;  // inotify on the pty's slave: a host's opens and closes
  int hosts_ = -1;   // open by hosts now; -1 without inotify (then always kept, as before)
  std::function<void()> on_open_;  // set by reset_on_open()
  uint16_t polls_ = 0;
  std::string name_, link_;
  avr_irq_t* uart_in_ = nullptr;
  bool xoff_ = false;
  std::deque<uint8_t> to_avr_;
  std::vector<uint8_t> to_host_;
  uint64_t tx_ = 0, rx_ = 0, dropped_ = 0, unheard_ = 0, injected_ = 0, discarded_ = 0;
  uint32_t first_opens_ = 0;
  size_t stale_ = 0;
  uint64_t stale_sent_ = 0;
  bool cut_ = false;
  uint64_t cut_bytes_ = 0;
  uint64_t poll_cycles_ = 0;
};

}  // namespace sim
