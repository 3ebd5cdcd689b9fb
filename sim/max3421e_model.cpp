// MAX3421E model: register file, FIFOs, SIE transactions against a HidDevice, interrupt
// logic (usb-facts.md §2-3). Where the facts leave a choice, the comment says which.
#include "max3421e_model.h"

#include <cstdio>
#include <sstream>

namespace sim {

namespace {
enum : uint8_t {
  RCVFIFO = 1, SNDFIFO = 2, SUDFIFO = 4, RCVBC = 6, SNDBC = 7, USBIRQ = 13, USBIEN = 14,
  USBCTL = 15, CPUCTL = 16, PINCTL = 17, REVISION = 18, HIRQ = 25, HIEN = 26, MODE = 27,
  PERADDR = 28, HCTL = 29, HXFR = 30, HRSL = 31
};
const uint8_t kSndBav = 0x08, kRcvDav = 0x04, kHxfrDn = 0x80, kFrameIrq = 0x40,
              kConDet = 0x20, kBusEvent = 0x01;
const uint8_t hrSUCCESS = 0, hrBADREQ = 2, hrNAK = 4, hrSTALL = 5, hrTOGERR = 6, hrJERR = 0xD,
              hrTIMEOUT = 0xE;
bool is_fifo(uint8_t r) { return r == RCVFIFO || r == SNDFIFO || r == SUDFIFO; }
}  // namespace

Max3421eModel::Max3421eModel(HidDevice* dev, const Hooks& hooks, double cps, bool clr)
    : dev_(dev), hooks_(hooks), cps_(cps), chipres_clears_pinctl_(clr) {
  power_on_reset();
}

// Power-on or RES# released: every register at its reset value, oscillator starting.
void Max3421eModel::power_on_reset() {
  chip_reset(false);
  chipres_ = false;
  r_[USBCTL] = 0;
  osc_running_ = false;
  hooks_.schedule(kOscOk, us(3000));
}

// CHIPRES and RES#: the SIE, FIFOs and registers reset. Modelling choice (§3.1 conflict):
// CHIPRES keeps PINCTL (felis v1 "SPI configuration is not affected"; felis v2, Linux and
// TinyUSB rely on it) unless chipres_clears_pinctl (Zephyr 2026) is set.
void Max3421eModel::chip_reset(bool keep_pinctl) {
  uint8_t pinctl = r_[PINCTL];
  for (int e = 0; e < kEvents; ++e) hooks_.cancel(Event(e));
  for (uint8_t& r : r_) r = 0;
  if (keep_pinctl) r_[PINCTL] = pinctl;
  r_[REVISION] = 0x13;
  r_[HIRQ] = kSndBav;  // choice: SNDBAV resets to 1 ("buffer available", as on the MAX3420E)
  rcv_count_ = rcv_pos_ = snd_pos_ = sud_pos_ = 0;
  busy_ = bus_reset_ = resume_ = sample_rd_ = false;
  rcv_tog_ = snd_tog_ = 0;
  jk_ = 0;
  frame_on_ = false;
  update_int();
}

void Max3421eModel::reset_pin(bool high) {
  if (!high == in_reset_) return;
  in_reset_ = !high;
  if (in_reset_) {
    chip_reset(false);
    osc_running_ = false;
    for (int e = 0; e < kEvents; ++e) hooks_.cancel(Event(e));
  } else {
    power_on_reset();
  }
  update_int();
}

void Max3421eModel::ss(bool high) {
  if (!high && !selected_) {
    selected_ = true;
    byte_idx_ = 0;
  } else if (high) {
    selected_ = false;  // a partial byte is lost; whole bytes were handled already
  }
}

uint8_t Max3421eModel::spi(uint8_t mosi) {
  if (!selected_ || in_reset_) return 0;
  uint8_t miso = 0;
  if (byte_idx_ == 0) {
    cmd_reg_ = mosi >> 3;
    cmd_write_ = mosi & 0x02;
    ++st_.spi_cmds;
    miso = r_[HIRQ];  // full-duplex status byte = HIRQ in host mode (§1.3)
  } else if (byte_idx_ > 1 && !is_fifo(cmd_reg_)) {
    // Choice (§3.8): no auto-increment; a burst on a non-FIFO register is counted and
    // ignored, so a driver that relies on either behaviour shows up in the summary.
    ++st_.burst_violations;
  } else if (cmd_write_) {
    write_reg(cmd_reg_, mosi);
  } else {
    miso = read_reg(cmd_reg_);
  }
  ++byte_idx_;
  return fdup() ? miso : 0;  // half-duplex: MISO is not driven
}

uint8_t Max3421eModel::read_reg(uint8_t r) {
  switch (r) {
    case RCVFIFO: {
      if (rcv_count_ == 0 || rcv_pos_ >= rcv_n_[0]) return 0;
      return rcv_[0][rcv_pos_++];
    }
    case SUDFIFO: return sud_[sud_pos_++ & 7];
    case RCVBC: return rcv_count_ ? rcv_n_[0] : 0;
    case HCTL: return uint8_t((bus_reset_ ? 0x01 : 0) | (sample_rd_ ? 0x04 : 0) | (resume_ ? 0x08 : 0));
    case HRSL:
      return uint8_t(jk_ | (snd_tog_ << 5) | (rcv_tog_ << 4) | (r_[HRSL] & 0x0F));
    default: return r_[r];
  }
}

void Max3421eModel::write_reg(uint8_t r, uint8_t v) {
  switch (r) {
    case SNDFIFO: snd_[snd_pos_++ & 63] = v; break;
    case SUDFIFO: sud_[sud_pos_++ & 7] = v; break;
    case SNDBC: r_[SNDBC] = v & 0x7F; snd_pos_ = 0; break;
    case USBIRQ: r_[USBIRQ] &= uint8_t(~v); break;  // write 1 to clear
    case HIRQ: {
      uint8_t clr = uint8_t(v & ~kSndBav);  // SNDBAV is never cleared by the CPU
      if ((clr & kRcvDav) && rcv_count_) {
        // Frees the buffer; if the second one is full RCVDAVIRQ comes back at once (PG15).
        rcv_n_[0] = rcv_n_[1];
        for (int i = 0; i < 64; ++i) rcv_[0][i] = rcv_[1][i];
        --rcv_count_;
        rcv_pos_ = 0;
      }
      r_[HIRQ] &= uint8_t(~clr);
      if (rcv_count_) r_[HIRQ] |= kRcvDav;
      break;
    }
    case USBCTL: {
      bool res = v & 0x20;
      r_[USBCTL] = v;
      if (res && !chipres_) {
        ++st_.chip_resets;
        chip_reset(!chipres_clears_pinctl_);
        r_[USBCTL] = v;
        osc_running_ = false;
      } else if (!res && chipres_) {
        hooks_.schedule(kOscOk, us(3000));  // OSCOKIRQ ~3 ms after CHIPRES clears
      }
      chipres_ = res;
      break;
    }
    case HCTL:
      sample_rd_ = v & 0x04;
      if (v & 0x01 && osc_ok() && !bus_reset_) {
        bus_reset_ = true;
        ++st_.bus_resets;
        jk_ = 0;
        hooks_.schedule(kBusResetDone, us(50000));  // 50 ms SE0
      }
      if (v & 0x02) frame_ = 0;
      if (v & 0x04) sample_bus();
      if (v & 0x08 && osc_ok() && !resume_) {
        resume_ = true;
        hooks_.schedule(kResumeDone, us(20000));
      }
      if (v & 0x10) rcv_tog_ = 0;
      if (v & 0x20) rcv_tog_ = 1;
      if (v & 0x40) snd_tog_ = 0;
      if (v & 0x80) snd_tog_ = 1;
      break;
    case HXFR: r_[HXFR] = v; launch(v); break;
    case PERADDR: r_[PERADDR] = v & 0x7F; break;
    case REVISION: break;  // read-only
    default: r_[r] = v; break;
  }
  if (r == MODE) update_frame_timer();
  update_int();
}

// J/K as the host sees them with the current MODE.LOWSPEED (§2 table): an idle FS device
// pulls D+ up (J at full speed), an LS device D- (J at low speed).
void Max3421eModel::sample_bus() {
  if (!attached_ || bus_reset_) jk_ = 0;
  else jk_ = (dev_low_speed_ == bool(r_[MODE] & 0x02)) ? 0x80 : 0x40;
}

void Max3421eModel::launch(uint8_t hxfr) {
  if (!osc_ok()) return;
  if (busy_) {
    ++st_.hxfr_while_busy;
    return;
  }
  busy_ = true;
  xfer_tok_ = hxfr;
  r_[HRSL] = (r_[HRSL] & 0xF0) | 0x01;  // hrBUSY until done (PG10)
  bool ls = r_[MODE] & 0x02;
  // No source gives a number: about one packet time on the bus, visibly > 0.
  hooks_.schedule(kXferDone, us(ls ? 120 : 20));
}

void Max3421eModel::finish_xfer() {
  busy_ = false;
  ++st_.xfers;
  uint8_t tok = xfer_tok_, ep = tok & 0x0F, addr = r_[PERADDR];
  uint8_t res = hrTIMEOUT;
  bool ls_ok = bool(r_[MODE] & 0x02) == dev_low_speed_;
  bool host = r_[MODE] & 0x01;
  Answer a = Answer::None;
  uint8_t buf[64], n = 0, tog = 0;
  if (!host || (tok & 0x40)) {
    res = hrBADREQ;  // peripheral mode, or ISO (a joystick host never uses it)
  } else if (!attached_) {
    res = hrJERR;  // seen on a device pulled out mid-transfer (TinyUSB issue 3342)
  } else if (bus_reset_ || !ls_ok) {
    res = hrTIMEOUT;  // nothing the device can decode
  } else if (tok & 0x80) {  // HS-OUT (0xA0) / HS-IN (0x80): always DATA1 (PG15)
    ++st_.hs;
    if (tok & 0x20) a = dev_->out(addr, 0, 1, nullptr, 0);
    else a = dev_->in(addr, 0, now_s(), buf, &n, &tog);
    if (a == Answer::Data) res = (tog == 1 && n == 0) ? hrSUCCESS : hrTOGERR;
  } else if (tok & 0x10) {  // SETUP, 8 bytes from SUDFIFO, DATA0; toggles untouched
    ++st_.setups;
    a = dev_->setup(addr, sud_);
    sud_pos_ = 0;
  } else if (tok & 0x20) {  // OUT
    ++st_.outs;
    a = dev_->out(addr, ep, snd_tog_, snd_, r_[SNDBC]);
    if (a == Answer::Ack) snd_tog_ ^= 1;
  } else {  // IN
    ++st_.ins;
    if (rcv_count_ == 2) {
      ++st_.rcv_overruns;  // both buffers full: the SIE cannot take a packet
      res = hrNAK;
    } else {
      a = dev_->in(addr, ep, now_s(), buf, &n, &tog);
      if (a == Answer::Data) {
        if (tog != rcv_tog_) {
          res = hrTOGERR;  // ACKed but discarded, toggle unchanged
        } else {
          int b = rcv_count_++;
          for (int i = 0; i < n; ++i) rcv_[b][i] = buf[i];
          rcv_n_[b] = n;
          if (b == 0) rcv_pos_ = 0;
          r_[HIRQ] |= kRcvDav;
          rcv_tog_ ^= 1;
          if (ep != 0 && n > 0) {
            ++st_.int_packets;
            st_.int_report_bytes += n;
            if (dev_->ended_report()) ++st_.int_reports;
            if (st_.first_report_s < 0) st_.first_report_s = now_s();
            st_.last_report_s = now_s();
          }
        }
      }
    }
  }
  if (a == Answer::Ack || (a == Answer::Data && res == hrTIMEOUT)) res = hrSUCCESS;
  if (a == Answer::Nak) res = hrNAK;
  if (a == Answer::Stall) res = hrSTALL;
  ++st_.results[res & 15];
  if (dev_->stats().enumerations != st_.enumerations_seen) {
    st_.enumerations_seen = dev_->stats().enumerations;
    st_.last_enumerated_s = now_s();
    if (st_.enumerated_s < 0) st_.enumerated_s = now_s();
  }
  r_[HRSL] = (r_[HRSL] & 0xF0) | res;
  r_[HIRQ] |= kHxfrDn;
  update_int();
}

void Max3421eModel::event(Event e) {
  switch (e) {
    case kOscOk:
      if (in_reset_ || chipres_) return;
      osc_running_ = true;
      r_[USBIRQ] |= 0x01;
      update_frame_timer();
      break;
    case kBusResetDone:
      bus_reset_ = false;
      if (attached_) dev_->bus_reset();
      sample_bus();
      // Choice (§3.8): the end of a bus reset raises BUSEVENTIRQ and CONDETIRQ (TinyUSB).
      r_[HIRQ] |= kBusEvent | kConDet;
      break;
    case kResumeDone:
      resume_ = false;
      r_[HIRQ] |= kBusEvent;
      break;
    case kXferDone: finish_xfer(); return;
    case kFrame:
      frame_on_ = false;
      ++frame_;
      ++st_.frames;
      r_[HIRQ] |= kFrameIrq;
      update_frame_timer();
      break;
    default: break;
  }
  update_int();
}

// FRAMEIRQ every 1 ms, only while SOFKAENAB is set and a device is attached (the cost of
// a per-ms timer is paid only then).
void Max3421eModel::update_frame_timer() {
  bool want = osc_ok() && (r_[MODE] & 0x09) == 0x09 && attached_;
  if (want && !frame_on_) {
    frame_on_ = true;
    hooks_.schedule(kFrame, us(1000));
  } else if (!want && frame_on_) {
    frame_on_ = false;
    hooks_.cancel(kFrame);
  }
}

void Max3421eModel::plug(bool attached, bool low_speed) {
  if (attached == attached_) return;
  attached_ = attached;
  dev_low_speed_ = low_speed;
  dev_->power(attached);
  if (attached) ++st_.plugs;
  else ++st_.unplugs;
  if (osc_ok()) {
    r_[HIRQ] |= kConDet;
    sample_bus();
  }
  update_frame_timer();
  update_int();
}

// Level mode (PINCTL.INTLEVEL): INT low while CPUCTL.IE and any enabled request is
// pending (§3.8). Edge mode is approximated by the same condition with POSINT polarity.
void Max3421eModel::update_int() {
  bool pending = !in_reset_ && (r_[CPUCTL] & 0x01) &&
                 ((r_[HIRQ] & r_[HIEN]) || (r_[USBIRQ] & r_[USBIEN]));
  bool level = (r_[PINCTL] & 0x08) ? !pending : ((r_[PINCTL] & 0x04) ? pending : !pending);
  if (level != int_level_) {
    int_level_ = level;
    if (hooks_.int_pin) hooks_.int_pin(level);
  }
}

std::string Max3421eModel::summary_json() const {
  const HidStats& d = dev_->stats();
  std::ostringstream o;
  const char* names[16] = {"success", "busy", "badreq", "undef", "nak", "stall", "togerr",
                           "wrongpid", "badbc", "piderr", "pkterr", "crcerr", "kerr",
                           "jerr", "timeout", "babble"};
  o << "{\"attached\":" << (attached_ ? "true" : "false")
    << ",\"speed\":\"" << (dev_low_speed_ ? "low" : "full") << "\""
    << ",\"enumerated\":" << (attached_ && dev_->configuration() && d.report_desc_read ? "true" : "false")
    << ",\"enumerations\":" << d.enumerations
    << ",\"enumerated_s\":" << st_.enumerated_s
    << ",\"last_enumerated_s\":" << st_.last_enumerated_s
    << ",\"address\":" << int(dev_->address())
    << ",\"configuration\":" << int(dev_->configuration())
    << ",\"set_idle\":\"" << (!d.set_idle_seen ? "none" : d.idle_ms >= 0 ? "ok" : "stall") << "\""
    << ",\"idle_ms\":" << d.idle_ms
    << ",\"report_descriptor_read\":" << (d.report_desc_read ? "true" : "false")
    << ",\"layout_valid\":" << (dev_->layout().valid() ? "true" : "false")
    << ",\"reports_sent\":" << d.reports
    << ",\"reports_delivered\":" << st_.int_reports
    << ",\"report_packets_delivered\":" << st_.int_packets
    << ",\"report_bytes_delivered\":" << st_.int_report_bytes
    << ",\"first_report_s\":" << st_.first_report_s
    << ",\"last_report_s\":" << st_.last_report_s
    << ",\"int_polls\":" << d.int_polls << ",\"device_naks\":" << d.naks
    << ",\"device_stalls\":" << d.stalls << ",\"retransmits\":" << d.retransmits
    << ",\"control_transfers\":" << d.control_done << ",\"setups\":" << d.setups
    << ",\"plugs\":" << st_.plugs << ",\"unplugs\":" << st_.unplugs
    << ",\"bus_resets\":" << st_.bus_resets << ",\"chip_resets\":" << st_.chip_resets
    << ",\"frames\":" << st_.frames << ",\"transactions\":" << st_.xfers
    << ",\"spi_commands\":" << st_.spi_cmds
    << ",\"burst_violations\":" << st_.burst_violations
    << ",\"hxfr_while_busy\":" << st_.hxfr_while_busy
    << ",\"rcv_overruns\":" << st_.rcv_overruns << ",\"results\":{";
  bool first = true;
  for (int i = 0; i < 16; ++i) {
    if (!st_.results[i]) continue;
    o << (first ? "" : ",") << "\"" << names[i] << "\":" << st_.results[i];
    first = false;
  }
  o << "}}";
  return o.str();
}

}  // namespace sim

// ---------------------------------------------------------------------------------------
// simavr glue: attach_usb() / usb_summary_json() (sim/usb_device.h). A native test that
// includes this file for the model alone defines SIM_USB_MODEL_ONLY (no libsimavr).
#ifndef SIM_USB_MODEL_ONLY

#include <simavr/avr_ioport.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_io.h>

#include <memory>

#include "../firmware/pins.h"
#include "board.h"
#include "spi_bus.h"
#include "usb_device.h"

namespace sim {
namespace {

struct Glue;
struct Slot {
  Glue* g;
  int id;  // Max3421eModel::Event, or kPlug.. for the plug schedule
  bool armed;    // a cycle timer is registered for it
  uint64_t due;  // when (Board clock): re-registered after an AVR reset
};
enum { kPlug = Max3421eModel::kEvents, kUnplug, kReplug, kSlots };

struct Glue {
  Board* b = nullptr;
  avr_t* avr = nullptr;
  JoystickOptions opt;
  HidDevice dev;
  std::unique_ptr<Max3421eModel> chip;
  avr_irq_t* int_irq = nullptr;
  Slot slots[kSlots];
};
Glue* g_glue = nullptr;

avr_cycle_count_t on_timer(avr_t*, avr_cycle_count_t, void* param) {
  Slot* s = static_cast<Slot*>(param);
  Glue* g = s->g;
  s->armed = false;
  if (s->id < Max3421eModel::kEvents) g->chip->event(Max3421eModel::Event(s->id));
  else g->chip->plug(s->id != kUnplug, g->opt.low_speed);
  return 0;
}

void on_ss(avr_irq_t*, uint32_t v, void* param) {
  Glue* g = static_cast<Glue*>(param);
  if (g->chip) g->chip->ss(v);
}
void on_reset_pin(avr_irq_t*, uint32_t v, void* param) {
  Glue* g = static_cast<Glue*>(param);
  if (g->chip) g->chip->reset_pin(v);
}

void arm(Slot& s, uint64_t due) {
  s.g->b->cancel(on_timer, &s);
  s.armed = true;
  s.due = due;
  s.g->b->at(due, on_timer, &s);
}

}  // namespace

bool attach_usb(Board& b, const JoystickOptions& opt, SpiBus& bus) {
  avr_t* avr = b.avr;
  std::unique_ptr<Glue> g(new Glue);
  g->b = &b;
  g->avr = avr;
  g->opt = opt;
  std::string err;
  // No descriptor file: the shield is fitted but nothing is plugged into it.
  bool device = opt.chip_present && !opt.descriptor_file.empty();
  if (device && !g->dev.load(opt.descriptor_file, opt.script_file, &err)) {
    std::fprintf(stderr, "usb: %s\n", err.c_str());
    return false;
  }
  g->dev.set_faults(opt.nak_rate, opt.stall_set_idle);
  for (int i = 0; i < kSlots; ++i) g->slots[i] = Slot{g.get(), i, false, 0};

  Glue* gp = g.get();
  Max3421eModel::Hooks h;
  h.now = [gp] { return gp->b->cycle(); };  // monotonic across AVR resets
  h.schedule = [gp](Max3421eModel::Event e, uint64_t after) {
    arm(gp->slots[e], gp->b->cycle() + (after ? after : 1));
  };
  h.cancel = [gp](Max3421eModel::Event e) {
    gp->slots[e].armed = false;
    gp->b->cancel(on_timer, &gp->slots[e]);
  };
  h.int_pin = [gp](bool level) { avr_raise_irq(gp->int_irq, level); };
  double f = avr->frequency ? avr->frequency : 16000000.0;
  g->int_irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(pins::kUsbInt.port), pins::kUsbInt.bit);
  if (opt.chip_present) {
    g->chip.reset(new Max3421eModel(&g->dev, h, f, opt.chipres_clears_pinctl));
    avr_raise_irq(g->int_irq, 1);  // INT idles high (pulled up on the shield)
  }

  // On the bus while SS is low; no shield: nothing answers, MISO reads 0 (spi_bus.h).
  if (g->chip) {
    Max3421eModel* chip = g->chip.get();
    bus.add({[chip] { return chip->selected(); },
             [chip](uint8_t mosi, uint8_t) { return chip->spi(mosi); }});
  }
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(pins::kUsbSs.port),
                                        pins::kUsbSs.bit), on_ss, gp);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(pins::kUsbReset.port),
                                        pins::kUsbReset.bit), on_reset_pin, gp);

  // The plug schedule (times from now: attach_usb runs before the first instruction).
  if (!device) g->opt.plug_s = g->opt.unplug_s = g->opt.replug_s = -1;
  const double at_s[3] = {g->opt.plug_s, g->opt.unplug_s, g->opt.replug_s};
  for (int k = 0; k < 3; ++k)
    if (at_s[k] >= 0) arm(gp->slots[kPlug + k], b.cycle() + b.cycles_of(at_s[k]) + 1);
  // simavr's avr_reset() drops every cycle timer; the chip and the device live on.
  b.rearm.push_back([gp] {
    for (Slot& s : gp->slots)
      if (s.armed) gp->b->at(s.due, on_timer, &s);
  });
  delete g_glue;
  g_glue = g.release();
  return true;
}

std::string usb_summary_json() {
  if (!g_glue || !g_glue->chip) return "{\"chip_present\":false}";
  std::string s = g_glue->chip->summary_json();
  return "{\"chip_present\":true," + s.substr(1);
}

}  // namespace sim

#endif  // SIM_USB_MODEL_ONLY
