#include "settings.h"

#include <avr/eeprom.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "control_task.h"

namespace settings {
namespace {
using dwt::link::AlphaSensorRecord;
using dwt::link::FrictionRecord;

constexpr uint8_t kMagic = 'F';
constexpr uint8_t kVersion = 3;
constexpr uint8_t kRecord = sizeof(FrictionRecord) + sizeof(AlphaSensorRecord);
constexpr uint8_t kBody = 2 + kRecord;  // magic, version, records
constexpr uint8_t kSize = kBody + 2;    // and the CRC
// Version 1 (before the joint): the two motors' 16 bytes only; 2 (before the alpha
// sensor): the FrictionRecord's 24.
constexpr uint8_t kMotorsBytes = 4 * sizeof(float);
static_assert(offsetof(FrictionRecord, coulomb_joint) == kMotorsBytes,
              "a version-1 record is the start of a version-2 one");

// Set by the step (ISR context), taken by loop(): a byte, written whole.
volatile bool g_dirty = false;

// The 32 bytes as they should be stored.
void image(uint8_t* out) {
  out[0] = kMagic;
  out[1] = kVersion;
  memcpy(out + 2, control_task::friction(), sizeof(FrictionRecord));
  memcpy(out + 2 + sizeof(FrictionRecord), control_task::alpha_record(),
         sizeof(AlphaSensorRecord));
  const uint16_t crc = dwt::link::crc16_xmodem(out, kBody);
  out[kBody] = uint8_t(crc);
  out[kBody + 1] = uint8_t(crc >> 8);
}
}  // namespace

bool load(uint8_t* record) {
  uint8_t stored[kSize];
  eeprom_read_block(stored, nullptr, kSize);
  if (stored[0] != kMagic || stored[1] == 0 || stored[1] > kVersion) return false;
  // A record of the firmware before the joint (1) or before the alpha sensor (2) is kept:
  // what it holds, and no joint compensation (1), no alpha sensor (1, 2).
  const uint8_t bytes = stored[1] == 1   ? kMotorsBytes
                        : stored[1] == 2 ? uint8_t(sizeof(FrictionRecord))
                                         : kRecord;
  const uint16_t crc = uint16_t(stored[2 + bytes] | (stored[3 + bytes] << 8));
  if (dwt::link::crc16_xmodem(stored, uint8_t(2 + bytes)) != crc) return false;
  memset(record, 0, kRecord);
  memcpy(record, stored + 2, bytes);
  return true;
}

void mark_dirty() { g_dirty = true; }

void task() {
  if (!g_dirty || !eeprom_is_ready()) return;
  // Cleared before the record is read, so that one the step accepts meanwhile (the read
  // may then be half old, half new) raises it again and is looked at once more.
  g_dirty = false;
  uint8_t want[kSize];
  image(want);
  for (uint8_t i = 0; i < kSize; ++i) {
    uint8_t* const at = reinterpret_cast<uint8_t*>(static_cast<uintptr_t>(i));
    if (eeprom_read_byte(at) == want[i]) continue;
    eeprom_write_byte(at, want[i]);  // ready: it starts the write and returns
    g_dirty = true;                  // look again when this byte is done
    return;
  }
}

}  // namespace settings
