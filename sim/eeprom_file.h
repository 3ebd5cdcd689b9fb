// The ATmega328P's EEPROM kept in a file between runs of the simulated robot (--eeprom), as
// a real robot keeps it between power-ons: what the firmware stored (settings.cpp: the
// friction compensation) is there when it boots again.
#pragma once
#include <string>

#include <simavr/sim_avr.h>

namespace sim {

// The EEPROM's size on the ATmega328P [bytes].
const unsigned kEepromSize = 1024;

// Before the firmware runs: the file's bytes into the EEPROM (a missing file is an erased
// EEPROM: all 0xFF, as simavr starts). False with `why` for a file that cannot be read or
// written back, or that is longer than the EEPROM.
bool load_eeprom(avr_t* avr, const std::string& path, std::string* why);

// After the run: the whole EEPROM into the file. False with `why` if it cannot be written.
bool save_eeprom(avr_t* avr, const std::string& path, std::string* why);

}  // namespace sim
