// --reset-on-open [S]: the Uno's auto-reset. A host that opens the Uno's USB serial port
// sets DTR; the ATmega16U2 drives DTR into the ATmega328P's RESET through a 100 nF
// capacitor, and Optiboot, silent, runs before the firmware starts. Without this option
// the simulator, unlike the Uno, keeps running (the HIL tests' default).
//
// The serial link reports an open of the pty by a host when none had it open (the edge a
// real DTR makes; a second program opening it meanwhile leaves DTR as it is), and drops
// what it had kept for a host that was not there (serial_link.h). The main loop then
// resets the core (avr_reset: registers and RAM cleared, every pin an input, so the
// DRV8801s' pull-downs hold ENABLE and nSLEEP low; the EEPROM kept) and holds it for S
// seconds: no instruction runs, every model's cycle timers do (the plant coasts on, the
// encoders count, the bridge polls, --realtime paces). Then the firmware runs from the
// reset vector, as after Optiboot: MCUSR reads 0 (Optiboot clears it before it starts the
// firmware). Another open during the hold resets again, from then.
#pragma once
#include <stdint.h>

#include "board.h"
#include "serial_link.h"

namespace sim {

// Optiboot on the Uno, from the open to the firmware's first instruction: the reset's
// start-up delay (low fuse 0xFF: 16K CK + 65 ms), the bootloader's three LED flashes
// (`make atmega328`: LED_START_FLASHES=3, 6 x 1/16 s), its watchdog's 1 s wait
// (WATCHDOG_1S) for an upload that does not come, and the 65 ms of that watchdog reset,
// after which it jumps to the firmware: 0.065 + 0.375 + 1 + 0.065 s, rounded.
constexpr double kOptibootSeconds = 1.5;

class OpenReset {
 public:
  OpenReset(Board& b, SerialLink& link, double hold_s) : b_(b), link_(link), hold_s_(hold_s) {}
  // Hooks the link's opens; false (it said why) if the link cannot see them.
  bool start();

  // Set by the link's open; the main loop applies it between instructions (a cycle timer
  // cannot reset the core: avr_reset clears the timers it is called from).
  bool pending = false;
  void reset();
  uint64_t hold_cycles() const { return b_.cycles_of(hold_s_); }
  // One step of the held core: the clock jumps to the next cycle timer (at most to
  // `until`, our clock) and the timers due then run.
  void idle(uint64_t until);

  uint32_t resets() const { return resets_; }

 private:
  Board& b_;
  SerialLink& link_;
  double hold_s_;
  uint32_t resets_ = 0;
};

}  // namespace sim
