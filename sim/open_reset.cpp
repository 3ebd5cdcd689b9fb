#include "open_reset.h"

#include <cstdio>

#include "avr_regs.h"

namespace sim {

bool OpenReset::start() {
  if (link_.hosts() < 0) {
    std::fprintf(stderr, "dwt-robot-sim: --reset-on-open: the pty's opens cannot be watched "
                         "(inotify)\n");
    return false;
  }
  link_.reset_on_open([this] { pending = true; });
  return true;
}

void OpenReset::reset() {
  pending = false;
  resets_++;
  avr_reset(b_.avr);  // through the probes' hook: the main loop re-arms the models
  b_.avr->data[reg::kMcusr] = 0;  // what Optiboot leaves the firmware
}

void OpenReset::idle(uint64_t until) {
  avr_t* avr = b_.avr;
  avr_cycle_count_t next = b_.rel(until);
  const avr_cycle_timer_slot_p t = avr->cycle_timers.timer;
  if (t && t->when < next) next = t->when;
  if (next > avr->cycle) avr->cycle = next;
  avr_cycle_timer_process(avr);
}

}  // namespace sim
