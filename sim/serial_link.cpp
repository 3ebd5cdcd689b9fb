#include "serial_link.h"

#include <errno.h>
#include <fcntl.h>
#include <pty.h>
#include <sys/inotify.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <termios.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <utility>

extern "C" {
#include <avr_uart.h>
}

namespace sim {

// 100 us of simulated time: 5 bytes at 500 kbaud, far less than the UART's 64-byte input
// FIFO, and cheap (one non-blocking read per poll).
static constexpr double kPollSeconds = 100e-6;
static constexpr size_t kMaxPending = 1 << 16;  // to-host backlog kept while the pty is full
// Kept while no host has the port open: a few frames, so that a host that opens it just
// after the simulator started (the tests, dwt hil) still sees the boot's first frames.
static constexpr size_t kUnheardBytes = 1024;
// The opens and closes are read every this many polls (1 ms of simulated time).
static constexpr uint16_t kWatchPolls = 10;

bool link_path_ok(const std::string& link, std::string* why) {
  struct stat st;
  if (::lstat(link.c_str(), &st) != 0) {
    if (errno == ENOENT) return true;
    return *why = std::strerror(errno), false;
  }
  if (!S_ISLNK(st.st_mode)) return *why = "exists and is not a symlink", false;
  return true;
}

SerialLink::~SerialLink() {
  if (!link_.empty()) ::unlink(link_.c_str());
  if (master_ >= 0) ::close(master_);
  if (notify_ >= 0) ::close(notify_);
  if (slave_keep_ >= 0) ::close(slave_keep_);
}

bool SerialLink::open(const std::string& link) {
  int m = -1, s = -1;
  char name[128];
  if (openpty(&m, &s, name, nullptr, nullptr) < 0) {
    std::perror("openpty");
    return false;
  }
  termios tio;
  tcgetattr(s, &tio);
  cfmakeraw(&tio);  // binary COBS frames: no echo, no CR/LF translation, no signals
  tcsetattr(s, TCSANOW, &tio);
  tcgetattr(m, &tio);
  cfmakeraw(&tio);
  tcsetattr(m, TCSANOW, &tio);
  fcntl(m, F_SETFL, fcntl(m, F_GETFL) | O_NONBLOCK);
  master_ = m;
  // Keeping one slave descriptor open means the master never sees EIO/hang-up between two
  // host sessions; we never read from it, so what the pty holds goes to whoever opens it
  // next (no more than kUnheardBytes of what came while nobody had it open: watch_hosts).
  slave_keep_ = s;
  name_ = name;
  // Our own slave descriptor was opened before the watch: only the hosts' count.
  notify_ = inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
  if (notify_ >= 0 && inotify_add_watch(notify_, name, IN_OPEN | IN_CLOSE) >= 0) {
    hosts_ = 0;
  } else {
    std::fprintf(stderr, "dwt-robot-sim: cannot watch %s (%s): the serial link keeps what "
                         "it sends while no host has it open\n", name, std::strerror(errno));
  }
  if (!link.empty()) {
    std::string why;
    if (!link_path_ok(link, &why)) {  // main checked it too; unlink only a symlink
      std::fprintf(stderr, "dwt-robot-sim: --pty-link: %s: %s\n", why.c_str(), link.c_str());
      return false;
    }
    ::unlink(link.c_str());
    if (::symlink(name, link.c_str()) != 0) {
      std::fprintf(stderr, "dwt-robot-sim: cannot create %s: %s\n", link.c_str(),
                   std::strerror(errno));
    } else {
      link_ = link;
    }
  }

  // Without this, simavr's UART also prints every transmitted byte on stdout.
  uint32_t f = 0;
  avr_ioctl(b_.avr, AVR_IOCTL_UART_GET_FLAGS('0'), &f);
  f &= ~AVR_UART_FLAG_STDIO;
  avr_ioctl(b_.avr, AVR_IOCTL_UART_SET_FLAGS('0'), &f);
  avr_irq_register_notify(avr_io_getirq(b_.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                          on_output, this);
  avr_irq_register_notify(avr_io_getirq(b_.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                          on_xon, this);
  avr_irq_register_notify(avr_io_getirq(b_.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                          on_xoff, this);
  uart_in_ = avr_io_getirq(b_.avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  poll_cycles_ = b_.cycles_of(kPollSeconds);
  b_.at(b_.cycle() + poll_cycles_, on_poll, this);
  b_.rearm.push_back([this] {
    xoff_ = false;
    b_.at(b_.cycle() + poll_cycles_, on_poll, this);
  });
  return true;
}

void SerialLink::inject(const std::vector<uint8_t>& bytes) {
  for (uint8_t v : bytes) to_avr_.push_back(v);
  injected_ += bytes.size();
  feed();
}

void SerialLink::on_output(avr_irq_t*, uint32_t value, void* param) {
  SerialLink& s = *static_cast<SerialLink*>(param);
  s.tx_++;
  if (s.cut_) {
    s.cut_bytes_++;
    return;
  }
  if (s.hosts_ == 0 && s.to_host_.size() >= kUnheardBytes) {
    s.unheard_++;  // nobody has the port open: the USB-serial chip drops it
    return;
  }
  if (s.to_host_.size() >= kMaxPending) {
    s.dropped_++;  // the host is not reading; like a USB-serial chip, drop
    return;
  }
  s.to_host_.push_back(uint8_t(value));
  if (s.to_host_.size() >= 64) s.flush_out();
}

void SerialLink::on_xon(avr_irq_t*, uint32_t, void* param) {
  SerialLink& s = *static_cast<SerialLink*>(param);
  s.xoff_ = false;
  s.feed();
}

void SerialLink::on_xoff(avr_irq_t*, uint32_t, void* param) {
  static_cast<SerialLink*>(param)->xoff_ = true;
}

void SerialLink::feed() {
  while (!xoff_ && !to_avr_.empty()) {
    const uint8_t v = to_avr_.front();
    to_avr_.pop_front();
    avr_raise_irq(uart_in_, v);  // may call on_xoff() when the UART's FIFO fills
  }
}

void SerialLink::watch_hosts() {
  alignas(inotify_event) char buf[512];
  for (;;) {
    const ssize_t n = ::read(notify_, buf, sizeof buf);
    if (n <= 0) return;  // EAGAIN: nothing new
    for (ssize_t at = 0; at < n;) {
      const inotify_event* e = reinterpret_cast<const inotify_event*>(buf + at);
      if ((e->mask & IN_OPEN) && hosts_++ == 0) {
        first_opens_++;
        // Now, before this poll writes its backlog: a waiting host reads it at once.
        if (on_open_) discard_unheard(stale_), on_open_();
      }
      if ((e->mask & IN_CLOSE) && hosts_ > 0 && --hosts_ == 0 && on_open_) discard_unheard();
      at += ssize_t(sizeof(inotify_event) + e->len);
    }
  }
}

void SerialLink::reset_on_open(std::function<void()> f) { on_open_ = std::move(f); }

void SerialLink::discard_unheard(size_t keep) {
  int queued = 0;
  if (::ioctl(slave_keep_, FIONREAD, &queued) == 0 && queued > 0) discarded_ += uint64_t(queued);
  tcflush(slave_keep_, TCIFLUSH);  // the tty's input queue, whoever reads it
  // While no host had the port, nothing went past to_host_ (flush_out), so its first bytes
  // are the oldest since the last close.
  if (keep > to_host_.size()) keep = to_host_.size();
  stale_sent_ += keep;
  discarded_ += to_host_.size() - keep;
  to_host_.resize(keep);
}

void SerialLink::flush_out() {
  // Nobody there: what the kernel's buffer took would go to the next host (a pyserial
  // open flushes it; a plain open does not), so it gets only kUnheardBytes of it too.
  if (hosts_ == 0) {
    if (on_open_) return;  // --reset-on-open: kept here until the open discards it
    int queued = 0;
    if (::ioctl(slave_keep_, FIONREAD, &queued) == 0 && size_t(queued) >= kUnheardBytes)
      return;
  }
  size_t done = 0;
  while (done < to_host_.size()) {
    const ssize_t n = ::write(master_, to_host_.data() + done, to_host_.size() - done);
    if (n <= 0) break;  // EAGAIN: pty buffer full, keep the rest for the next poll
    done += size_t(n);
  }
  to_host_.erase(to_host_.begin(), to_host_.begin() + long(done));
}

avr_cycle_count_t SerialLink::on_poll(avr_t*, avr_cycle_count_t when, void* param) {
  SerialLink& s = *static_cast<SerialLink*>(param);
  if (s.hosts_ >= 0 && ++s.polls_ >= kWatchPolls) {
    s.polls_ = 0;
    s.watch_hosts();
  }
  if (!s.to_host_.empty()) s.flush_out();
  uint8_t buf[256];
  // Read only while the UART can take bytes: what stays in the pty is the host's backlog,
  // as with a real USB-serial chip's buffer.
  if (s.to_avr_.size() < 64) {
    const ssize_t n = ::read(s.master_, buf, sizeof buf);
    if (n > 0) {
      for (ssize_t i = 0; i < n; i++) s.to_avr_.push_back(buf[i]);
      s.rx_ += uint64_t(n);
    }
  }
  s.feed();
  return when + s.poll_cycles_;
}

}  // namespace sim
