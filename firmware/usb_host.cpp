// USB host for one HID joystick on a MAX3421E: attach/detach, bus reset, enumeration and
// interrupt-IN polling as one non-blocking state machine (usb-facts.md §3-4).
//
// Each usb::task() call does at most one of: a bus sample, one transaction launch, one
// transaction completion, or draining up to 8 bytes of the receive FIFO. That keeps a
// call near 20-60 us at 8 MHz SPI; the chip runs the transaction itself in between.
// No call waits for the chip: every wait is a deadline against now_us, kept in 16-bit
// ticks of 1.024 ms (now_us >> 10): all waits are < 5 s, and 16-bit compares are half
// the code of 32-bit ones.
#if defined(__AVR__)  // test/test_usb_model compiles this file natively, with stand-ins
#include <avr/io.h>
#include <avr/pgmspace.h>
#endif

#include "joystick.h"
#include "max3421e.h"
#include "pins.h"
#include "usb_host.h"
#include <dwt/link.h>

namespace usb {
namespace {

namespace m = max3421e;

const uint8_t kAddr = 1;            // the one device gets address 1
const uint8_t kRetries = 3;         // timeouts/errors per transaction (felis USB_RETRY_LIMIT)
const uint16_t kNakLimit = 977;  // ticks (1 s): a control transfer NAKed this long fails
const uint8_t kChunk = 8;           // FIFO bytes handled per task() call
const uint8_t kSkip = 0xFF;         // rep_fill: in another report, until a short packet

// Enumeration steps, in order (usb_state = kEnumerating | step while they run).
enum Step : uint8_t {
  kGetDev8, kSetAddr, kGetDev18, kGetCfg9, kGetCfg, kSetConfig, kSetIdle, kGetReport,
  kPoll  // not a control transfer: interrupt-IN polling
};
enum Phase : uint8_t { kIdle, kSetup, kData, kDrain, kStatus };

// SETUP packets per step (usb-facts.md §4.1); send_setup() fills in the configuration
// value, the interface and the lengths learnt on the way.
const uint8_t kSetups[kPoll][8] PROGMEM = {
    {0x80, 6, 0, 1, 0, 0, 8, 0},        // GET_DESCRIPTOR(device), 8 bytes
    {0x00, 5, kAddr, 0, 0, 0, 0, 0},    // SET_ADDRESS
    {0x80, 6, 0, 1, 0, 0, 18, 0},       // GET_DESCRIPTOR(device), 18 bytes
    {0x80, 6, 0, 2, 0, 0, 9, 0},        // GET_DESCRIPTOR(configuration), 9 bytes
    {0x80, 6, 0, 2, 0, 0, 0, 0},        // ... wTotalLength bytes
    {0x00, 9, 0, 0, 0, 0, 0, 0},        // SET_CONFIGURATION(bConfigurationValue)
    // SET_IDLE with a 100 ms duration (wValueH, 4 ms units): a still stick keeps
    // reporting, so a missing report really means a lost link (joystick.cpp timeout).
    {0x21, 0x0A, 0, 25, 0, 0, 0, 0},
    {0x81, 6, 0, 0x22, 0, 0, 0, 0},     // GET_DESCRIPTOR(report), wDescriptorLength
};

struct Host {
  uint32_t now_us;      // of the current task() call
  uint16_t now;         // now_us >> 10: ticks of 1.024 ms

  uint8_t state;        // UsbState
  Step step;
  Phase phase;
  uint8_t tok;          // HXFR value of the transaction in flight
  uint8_t tries;
  uint8_t mode;         // MODE register value while attached (LOWSPEED, SOFKAENAB)
  uint16_t deadline;    // end of the current wait / retry pause
  uint16_t t0;          // start of the current transfer (NAK limit)
  uint16_t left;        // control data bytes still expected
  uint16_t pos;         // control data byte index (sink position)
  uint8_t fifo_left;    // bytes of the current RCVFIFO buffer not yet read
  uint8_t last_n;       // size of that buffer (short packet check)
  uint8_t errors;       // consecutive interrupt-IN errors
  uint16_t faults;
  // Device, from its descriptors.
  uint8_t maxpkt0, cfg_value, iface, ep, ep_mps, interval;
  uint16_t total, rep_len;
  uint8_t toggle;       // interrupt-IN data toggle (0/1)
  uint16_t poll_due;
  // Configuration descriptor walker (streaming: the descriptor is never stored).
  uint8_t w_idx, w_len, w_type, w_cur_iface, w_hid, w_ep_addr, w_ep_attr, w_ep_mps;
  uint16_t w_rep_len;
  uint8_t rep_fill;     // bytes in joystick::report_buffer(), or kSkip

  bool due(uint16_t t) const { return int16_t(now - t) >= 0; }
  void wait(uint16_t ticks) { deadline = now + ticks; }

  void set_state(uint8_t s) { state = s; }

  // ---- bus ----

  // Samples D+/D- (usb-facts.md §2 J/K table). Returns 0 = SE0, 1 = full, 2 = low speed,
  // 3 = SE1. J/K are judged against the current MODE.LOWSPEED.
  uint8_t sample_bus() {
    m::write(m::kHctl, m::kSampleBus);
    uint8_t jk = m::read(m::kHrsl) & (m::kJStatus | m::kKStatus);
    if (jk == 0) return 0;
    if (jk == (m::kJStatus | m::kKStatus)) return 3;
    bool j = jk == m::kJStatus;
    bool ls_mode = mode & m::kLowSpeed;
    return (j != ls_mode) ? 1 : 2;  // J in FS mode or K in LS mode = full speed
  }

  // sample_bus(), and MODE.LOWSPEED set for the device it finds (SE0 and SE1 leave it).
  uint8_t probe() {
    uint8_t s = sample_bus();
    if (s == 1 || s == 2) {
      mode = uint8_t((mode & ~m::kLowSpeed) | (s == 2 ? m::kLowSpeed : 0));
      m::write(m::kMode, mode);
    }
    return s;
  }

  void go_detached() {
    mode = m::kDpPullDn | m::kDmPullDn | m::kHost;  // no SOF while SE0 (Linux does so)
    m::write(m::kMode, mode);
    m::write(m::kHirq, m::kConDetIrq | m::kFrameIrq);
    phase = kIdle;
    faults = 0;  // errors of a device that is gone are moot
    wait(0);
    set_state(kDetached);
  }

  void start_bus_reset() {
    mode &= ~m::kSofKaEnab;
    m::write(m::kMode, mode);
    m::write(m::kHirq, m::kBusEventIrq);
    m::write(m::kHctl, m::kBusRst);
    phase = kIdle;
    step = kGetDev8;
    wait(195);  // BUSEVENTIRQ is due after 50 ms
    set_state(kBusReset);
  }

  void fail(uint8_t next_state) {
    faults |= dwt::link::kFaultUsb;
    phase = kIdle;
    wait(977);  // 1 s before the retry
    set_state(next_state);
  }

  // ---- transactions ----

  // Remembers the token: a NAK or an error relaunches the same transaction (it used to
  // assign the parameter to itself, so a relaunch in a status stage sent an IN).
  void launch(uint8_t t) {
    tok = t;
    m::write(m::kHxfr, t);
  }

  // SETUP packets are rebuilt from the step on every (re)try: 8 bytes of RAM saved.
  void send_setup() {
    uint8_t s[8];
    memcpy_P(s, kSetups[step], 8);
    if (step == kSetConfig) s[2] = cfg_value;
    if (step >= kSetIdle) s[4] = iface;
    uint16_t len = step == kGetCfg ? total : step == kGetReport ? rep_len : s[6];
    if (step == kGetCfg || step == kGetReport) {
      s[6] = uint8_t(len);
      s[7] = uint8_t(len >> 8);
    }
    left = len;
    pos = 0;
    m::write_fifo(m::kSudFifo, s, 8);
    launch(m::kTokSetup);
  }

  void start_control() {
    tries = 0;
    t0 = now;
    phase = kSetup;
    w_idx = 0;
    set_state(kEnumerating | step);
    if (step == kGetCfg9) total = cfg_value = 0;  // not the previous device's values
    if (step == kGetReport) joystick::descriptor_begin(rep_len);
    send_setup();
  }

  // Configuration descriptor, one byte at a time (usb-facts.md §4.2). Takes the first
  // HID interface that has an interrupt-IN endpoint.
  void walk(uint8_t b) {
    uint8_t i = w_idx;
    if (i == 0) w_len = b < 2 ? 2 : b;  // a bogus bLength must not stall the walk
    else if (i == 1) w_type = b;
    else if (w_type == 2 && i == 5) cfg_value = b;
    else if (w_type == 4) {
      if (i == 2) w_cur_iface = b;
      if (i == 5) w_hid = (b == 3);
      w_rep_len = 0;
    } else if (w_type == 0x21 && w_hid) {
      if (i == 7) w_rep_len = b;
      if (i == 8) w_rep_len |= uint16_t(b) << 8;
    } else if (w_type == 5 && w_hid && ep == 0) {
      if (i == 2) w_ep_addr = b;
      if (i == 3) w_ep_attr = b;
      if (i == 4) w_ep_mps = b;
      if (i == 6 && (w_ep_addr & 0x80) && (w_ep_attr & 3) == 3) {
        ep = w_ep_addr & 0x0F;
        ep_mps = w_ep_mps ? w_ep_mps : 8;
        // At most 97 ticks (100 ms): a host may poll more often than bInterval, and
        // JoystickDriver declares the link lost after 200 ms without a report.
        interval = b == 0 ? 1 : b > 97 ? 97 : b;
        iface = w_cur_iface;
        rep_len = w_rep_len;
      }
    }
    if (++i >= w_len) i = 0;
    w_idx = i;
  }

  void sink(uint8_t b) {
    uint16_t p = pos++;
    switch (step) {
      case kGetDev8: if (p == 7) maxpkt0 = b; break;
      case kGetCfg9:
        if (p == 2) total = b;
        if (p == 3) total |= uint16_t(b) << 8;
        break;
      case kGetCfg: walk(b); break;
      case kGetReport: joystick::descriptor_byte(b); break;
      case kPoll:
        if (rep_fill < joystick::kMaxReport) joystick::report_buffer()[rep_fill++] = b;
        break;
      default: break;
    }
  }

  // A control transfer finished; result is success or STALL.
  void control_done(uint8_t result) {
    phase = kIdle;
    if (result == m::kHrStall && step != kSetIdle) return fail(kError);
    switch (step) {
      case kGetDev8:
        if (maxpkt0 != 8 && maxpkt0 != 16 && maxpkt0 != 32 && maxpkt0 != 64)
          maxpkt0 = 8;
        break;
      case kSetAddr:
        m::write(m::kPerAddr, kAddr);
        wait(20);  // SET_ADDRESS recovery (2 ms by the spec)
        break;
      case kGetCfg9:
        if (pos < 4 || total < 9) return fail(kError);  // no wTotalLength (bytes 2-3)
        ep = 0;
        w_hid = 0;
        break;
      case kGetCfg:
        if (ep == 0 || rep_len == 0) return fail(kNotHid);
        break;
      case kSetConfig: toggle = 0; break;  // SET_CONFIGURATION resets the toggle to DATA0
      case kGetReport:
        if (!joystick::descriptor_end()) {
          faults |= dwt::link::kFaultHidLayout;
          set_state(kHidRefused);
          return;
        }
        faults = 0;
        errors = 0;
        rep_fill = 0;
        poll_due = now;
        set_state(kRunning);
        break;
      default: break;
    }
    step = Step(step + 1);
    if (step != kSetAddr + 1) wait(0);  // only SET_ADDRESS waits
  }

  void next_in_or_status() {
    if (left == 0 || last_n < maxpkt0) {
      phase = kStatus;
      launch(m::kTokHsOut);
    } else {
      launch(m::kTokIn);
    }
  }

  // Interrupt-IN poll finished.
  void poll_done(uint8_t result, uint8_t hrsl) {
    toggle = (hrsl & m::kRcvTogRd) ? 1 : 0;  // what the SIE expects next
    phase = kIdle;
    if (result == m::kHrSuccess) {
      errors = 0;
      fifo_left = last_n = m::read(m::kRcvBc) & 0x7F;
      phase = kDrain;
      return;
    }
    // NAK (nothing new: still there) and TOGERR (a repeat of a packet we already have)
    // are answers, not failures: `errors` counts consecutive failures only.
    if (result == m::kHrNak || result == m::kHrTogErr) {
      errors = 0;
      if (result == m::kHrNak) joystick::alive(now_us);
      return;
    }
    if (++errors >= kRetries) {
      // Unplugged mid-transfer shows as timeouts/J errors: the bus sample decides.
      if (probe() == 0) return go_detached();
      faults |= dwt::link::kFaultUsb;
      start_bus_reset();
    }
  }

  void report_drained() {
    const uint8_t id = joystick::report_id();
    const bool short_packet = last_n < ep_mps;  // ends a transfer
    if (rep_fill == kSkip || (id && rep_fill && joystick::report_buffer()[0] != id)) {
      // Another report than the joystick's: its length is not known here, so only a
      // short packet ends it. Until then none of its packets may pass for a report
      // (one of them could start with the joystick's ID byte).
      if (short_packet) {
        rep_fill = 0;
        joystick::alive(now_us);  // the device talks: like a NAK
      } else {
        rep_fill = kSkip;
        poll_due = now;
      }
      return;
    }
    uint8_t size = joystick::report_size();
    if (short_packet || rep_fill >= size || rep_fill >= joystick::kMaxReport) {
      joystick::report(joystick::report_buffer(), rep_fill, now_us);
      rep_fill = 0;
    } else {
      poll_due = now;  // the rest of a report larger than wMaxPacketSize
    }
  }

  // One FIFO chunk: read, feed the sink, and free the buffer when it is empty.
  void drain() {
    uint8_t buf[kChunk];
    // The HID parser takes ~30 us a byte: half a chunk keeps the call under ~150 us.
    uint8_t max = step == kGetReport ? kChunk / 2 : kChunk;
    uint8_t n = fifo_left < max ? fifo_left : max;
    if (n) m::read_fifo(m::kRcvFifo, buf, n);
    fifo_left -= n;
    for (uint8_t i = 0; i < n; ++i) {
      if (step == kPoll || left) {
        sink(buf[i]);
        if (step != kPoll) --left;
      }
    }
    if (fifo_left) return;
    m::write(m::kHirq, m::kRcvDavIrq);  // after reading: frees the buffer (§3.5 order)
    if (step == kPoll) {
      phase = kIdle;
      report_drained();
    } else {
      phase = kData;
      next_in_or_status();
    }
  }

  // A transaction finished with HRSLT result (HXFRDNIRQ seen).
  void transaction_done() {
    m::write(m::kHirq, m::kHxfrDnIrq);
    uint8_t hrsl = m::read(m::kHrsl);
    uint8_t r = hrsl & m::kResultMask;
    if (step == kPoll) return poll_done(r, hrsl);
    if (r == m::kHrNak) {
      if (due(t0 + kNakLimit)) return fail(kError);
      return launch(tok);  // FIFO and PERADDR are unchanged: just relaunch
    }
    if (r == m::kHrStall) return control_done(r);
    if (r != m::kHrSuccess) {
      // TOGERR (data discarded by the SIE), timeouts, CRC/PID errors: bounded retries.
      if (++tries >= kRetries) return fail(kError);
      if (phase == kSetup) return send_setup();
      return launch(tok);
    }
    tries = 0;
    switch (phase) {
      case kSetup:
        if (left) {
          m::write(m::kHctl, m::kRcvTog1);  // first data packet of a control read is DATA1
          phase = kData;
          launch(m::kTokIn);
        } else {
          phase = kStatus;
          launch(m::kTokHsIn);
        }
        break;
      case kData:
        fifo_left = last_n = m::read(m::kRcvBc) & 0x7F;
        phase = kDrain;
        break;
      case kStatus: control_done(r); break;
      default: break;
    }
  }

  void start_poll() {
    m::write(m::kHctl, toggle ? m::kRcvTog1 : m::kRcvTog0);
    phase = kSetup;  // "in flight"; poll_done() does not look at the phase
    launch(ep);
    // bInterval ms as ticks: polls come 2.4 % late, well inside what HID allows.
    uint16_t next = poll_due + interval;
    poll_due = due(next) ? now + interval : next;
  }

  void chip_reset() {
    m::reset_pin(false);
    m::write(m::kPinCtl, m::kFdupSpi | m::kIntLevel);  // writes work in half-duplex too
    uint8_t rev = m::read(m::kRevision);
    if (rev != 0x12 && rev != 0x13) return fail(kNoChip);
    m::write(m::kUsbCtl, m::kChipRes);
    m::write(m::kUsbCtl, 0);
    // Sources disagree whether CHIPRES clears PINCTL (usb-facts.md §3.1): write it again.
    m::write(m::kPinCtl, m::kFdupSpi | m::kIntLevel);
    wait(10);  // OSCOKIRQ is due ~3 ms after CHIPRES clears
    set_state(kChipInit);
  }

  void chip_ready() {
    m::write(m::kUsbIrq, m::kOscOkIrq);
    // INT follows attach/detach for a future interrupt-driven caller; this driver polls
    // HIRQ instead (it comes free as the status byte of every SPI command).
    m::write(m::kHien, m::kConDetIrq);
    m::write(m::kCpuCtl, m::kIe);
    faults &= ~dwt::link::kFaultUsb;
    go_detached();
  }

  // Attached states: a connect/disconnect interrupt or an SE0 on the bus means unplugged.
  bool check_detach() {
    if (!(m::hirq & m::kConDetIrq)) return false;
    if (state == kBusReset) return false;  // the reset itself raises CONDETIRQ
    m::write(m::kHirq, m::kConDetIrq);
    if (sample_bus() != 0) return false;
    go_detached();
    return true;
  }

  void step_once() {
    switch (state) {
      case kNoChip:
        if (due(deadline)) chip_reset();
        return;
      case kChipInit:
        if (m::read(m::kUsbIrq) & m::kOscOkIrq) return chip_ready();
        if (due(deadline)) fail(kNoChip);
        return;
      case kDetached: {
        m::read(m::kHirq);
        // Sample on CONDETIRQ and every 20 ms: CONDETIRQ is sometimes missed (tmk).
        if (!(m::hirq & m::kConDetIrq) && !due(deadline)) return;
        m::write(m::kHirq, m::kConDetIrq);
        wait(20);
        uint8_t s = probe();
        if (s == 1 || s == 2) {
          wait(195);  // USB_SETTLE_DELAY
          set_state(kSettle);
        }
        return;
      }
      default: break;
    }
    m::read(m::kHirq);
    uint8_t irq = m::hirq;
    if (phase == kIdle && check_detach()) return;
    switch (state) {
      case kBusReset:
        if (phase == kIdle && (irq & m::kBusEventIrq)) {
          m::write(m::kHirq, m::kBusEventIrq | m::kConDetIrq);
          mode |= m::kSofKaEnab;  // SOF (FS) or keep-alive (LS) from now on
          m::write(m::kMode, mode);
          m::write(m::kPerAddr, 0);
          maxpkt0 = 8;
          phase = kStatus;  // marks "recovery wait" within kBusReset
          wait(20);
        } else if (phase == kStatus && due(deadline)) {
          // check_detach() skips this state (the reset raises CONDETIRQ itself): a
          // device pulled out during the reset shows here as SE0.
          if (sample_bus() == 0) return go_detached();
          phase = kIdle;
          step = kGetDev8;
          start_control();
        } else if (phase == kIdle && due(deadline)) {
          fail(kError);
        }
        return;
      case kSettle:
      case kError:
        // Pulled out while we waited (its CONDETIRQ may already be cleared)?
        if (!due(deadline)) return;
        if (probe() == 0) return go_detached();
        start_bus_reset();
        return;
      case kNotHid:
      case kHidRefused:
        return;
      default: break;
    }
    // Enumerating or running.
    if (phase == kDrain) return drain();
    if (phase != kIdle) {
      if (irq & m::kHxfrDnIrq) transaction_done();
      else if (due(t0 + 4883)) fail(kError);  // 5 s: USB_XFER_TIMEOUT
      return;
    }
    if (step == kPoll) {
      if (due(poll_due)) {
        t0 = now;
        start_poll();
      }
      return;
    }
    if (due(deadline)) start_control();
  }

};
Host h;

}  // namespace

void init() {
  m::init_pins();  // RES# asserted; released by the first task() call: a clean pulse
  // deadline 0: the first task() (within 33 s of boot, the tick compare's range) starts.
  h.state = kNoChip;
  h.deadline = 0;
}

void task(uint32_t now_us) {
  GPIOR0 |= pins::kMarkerUsb;
  // An opaque pointer keeps GCC from specializing the members for &h: with `this` in a
  // register each field access is a 2-byte LDD/STD instead of a 4-byte LDS/STS.
  Host* p = &h;
  asm("" : "+r"(p));
  p->now_us = now_us;
  p->now = uint16_t(now_us >> 10);
  p->step_once();
  bool attached = h.state == kRunning;
  joystick::update(h.state, h.faults, attached, now_us);
  GPIOR0 &= ~pins::kMarkerUsb;
}

bool busy() { return h.phase != kIdle; }

}  // namespace usb
