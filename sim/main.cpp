// dwt-robot-sim: the DWT robot around an unmodified firmware ELF (docs/design.md, sim/).
//
//   dwt-robot-sim --elf FILE [--pty-link PATH] [--duration S] [--realtime] ...
//
// Prints `pty: /dev/pts/N` once the serial port is up, runs until --duration simulated
// seconds (as fast as it can, or paced with --realtime), then prints the JSON summary as
// the last line of stdout. simavr's own chatter goes to stderr, so stdout stays parseable.
#include <errno.h>
#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

extern "C" {
#include <sim_avr.h>
#include <sim_elf.h>
}

#include "alpha_sensor.h"
#include "board.h"
#include "dwt/validate.h"
#include "eeprom_file.h"
#include "elf_info.h"
#include "faults.h"
#include "interrupt_delay.h"
#include "interrupt_latch.h"
#include "ls7184.h"
#include "open_reset.h"
#include "plant.h"
#include "probes.h"
#include "serial_link.h"
#include "spi_bus.h"
#include "summary.h"
#include "tick_test.h"
#include "usb_device.h"
#include "watchdog.h"
#include "avr_regs.h"  // last: it defines short register macros

namespace {

struct Options {
  std::string elf, pty_link, summary, trace_csv, profile;
  double duration = 5.0;
  bool realtime = false;
  int ls7184_mode = 1;
  double plant_hz = 10000;
  double tick_test_hz = 0;
  double tick_test_phase_us = 0;
  double tick_test_commands_hz = 0;
  double trace_hz = 100;
  sim::FaultOptions faults;
  sim::JoystickOptions joy;
  int log_level = 1;
  // Motor and supply overrides (defaults: lib/dwt params.h); NaN = keep the default.
  double battery = NAN, resistance = NAN, k_tau = NAN, viscous = NAN, coulomb = NAN,
         rotor_inertia = NAN;
  // Wiring faults, for `dwt check`: encoder N's UP/DN inverted, motor N's VPROPI cut.
  int miswire_encoder = 0, cut_sense = 0;
  // Encoder N's cable cut at a time: no more pulses from it.
  int cut_encoder = 0;
  double cut_encoder_at = 0;
  bool sense_filtered = false;  // --sense-model filtered (plant.h)
  bool virtual_work = false;    // --plant-torque-map virtual-work (plant.h)
  double backlash_deg = 0;      // free play at each gearhead output (backlash.h)
  // The robot against the one the firmware is tuned for (report §5): its inertia as a
  // multiple of the report's, its wheel radius [m] (NaN: params.h's).
  double plant_inertia_scale = 1, plant_wheel_radius = NAN;
  dwt::PlantFriction friction;  // at the alpha joint and the wheel axles (dynamics.h)
  std::string eeprom;  // --eeprom FILE: the EEPROM kept between runs (eeprom_file.h)
  // --alpha-sensor ZERO: an AS5047P on alpha (as5047p.h); its zero, reversal, magnet loss.
  bool alpha_sensor = false;
  sim::As5047p::Options alpha;
  // --reset-on-open [S]: an open of the pty resets the AVR, held S s (open_reset.h); < 0 off.
  double reset_on_open = -1;
  // --open-stale-bytes N: what the USB-serial chip held that still reaches the host.
  int open_stale_bytes = 0;
};

void usage() {
  std::fprintf(stderr,
      "usage: dwt-robot-sim --elf FILE [--pty-link PATH] [--duration S] [--realtime]\n"
      "  [--summary FILE.json] [--ls7184-mode 1|2|4] [--plant-hz HZ] [--trace-csv FILE]\n"
      "  [--trace-hz HZ] [--stall-wheel 1|2 --stall-at S]\n"
      "  [--encoder-glitch-at S --encoder-glitch-count N [--encoder-glitch-spacing-us US]]\n"
      "  [--serial-garbage-at S --serial-garbage-bytes N] [--serial-truncated-at S]\n"
      "  [--serial-tx-cut-at S]\n"
      "  [--hang-at S] [--hang-in-step-at S [--hang-in-step-for S]]\n"
      "  [--miswire-encoder 1|2] [--cut-sense 1|2]\n"
      "  [--cut-encoder 1|2 [--cut-encoder-at S]]\n"
      "  [--sense-model instant|filtered] [--backlash DEG]\n"
      "  [--plant-inertia-scale S] [--plant-wheel-radius M]\n"
      "  [--plant-torque-map report|virtual-work] [--eeprom FILE]\n"
      "  [--joint-viscous NMS_PER_RAD] [--joint-coulomb NM]\n"
      "  [--front-axle-viscous NMS_PER_RAD] [--front-axle-coulomb NM]\n"
      "  [--rear-axle-viscous NMS_PER_RAD] [--rear-axle-coulomb NM]\n"
      "  [--rear-track M] [--rear-wheel-radius M]\n"
      "  [--seed N] [--tick-test HZ [--tick-test-phase-us US] [--tick-test-commands-hz HZ]]\n"
      "  [--log N]\n"
      "  [--battery V] [--motor-resistance OHM] [--motor-k-tau NM_PER_A]\n"
      "  [--motor-viscous NMS_PER_RAD] [--motor-coulomb NM] [--rotor-inertia KGM2]\n"
      "  [--no-usb-chip] [--joystick-descriptor FILE] [--joystick-script FILE]\n"
      "  [--joystick-low-speed] [--joystick-plug S] [--joystick-unplug S]\n"
      "  [--joystick-replug S] [--joystick-nak-rate F] [--joystick-stall-set-idle]\n"
      "  [--joystick-chipres-clears-pinctl] [--profile FILE]\n"
      "  [--alpha-sensor ZERO [--alpha-sensor-reversed] [--alpha-sensor-fail-at S]]\n"
      "  [--reset-on-open [S]]  an open of the pty resets the AVR, as the Uno's DTR does;\n"
      "                         S: the bootloader's silence before the firmware runs\n"
      "                         (default %g s, Optiboot's)\n"
      "  [--open-stale-bytes N]   with it: the first N bytes sent after the last close\n"
      "                         still reach the host (a USB-serial chip's buffer)\n",
      sim::kOptibootSeconds);
}

// Simulated times: finite and at most ~32 years (1.6e16 cycles, far from uint64's end).
constexpr double kMaxSeconds = 1e9;

[[noreturn]] void bad_value(const std::string& opt, const std::string& why, const char* v) {
  std::fprintf(stderr, "dwt-robot-sim: %s: %s: %s\n", opt.c_str(), why.c_str(), v);
  std::exit(2);
}

enum Kind { kReal, kAboveLo, kInteger };  // [lo, hi]; (lo, hi]; an integer in [lo, hi]

// The whole of `s` as a finite number in range (atof took "abc" as 0), else exit 2.
double number(const std::string& opt, const char* s, double lo, double hi, Kind kind) {
  char* end = nullptr;
  const double v = std::strtod(s, &end);
  if (end == s || *end) bad_value(opt, "not a number", s);
  if (!std::isfinite(v)) bad_value(opt, "not finite", s);
  if (kind == kInteger && v != std::floor(v)) bad_value(opt, "not an integer", s);
  if (!(kind == kAboveLo ? v > lo : v >= lo) || !(v <= hi)) {
    char range[96];
    std::snprintf(range, sizeof range, "must be in %c%.10g, %.10g]",
                  kind == kAboveLo ? '(' : '[', lo, hi);
    bad_value(opt, range, s);
  }
  return v;
}

bool parse(int argc, char** argv, Options& o) {
  std::set<std::string> seen;  // options given, for the ones that need another
  for (int i = 1; i < argc; i++) {
    const std::string a = argv[i];
    seen.insert(a);
    auto val = [&](void) -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "dwt-robot-sim: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    auto num = [&](double lo, double hi, Kind kind = kReal) {
      return number(a, val(), lo, hi, kind);
    };
    auto seconds = [&] { return num(0, kMaxSeconds); };
    auto wheel = [&] { return int(num(1, 2, kInteger)); };  // motor/encoder 1 or 2
    if (a == "--elf") o.elf = val();
    else if (a == "--pty-link") o.pty_link = val();
    else if (a == "--duration") o.duration = num(0, kMaxSeconds, kAboveLo);
    else if (a == "--realtime") o.realtime = true;
    else if (a == "--summary") o.summary = val();
    else if (a == "--ls7184-mode") {
      const char* v = val();
      o.ls7184_mode = int(number(a, v, 1, 4, kInteger));
      if (o.ls7184_mode == 3) bad_value(a, "must be 1, 2 or 4", v);
    }
    else if (a == "--plant-hz") o.plant_hz = num(10000, 1e6);
    else if (a == "--trace-csv") o.trace_csv = val();
    else if (a == "--profile") o.profile = val();
    else if (a == "--trace-hz") o.trace_hz = num(0.01, 1e6);
    else if (a == "--stall-wheel") o.faults.stall_wheel = wheel();
    else if (a == "--stall-at") o.faults.stall_at = seconds();
    else if (a == "--encoder-glitch-at") o.faults.glitch_at = seconds();
    else if (a == "--encoder-glitch-count") o.faults.glitch_count = int(num(0, 1e6, kInteger));
    // The LS7184's shortest pulse + gap (faults.cpp would raise a shorter one silently).
    else if (a == "--encoder-glitch-spacing-us") o.faults.glitch_spacing_us = num(1.5, 1e6);
    else if (a == "--serial-garbage-at") o.faults.garbage_at = seconds();
    else if (a == "--serial-garbage-bytes") o.faults.garbage_bytes = int(num(0, 1e7, kInteger));
    else if (a == "--serial-truncated-at") o.faults.truncated_at = seconds();
    else if (a == "--serial-tx-cut-at") o.faults.tx_cut_at = seconds();
    else if (a == "--hang-at") o.faults.hang_at = seconds();
    else if (a == "--hang-in-step-at") o.faults.hang_in_step_at = seconds();
    else if (a == "--hang-in-step-for") o.faults.hang_in_step_for = seconds();
    else if (a == "--miswire-encoder") o.miswire_encoder = wheel();
    else if (a == "--cut-sense") o.cut_sense = wheel();
    else if (a == "--cut-encoder") o.cut_encoder = wheel();
    else if (a == "--cut-encoder-at") o.cut_encoder_at = seconds();
    else if (a == "--sense-model") {
      const char* m = val();
      if (std::strcmp(m, "instant") && std::strcmp(m, "filtered"))
        bad_value(a, "must be instant or filtered", m);
      o.sense_filtered = !std::strcmp(m, "filtered");
    }
    else if (a == "--plant-torque-map") {
      const char* m = val();
      if (std::strcmp(m, "report") && std::strcmp(m, "virtual-work"))
        bad_value(a, "must be report or virtual-work", m);
      o.virtual_work = !std::strcmp(m, "virtual-work");
    }
    else if (a == "--seed") o.faults.seed = uint32_t(num(0, 4294967295.0, kInteger));
    else if (a == "--tick-test") o.tick_test_hz = num(0, 1e6, kAboveLo);
    else if (a == "--tick-test-phase-us") o.tick_test_phase_us = num(0, 1e9);
    else if (a == "--tick-test-commands-hz") o.tick_test_commands_hz = num(0.1, 1000);
    else if (a == "--log") o.log_level = int(num(LOG_NONE, LOG_DEBUG, kInteger));
    // Motor and supply: what dwt::validate asks (> 0 or >= 0), bounded for the plant.
    else if (a == "--battery") o.battery = num(0, 100, kAboveLo);
    else if (a == "--motor-resistance") o.resistance = num(0, 1e6, kAboveLo);
    else if (a == "--motor-k-tau") o.k_tau = num(0, 100, kAboveLo);  // K_emf = K_tau (SI)
    else if (a == "--motor-viscous") o.viscous = num(0, 100);
    else if (a == "--motor-coulomb") o.coulomb = num(0, 100);
    else if (a == "--rotor-inertia") o.rotor_inertia = num(0, 100);
    // A gearhead's play is about a degree; tens of degrees would be a broken gear train.
    else if (a == "--backlash") o.backlash_deg = num(0, 30);
    // Within dwt sim's ranges: 4x the inertia either way, the radius within 25 % of
    // params.h's r.
    else if (a == "--plant-inertia-scale") o.plant_inertia_scale = num(0.25, 4);
    else if (a == "--plant-wheel-radius")
      o.plant_wheel_radius = num(0.75 * dwt::Geometry().r, 1.25 * dwt::Geometry().r);
    else if (a == "--eeprom") o.eeprom = val();
    // Friction at the carrier-chassis joint: bounded like the motors' (a plant's, not the
    // firmware's: the firmware does not know of it).
    else if (a == "--joint-viscous") o.friction.joint.viscous = num(0, 100);
    else if (a == "--joint-coulomb") o.friction.joint.coulomb = num(0, 100);
    // The axles' (dynamics.h AxleFriction), bounded alike; the rear wheels' unknown track and
    // radius within a factor of 2 of the assumed l6 = l5 and r6 = r.
    else if (a == "--front-axle-viscous") o.friction.front.viscous = num(0, 100);
    else if (a == "--front-axle-coulomb") o.friction.front.coulomb = num(0, 100);
    else if (a == "--rear-axle-viscous") o.friction.rear.viscous = num(0, 100);
    else if (a == "--rear-axle-coulomb") o.friction.rear.coulomb = num(0, 100);
    else if (a == "--rear-track")
      o.friction.rear_track = num(dwt::kAssumedRearTrack / 2, 2 * dwt::kAssumedRearTrack);
    else if (a == "--rear-wheel-radius")
      o.friction.rear_radius = num(dwt::kAssumedRearRadius / 2, 2 * dwt::kAssumedRearRadius);
    else if (a == "--no-usb-chip") o.joy.chip_present = false;
    else if (a == "--joystick-descriptor") o.joy.descriptor_file = val();
    else if (a == "--joystick-script") o.joy.script_file = val();
    else if (a == "--joystick-low-speed") o.joy.low_speed = true;
    else if (a == "--joystick-plug") o.joy.plug_s = seconds();
    else if (a == "--joystick-unplug") o.joy.unplug_s = seconds();
    else if (a == "--joystick-replug") o.joy.replug_s = seconds();
    else if (a == "--joystick-nak-rate") {
      const char* v = val();
      o.joy.nak_rate = number(a, v, 0, 1, kReal);
      if (o.joy.nak_rate == 1) bad_value(a, "must be in [0, 1)", v);  // 1: never a report
    }
    else if (a == "--joystick-stall-set-idle") o.joy.stall_set_idle = true;
    else if (a == "--joystick-chipres-clears-pinctl") o.joy.chipres_clears_pinctl = true;
    // The angle it reads at alpha = 0: one of its 16384 counts a turn.
    else if (a == "--alpha-sensor") {
      o.alpha_sensor = true;
      o.alpha.zero = uint16_t(num(0, 16383, kInteger));
    }
    else if (a == "--alpha-sensor-reversed") o.alpha.reversed = true;
    else if (a == "--alpha-sensor-fail-at") o.alpha.fail_at = seconds();
    // Its value is optional: the next argument, unless that is an option.
    else if (a == "--reset-on-open") {
      o.reset_on_open = sim::kOptibootSeconds;
      if (i + 1 < argc && std::strncmp(argv[i + 1], "--", 2) != 0) o.reset_on_open = seconds();
    }
    // At most what the link keeps while no host has the port (serial_link.cpp).
    else if (a == "--open-stale-bytes") o.open_stale_bytes = int(num(0, 1024, kInteger));
    else if (a == "-h" || a == "--help") {
      usage();
      std::exit(0);
    } else {
      std::fprintf(stderr, "dwt-robot-sim: unknown option %s\n", a.c_str());
      usage();
      return false;
    }
  }
  if (o.elf.empty()) {
    std::fprintf(stderr, "dwt-robot-sim: --elf is required\n");
    usage();
    return false;
  }
  // Options that mean nothing without another: refused, not ignored.
  const char* const needs[][2] = {
      {"--encoder-glitch-count", "--encoder-glitch-at"},
      {"--encoder-glitch-at", "--encoder-glitch-count"},
      {"--encoder-glitch-spacing-us", "--encoder-glitch-at"},
      {"--serial-garbage-bytes", "--serial-garbage-at"},
      {"--serial-garbage-at", "--serial-garbage-bytes"},
      {"--stall-at", "--stall-wheel"},
      {"--cut-encoder-at", "--cut-encoder"},
      {"--tick-test-phase-us", "--tick-test"},
      {"--tick-test-commands-hz", "--tick-test"},
      {"--trace-hz", "--trace-csv"},
      {"--joystick-script", "--joystick-descriptor"},
      {"--joystick-replug", "--joystick-unplug"},
      {"--alpha-sensor-reversed", "--alpha-sensor"},
      {"--alpha-sensor-fail-at", "--alpha-sensor"},
      {"--open-stale-bytes", "--reset-on-open"},
  };
  for (const auto& n : needs) {
    if (seen.count(n[0]) && !seen.count(n[1])) {
      std::fprintf(stderr, "dwt-robot-sim: %s: needs %s\n", n[0], n[1]);
      return false;
    }
  }
  if (seen.count("--joystick-descriptor") && !o.joy.chip_present) {
    std::fprintf(stderr, "dwt-robot-sim: --joystick-descriptor: no device without the chip "
                         "(--no-usb-chip)\n");
    return false;
  }
  if (seen.count("--joystick-unplug") && !(o.joy.unplug_s > o.joy.plug_s)) {
    std::fprintf(stderr, "dwt-robot-sim: --joystick-unplug: not after --joystick-plug (%g s): "
                         "%g\n", o.joy.plug_s, o.joy.unplug_s);
    return false;
  }
  if (seen.count("--joystick-replug") && !(o.joy.replug_s > o.joy.unplug_s)) {
    std::fprintf(stderr, "dwt-robot-sim: --joystick-replug: not after --joystick-unplug "
                         "(%g s): %g\n", o.joy.unplug_s, o.joy.replug_s);
    return false;
  }
  if (o.tick_test_hz > 0) {
    const double need = sim::TickTest::min_duration(o.tick_test_phase_us * 1e-6);
    if (o.duration < need) {
      std::fprintf(stderr, "dwt-robot-sim: --tick-test: its window (settle, phase, counting, "
                           "pause, 0.25 s tail) needs --duration >= %g s, not %g: %g\n",
                   need, o.duration, o.tick_test_hz);
      return false;
    }
  }
  return true;
}

volatile sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

int g_log_level = 1;
void logger(avr_t*, const int level, const char* fmt, va_list ap) {
  if (level <= g_log_level) std::vfprintf(stderr, fmt, ap);
}

void nosleep(avr_t*, avr_cycle_count_t) {}  // never pace sleep to the wall clock

double wall_now() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

// --realtime: every 5 ms of simulated time, sleep until the wall clock has caught up. A
// simulator that has fallen behind (a loaded machine) by more than kMaxLag drops the rest
// of the lag instead of racing to catch up: a catch-up would pass a stretch of simulated
// time in a moment of wall time, and a host's wall-clock keep-alives (every 100 ms) would
// then miss the firmware's 200 ms command time-out, which no real robot sees.
struct Pacer {
  static constexpr double kMaxLag = 0.02;  // [s]
  sim::Board* b;
  double wall0, sim0;
  uint64_t every;
  static avr_cycle_count_t tick(avr_t*, avr_cycle_count_t when, void* param) {
    Pacer& p = *static_cast<Pacer*>(param);
    const double ahead = (p.b->seconds() - p.sim0) - (wall_now() - p.wall0);
    if (ahead > 0) {
      timespec ts{time_t(ahead), long(std::fmod(ahead, 1.0) * 1e9)};
      nanosleep(&ts, nullptr);
    } else if (-ahead > kMaxLag) {
      p.wall0 += -ahead - kMaxLag;  // what is left of the lag is kMaxLag
    }
    return when + p.every;
  }
};

// What elf_read_firmware allocated (the code, the EEPROM image, the symbols), freed when
// main ends: simavr copies the code into the core, but may point at the symbols while it
// runs (its tracing), so they live as long as the simulation.
struct FirmwareImage {
  elf_firmware_t fw;
  FirmwareImage() { std::memset(&fw, 0, sizeof fw); }
  FirmwareImage(const FirmwareImage&) = delete;
  ~FirmwareImage() {
    for (uint32_t i = 0; i < fw.symbolcount; i++) std::free(fw.symbol[i]);
    std::free(fw.symbol);
    std::free(fw.flash);
    std::free(fw.eeprom);
    std::free(fw.fuse);
    std::free(fw.lockbits);
  }
};

}  // namespace

int main(int argc, char** argv) {
  Options o;
  if (!parse(argc, argv, o)) return 2;
  g_log_level = o.log_level;
  // Refused before the run, not found wrong after it: an ELF libsimavr cannot load (it
  // crashes on some), outputs that cannot be written, a --pty-link that is not ours.
  std::string why;
  if (!sim::check_avr_elf(o.elf, &why)) {
    std::fprintf(stderr, "dwt-robot-sim: --elf: %s: %s\n", why.c_str(), o.elf.c_str());
    return 2;
  }
  const std::pair<const char*, const std::string*> outputs[] = {
      {"--summary", &o.summary}, {"--trace-csv", &o.trace_csv}, {"--profile", &o.profile}};
  for (const auto& w : outputs) {
    if (w.second->empty()) continue;
    FILE* f = std::fopen(w.second->c_str(), "w");  // the run writes it again from the start
    if (!f) {
      std::fprintf(stderr, "dwt-robot-sim: %s: cannot write %s: %s\n", w.first,
                   w.second->c_str(), std::strerror(errno));
      return 2;
    }
    std::fclose(f);
  }
  if (!o.pty_link.empty() && !sim::link_path_ok(o.pty_link, &why)) {
    std::fprintf(stderr, "dwt-robot-sim: --pty-link: %s: %s\n", why.c_str(),
                 o.pty_link.c_str());
    return 2;
  }

  // stdout belongs to us (pty line, summary); libsimavr prints to fd 1 here and there.
  const int out_fd = dup(1);
  dup2(2, 1);
  FILE* out = fdopen(out_fd, "w");
  avr_global_logger_set(logger);
  signal(SIGINT, on_signal);
  signal(SIGTERM, on_signal);
  signal(SIGPIPE, SIG_IGN);

  sim::ElfInfo info;
  if (!sim::read_elf_info(o.elf, info)) {
    std::fprintf(stderr, "dwt-robot-sim: cannot read %s\n", o.elf.c_str());
    return 1;
  }
  FirmwareImage image;
  elf_firmware_t& fw = image.fw;
  if (elf_read_firmware(o.elf.c_str(), &fw) != 0) {
    std::fprintf(stderr, "dwt-robot-sim: cannot load %s\n", o.elf.c_str());
    return 1;
  }
  avr_t* avr = avr_make_mcu_by_name("atmega328p");  // the ELF has no .mmcu section
  if (!avr) return 1;
  avr_init(avr);
  avr_load_firmware(avr, &fw);
  avr->frequency = 16000000;  // the Uno's crystal
  avr->vcc = avr->avcc = avr->aref = 5000;  // mV: the ADC's AVcc reference
  avr->sleep = nosleep;
  avr->log = uint8_t(o.log_level);
  if (!o.eeprom.empty() && !sim::load_eeprom(avr, o.eeprom, &why)) {
    std::fprintf(stderr, "dwt-robot-sim: --eeprom: %s\n", why.c_str());
    return 2;
  }

  sim::Board b;
  b.avr = avr;
  dwt::Params params;
  params.encoder.ls7184_mode = uint8_t(o.ls7184_mode);
  if (!std::isnan(o.battery)) params.motor.battery = o.battery;
  if (!std::isnan(o.resistance)) params.motor.resistance = o.resistance;
  if (!std::isnan(o.k_tau)) params.motor.k_tau = params.motor.k_emf = o.k_tau;
  if (!std::isnan(o.viscous)) params.motor.viscous = o.viscous;
  if (!std::isnan(o.coulomb)) params.motor.coulomb = o.coulomb;
  if (!std::isnan(o.rotor_inertia)) params.motor.rotor_inertia = o.rotor_inertia;
  // The firmware keeps its own compiled Params: a different radius here is a robot whose
  // wheels are not what its firmware assumes.
  if (!std::isnan(o.plant_wheel_radius)) params.geometry.r = o.plant_wheel_radius;
  const dwt::Status valid = dwt::validate(params);
  if (valid != dwt::Status::Ok) {  // the ranges in parse() should prevent it
    std::fprintf(stderr, "dwt-robot-sim: --battery/--motor-*/--rotor-inertia: refused by "
                         "dwt::validate (status %d)\n", int(valid));
    return 2;
  }

  sim::Probes probes(b);
  const uint16_t static_end =
      info.heap_start ? info.heap_start : uint16_t(0x100 + info.data + info.bss + info.noinit);
  probes.start(static_end);

  sim::WatchdogFix wdt_fix(b);
  wdt_fix.start();
  sim::InterruptLatch tick_latch(b, reg::kTimer1CompAVector, reg::kTimsk1, reg::kOcie1a,
                                 reg::kTifr1, reg::kOcf1a);
  if (!tick_latch.start()) {
    std::fprintf(stderr, "dwt-robot-sim: no Timer1 COMPA vector in this simavr core\n");
    return 1;
  }

  sim::SerialLink link(b);
  if (!link.open(o.pty_link)) return 1;
  sim::OpenReset open_reset(b, link, o.reset_on_open);
  if (o.reset_on_open >= 0 && !open_reset.start()) return 1;
  link.stale_on_open(size_t(o.open_stale_bytes));

  sim::Ls7184 enc1(b, pins::kEnc1Clock, pins::kEnc1UpDn, params.encoder.counts_per_turn,
                   params.encoder.ls7184_mode);
  sim::Ls7184 enc2(b, pins::kEnc2Clock, pins::kEnc2UpDn, params.encoder.counts_per_turn,
                   params.encoder.ls7184_mode);
  enc1.start();
  enc2.start();
  enc1.set_miswired(o.miswire_encoder == 1);
  enc2.set_miswired(o.miswire_encoder == 2);
  if (o.cut_encoder) (o.cut_encoder == 1 ? enc1 : enc2).cut_from(b.cycles_of(o.cut_encoder_at));

  std::unique_ptr<sim::Plant> plant;
  std::unique_ptr<sim::TickTest> tick;
  sim::PlantOptions po;
  po.hz = o.plant_hz;
  po.stall_wheel = o.faults.stall_wheel;
  po.stall_at = o.faults.stall_at;
  po.trace_csv = o.trace_csv;
  po.trace_hz = o.trace_hz;
  po.cut_sense = o.cut_sense;
  po.sense_filtered = o.sense_filtered;
  po.backlash = o.backlash_deg * M_PI / 180.0;
  po.inertia_scale = o.plant_inertia_scale;
  po.virtual_work = o.virtual_work;
  po.friction = o.friction;
  if (o.tick_test_hz > 0) {
    // The plant still runs (motor currents for the ADC) but its encoders are cut off.
    plant.reset(new sim::Plant(b, params, po, nullptr, nullptr));
    tick.reset(new sim::TickTest(b, o.tick_test_hz, o.duration, &enc1, &enc2,
                                 o.tick_test_phase_us * 1e-6, &link,
                                 o.tick_test_commands_hz));
    tick->start();
  } else {
    plant.reset(new sim::Plant(b, params, po, &enc1, &enc2));
  }
  plant->set_step_counter(&probes.step_cycles());
  plant->start();

  sim::Faults faults(b, o.faults, &enc1, &link);
  faults.start();
  if (o.faults.stall_wheel) faults.note("stalled_wheel", o.faults.stall_at, o.faults.stall_wheel);
  if (o.cut_encoder) faults.note("cut_encoder", o.cut_encoder_at, o.cut_encoder);

  sim::SpiBus bus;
  if (!bus.attach(b)) return 1;
  if (!sim::attach_usb(b, o.joy, bus)) return 2;  // a descriptor or script refused (it said why)
  std::unique_ptr<sim::AlphaSensor> alpha_sensor;
  if (o.alpha_sensor) {
    sim::Plant* pl = plant.get();
    alpha_sensor.reset(new sim::AlphaSensor(b, bus, o.alpha,
                                            [pl] { return double(pl->state().alpha); }));
  }

  Pacer pacer{&b, wall_now(), 0.0, b.cycles_of(0.005)};
  if (o.realtime) {
    b.at(b.cycle() + pacer.every, Pacer::tick, &pacer);
    b.rearm.push_back([&] { b.at(b.cycle() + pacer.every, Pacer::tick, &pacer); });
  }

  std::fprintf(out, "pty: %s\n", link.name().c_str());
  std::fflush(out);

  const double wall0 = wall_now();
  pacer.wall0 = wall0;
  const uint64_t end = b.cycles_of(o.duration);
  int state = cpu_Running;
  // --profile: cycles spent at each program address while the control-step marker is
  // set (interrupts that nest in the step included), for tools/profile-step.
  std::vector<uint64_t> hist, hits;
  if (!o.profile.empty()) hist.assign(32768 / 2, 0), hits.assign(32768 / 2, 0);
  // The hot loop: one AVR instruction per pass. avr->run is what avr_run() calls (simavr's
  // wrapper adds only a call); the profile's bookkeeping is kept out of the plain run.
  const bool profiling = !hist.empty();
  auto after_reset = [&] {
    if (avr->cycle < probes.cycle_at_reset) b.base += probes.cycle_at_reset;
    probes.after_reset();
    for (auto& f : b.rearm) f();
  };
  while (!g_stop) {
    const avr_flashaddr_t pc = avr->pc;
    const avr_cycle_count_t c0 = avr->cycle;
    const int before = avr->state;
    avr->run(avr);
    state = avr->state;
    sim::one_instruction_after_sei(avr);
    if (const uint8_t late = sim::wake_up_response(avr, before))
      probes.vector_delayed(b.abs(c0), late);
    if (profiling && (avr->data[reg::kGpior0] & pins::kMarkerStep) && pc < 32768)
      hist[pc / 2] += avr->cycle - c0, hits[pc / 2]++;
    if (state == cpu_Done || state == cpu_Crashed) break;
    if (probes.reset_pending) after_reset();
    if (faults.hang_pending) faults.apply_hang();
    if (faults.parked()) faults.resume_if_due();
    // A host opened the pty (--reset-on-open): reset, then held with only the timers
    // running; an open meanwhile starts it again.
    while (open_reset.pending && !g_stop) {
      open_reset.reset();
      after_reset();
      const uint64_t until = std::min(b.cycle() + open_reset.hold_cycles(), end);
      while (!open_reset.pending && !g_stop && b.cycle() < until) open_reset.idle(until);
    }
    if (b.cycle() >= end) break;
  }
  const double wall = wall_now() - wall0;
  if (!o.eeprom.empty() && !sim::save_eeprom(avr, o.eeprom, &why))
    std::fprintf(stderr, "dwt-robot-sim: --eeprom: %s\n", why.c_str());
  if (!hist.empty()) {
    if (FILE* f = std::fopen(o.profile.c_str(), "w")) {
      for (size_t i = 0; i < hist.size(); i++)
        if (hist[i]) std::fprintf(f, "%zx %llu %llu\n", i * 2, (unsigned long long)hist[i],
                          (unsigned long long)hits[i]);
      std::fclose(f);
    } else {
      std::fprintf(stderr, "dwt-robot-sim: cannot write %s\n", o.profile.c_str());
    }
  }

  sim::RunInfo r;
  r.elf = o.elf;
  r.end_state = g_stop ? "interrupted"
                : state == cpu_Crashed ? "crashed"
                : state == cpu_Done ? "firmware_stopped"
                                    : "duration_reached";
  r.wall_seconds = wall;
  r.sim_seconds = b.seconds();
  r.cycles = b.cycle();
  r.ls7184_mode = o.ls7184_mode;
  r.plant_hz = o.plant_hz;
  r.backlash_deg = o.backlash_deg;
  r.tick_test_hz = o.tick_test_hz;
  r.flash_bytes = info.text + info.data;
  r.data_bytes = info.data;
  r.bss_bytes = info.bss + info.noinit;
  r.probes = &probes;
  r.probes_rw = &probes;
  r.enc[0] = &enc1;
  r.enc[1] = &enc2;
  r.plant = plant.get();
  r.link = &link;
  r.faults = &faults;
  r.tick = tick.get();
  r.usb_json = sim::usb_summary_json();
  r.alpha_sensor = alpha_sensor ? &alpha_sensor->chip() : nullptr;
  r.spi_conflicts = bus.conflicts();
  r.watchdog_forced = wdt_fix.forced();
  r.open_resets = open_reset.resets();
  r.reset_on_open_s = o.reset_on_open;
  r.watchdog_feed_max_us = double(wdt_fix.feed_max_cycles()) * 1e6 / b.freq();
  r.watchdog_timeout_us = double(wdt_fix.timeout_cycles()) * 1e6 / b.freq();
  r.watchdog_feed_max_ratio = wdt_fix.feed_max_ratio();
  r.watchdog_feed_late_max_us = double(wdt_fix.feed_late_max_cycles()) * 1e6 / b.freq();
  const std::string json = sim::make_summary(r);
  if (!o.summary.empty()) {
    if (FILE* f = std::fopen(o.summary.c_str(), "w")) {
      std::fprintf(f, "%s\n", json.c_str());
      std::fclose(f);
    } else {
      std::fprintf(stderr, "dwt-robot-sim: cannot write %s\n", o.summary.c_str());
    }
  }
  std::fprintf(out, "%s\n", json.c_str());
  std::fflush(out);
  // Not avr_terminate(): the USB model may hold pointers into the core; the process ends.
  return state == cpu_Crashed ? 3 : 0;
}
