#include "faults.h"

#include <algorithm>
#include <random>

extern "C" {
#include <sim_core.h>
}

#include "dwt/link.h"
#include "avr_regs.h"  // last: it defines short register macros

namespace sim {

template <class Command>
static std::vector<uint8_t> frame_of(const Command& c) {
  uint8_t out[64];
  static_assert(sizeof c + 4 <= sizeof out, "COBS and CRC fit");
  const size_t n = dwt::link::encode_frame(reinterpret_cast<const uint8_t*>(&c), sizeof c, out);
  return std::vector<uint8_t>(out, out + n);
}

std::vector<uint8_t> manual_frame(float v5) {
  dwt::link::ManualCommand c{};
  c.type = dwt::link::kManual;
  c.mode = 0;
  c.rho = 10.0f;
  c.v5 = v5;
  c.w5 = 0.0f;
  return frame_of(c);
}

std::vector<uint8_t> stop_frame() {
  dwt::link::StopCommand c{};
  c.type = dwt::link::kStop;
  return frame_of(c);
}

std::vector<uint8_t> truncated_manual_frame(size_t keep) {
  // v5 0.5 m/s would drive the robot if the frame were accepted: it must not be.
  std::vector<uint8_t> f = manual_frame(0.5f);
  // It ends with the 0x00 delimiter; keep at most all but the last two data bytes.
  if (keep > f.size() - 3) keep = f.size() - 3;
  f.resize(keep);
  return f;
}

void Faults::start() {
  events_.reserve(6);  // Event addresses are timer params: no reallocation after this
  if (o_.glitch_at >= 0 && o_.glitch_count > 0 && enc1_)
    events_.push_back({this, kGlitch, b_.cycles_of(o_.glitch_at), false});
  if (o_.garbage_at >= 0 && o_.garbage_bytes > 0 && link_)
    events_.push_back({this, kGarbage, b_.cycles_of(o_.garbage_at), false});
  if (o_.truncated_at >= 0 && link_)
    events_.push_back({this, kTruncated, b_.cycles_of(o_.truncated_at), false});
  if (o_.tx_cut_at >= 0 && link_)
    events_.push_back({this, kTxCut, b_.cycles_of(o_.tx_cut_at), false});
  if (o_.hang_at >= 0) events_.push_back({this, kHang, b_.cycles_of(o_.hang_at), false});
  if (o_.hang_in_step_at >= 0)
    events_.push_back({this, kHangInStep, b_.cycles_of(o_.hang_in_step_at), false});
  for (Event& e : events_) arm(e);
  b_.rearm.push_back([this] {
    for (Event& e : events_) arm(e);
    resume_cycle_ = 0;  // the reset ended the hang
  });
}

void Faults::arm(Event& e) {
  if (!e.fired) b_.at(e.cycle, on_event, &e);
}

avr_cycle_count_t Faults::on_event(avr_t*, avr_cycle_count_t, void* param) {
  Event& e = *static_cast<Event*>(param);
  e.self->fire(e);
  return 0;
}

void Faults::fire(Event& e) {
  e.fired = true;
  const uint64_t now = b_.cycle();
  const double t = b_.seconds();
  switch (e.kind) {
    case kGlitch: {
      const uint64_t spacing = std::max<uint64_t>(Ls7184::kPulseCycles + Ls7184::kMinGapCycles,
                                                  b_.cycles_of(o_.glitch_spacing_us * 1e-6));
      for (int i = 0; i < o_.glitch_count; i++)
        enc1_->pulse_at(now + 1 + uint64_t(i) * spacing, true, /*glitch=*/true);
      note("encoder_glitch", t, o_.glitch_count);
      break;
    }
    case kGarbage: {
      std::mt19937 rng(o_.seed);
      std::vector<uint8_t> bytes(size_t(o_.garbage_bytes));
      for (auto& v : bytes) v = uint8_t(rng() & 0xFF);
      link_->inject(bytes);
      note("serial_garbage", t, o_.garbage_bytes);
      break;
    }
    case kHang:
    case kHangInStep:
      hang_pending = true;
      in_step_ = e.kind == kHangInStep;
      break;
    case kTxCut:
      link_->cut_to_host();
      note("serial_tx_cut", t, 0);
      break;
    case kTruncated: {
      std::vector<uint8_t> bytes = truncated_manual_frame(8);
      bytes.push_back(0x00);
      link_->inject(bytes);
      note("serial_truncated", t, int64_t(bytes.size()));
      break;
    }
  }
}

void Faults::apply_hang() {
  avr_t* avr = b_.avr;
  if (in_step_ && !((avr->data[reg::kGpior0] & pins::kMarkerStep) && avr->sreg[S_I])) return;
  hang_pending = false;
  // `rjmp .-2` (0xCFFF) in the last flash word (the bootloader's place, unused here): a
  // tight loop; with the I flag clear (a plain hang) no ISR and no wdr() runs again.
  const uint32_t at = (avr->flashend - 1) & ~1u;
  avr->flash[at] = 0xFF;
  avr->flash[at + 1] = 0xCF;
  if (in_step_ && o_.hang_in_step_for > 0) {
    resume_pc_ = avr->pc;
    loop_pc_ = at;
    resume_cycle_ = b_.cycle() + b_.cycles_of(o_.hang_in_step_for);
  }
  avr->pc = at;
  if (!in_step_) avr->sreg[S_I] = 0;
  note(in_step_ ? "hang_in_step" : "hang", b_.seconds(), 0);
}

// Only from the loop itself, not from an ISR that interrupted it: the ISR returns there.
// The loop changes no register and no flag, so the step goes on as if never stopped.
void Faults::resume_if_due() {
  avr_t* avr = b_.avr;
  if (b_.cycle() < resume_cycle_ || avr->pc != loop_pc_) return;
  avr->pc = resume_pc_;
  resume_cycle_ = 0;
  note("hang_in_step_end", b_.seconds(), 0);
}

}  // namespace sim
