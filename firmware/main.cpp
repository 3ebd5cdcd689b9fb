// The firmware of the DWT robot (report §4): the Arduino core's main() calls setup() and
// loop(). Everything time-critical runs in interrupts (encoders, the control step from
// Timer1, UART); loop() decodes host commands, runs the USB host, feeds the watchdog and
// sleeps until the next interrupt.
// Not used, on purpose: millis()/delay() (Timer0 is the PWM), Serial (own UART driver),
// analogWrite/attachInterrupt (they would take the timers and add code and RAM).
#include <Arduino.h>
#include <avr/sleep.h>
#include <dwt/link.h>

#include "commands.h"
#include "control_task.h"
#include "encoders.h"
#include "motor_driver.h"
#include "settings.h"
#include "telemetry.h"
#include "time_base.h"
#include "usb_host.h"
#include "watchdog.h"

namespace {
// Commands only: a longer frame cannot be a command, so it is refused as overlong.
dwt::link::BasicFrameDecoder<dwt::link::kMaxCommandPayload> g_decoder;
uint16_t g_decoder_errors = 0;
uint8_t g_fed_steps = 0;
}  // namespace

// Replaces the core's init() (wiring.c), which main() calls before setup(): it would set
// up Timer0 for millis() (with its overflow ISR), Timer1/Timer2 for analogWrite and the
// ADC, all of which this firmware configures itself. Defining it here keeps wiring.o, its
// Timer0 ISR and 9 bytes of RAM out of the link; code that calls millis()/delay() would
// pull wiring.o back in and fail to link with "multiple definition of init", on purpose.
void init() { sei(); }

// setup() and loop() out of line: inlined into the core's main(), their locals (setup's
// stored record, loop's USB and command state) shared one frame larger than the 64 bytes
// that the AVR reaches from Y, and every spill beyond those cost an address adjustment.
__attribute__((noinline)) void setup() {
  cli();
  motor::init();  // already safe since .init3 (boot.cpp); now Timer0 is taken from the core
  const uint16_t boot_faults =
      watchdog::caused_reset() ? uint16_t(dwt::link::kFaultWatchdogReset) : uint16_t(0);
  encoders::init();
  telemetry::init();
  motor::sense_init();
  // The ControlLoop refuses a bad period; then the motors stay off for good and every
  // telemetry frame carries the Status (Telemetry::status_page). Bad Params do not compile.
  control_task::init(time_base::kDefaultPeriodUs, boot_faults);
  // The friction compensation and the alpha sensor the host set last (settings.h), if the
  // EEPROM holds them.
  uint8_t stored[sizeof(dwt::link::FrictionRecord) + sizeof(dwt::link::AlphaSensorRecord)];
  if (settings::load(stored)) {
    control_task::use_friction(stored);
    control_task::use_alpha(stored + sizeof(dwt::link::FrictionRecord));
  }
  usb::init();
  // The time base last (interrupts are off until the end anyway): the first tick, 50 ms
  // after this, finds every part it uses configured.
  time_base::init(time_base::kDefaultPeriodUs);
  // A hung step, a hung loop() or a dead Timer1 stops the feeding below; the reset then
  // comes back through .init3 with the motors off.
  watchdog::start(time_base::kDefaultPeriodUs);
  sei();
}

__attribute__((noinline)) void loop() {
  uint8_t b;
  while (telemetry::receive(b))
    if (g_decoder.feed(b)) commands::on_frame(g_decoder.payload(), g_decoder.size());
  // Bad CRC, overlong or too short: refused frames too.
  for (; g_decoder_errors != g_decoder.errors(); ++g_decoder_errors) commands::reject();

  telemetry::task();  // encodes a committed frame: ~5,000 cycles kept out of the step
  settings::task();   // a new friction record to the EEPROM, a byte at a time
  usb::task(time_base::now_us());  // sets GPIOR0 kMarkerUsb itself (usb_host.cpp)

  const uint8_t n = control_task::steps_low();
  if (n != g_fed_steps) {  // only if a control step completed since the last reset
    g_fed_steps = n;
    watchdog::feed(time_base::period_us());
  }

  // Idle sleep (SMCR's reset value: the timers, UART, SPI and ADC run on) until the next
  // interrupt: an encoder tick, a UART byte, the control tick or time_base's wake-up, at
  // most 1 ms away. Not while a received byte, a committed frame or a USB transaction
  // waits: those are polled. The check runs with interrupts off, and the chip runs the
  // SLEEP after SEI before any interrupt, so one that comes after the check ends the sleep
  // at once rather than waiting in it. Why sleep: loop() has nothing to do for most of each
  // period, and the simulator skips a sleeping CPU's cycles (`dwt hil` runs faster).
  cli();
  if (telemetry::idle() && !usb::busy()) {
    time_base::arm_wake();
    sleep_enable();
    sei();
    sleep_cpu();
    sleep_disable();
  }
  sei();
}
