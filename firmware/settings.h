// The robot's stored settings in the ATmega328P's EEPROM: the friction compensation and
// the alpha sensor's configuration that the host sets (link.h Friction and AlphaSensor
// commands), so that a fitted robot keeps them over power-offs.
//
// Layout at EEPROM address 0 (32 bytes): 'F', version 3, link::FrictionRecord (24 bytes:
// the two motors', then the carrier-chassis joint's), link::AlphaSensorRecord (4 bytes),
// CRC-16/XMODEM of those 30 bytes (little-endian). Versions 1 (the motors' 16 bytes) and
// 2 (the FrictionRecord), as the firmware before the joint and before the alpha sensor
// wrote them, load with what they hold (no joint compensation, no alpha sensor); the next
// write makes them version 3. An erased EEPROM (0xFF), a later version, a bad CRC (power
// lost during a write) or a value out of range boots without that setting, as a new robot
// does.
#pragma once
#include <dwt/link.h>
#include <stdint.h>

namespace settings {

// At boot: the stored FrictionRecord's 24 bytes then the AlphaSensorRecord's 4 into
// record (zeros for what an older version lacks); false (record untouched) when there is
// none or it is damaged.
bool load(uint8_t* record);

// The control step accepted a new record: loop() writes it.
void mark_dirty();

// loop(): while a record waits, starts the write of at most one byte that differs from the
// one in force (control_task::friction, alpha_record), and only when the EEPROM is ready,
// so it never waits (a byte takes 3.4 ms to program: 32 take ~110 ms in the background).
void task();

}  // namespace settings
