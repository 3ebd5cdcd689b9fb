// The robot's stored settings in the ATmega328P's EEPROM: the friction compensation that
// the host sets (link.h Friction command), so that a fitted robot keeps it over power-offs.
//
// Layout at EEPROM address 0 (28 bytes): 'F', version 2, link::FrictionRecord (24 bytes:
// the two motors', then the carrier-chassis joint's), CRC-16/XMODEM of those 26 bytes
// (little-endian). Version 1 (20 bytes: the motors' 16, no joint), as the firmware before
// the joint wrote it, loads with the joint uncompensated; the next write makes it version 2.
// An erased EEPROM (0xFF), another version, a bad CRC (power lost during a write) or a
// value out of range boots with no compensation, as a new robot does.
#pragma once
#include <dwt/link.h>
#include <stdint.h>

namespace settings {

// At boot: the stored FrictionRecord's 24 bytes into record; false (record untouched) when
// there is none or it is damaged.
bool load(uint8_t* record);

// The control step accepted a new record: loop() writes it.
void mark_dirty();

// loop(): while a record waits, starts the write of at most one byte that differs from the
// one in force (control_task::friction), and only when the EEPROM is ready, so it never
// waits (a byte takes 3.4 ms to program: 28 take ~95 ms in the background).
void task();

}  // namespace settings
