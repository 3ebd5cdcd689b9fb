// What the simulator needs to know about the firmware ELF beyond simavr's loader: the
// flash and static RAM sizes (as avr-size reports them) and where the free RAM starts
// (__heap_start, after .data, .bss and .noinit), for the stack-paint measurement.
#pragma once
#include <stdint.h>

#include <string>

namespace sim {

struct ElfInfo {
  uint32_t text = 0, data = 0, bss = 0, noinit = 0;
  uint16_t heap_start = 0;  // data-space address; 0 if the symbol is missing
};

bool read_elf_info(const std::string& path, ElfInfo& out);

// Whether the file is an ELF simavr can load: a regular file, 32-bit little-endian,
// e_machine EM_AVR, every header, section and segment inside the file. libsimavr's
// loader trusts all of that (an x86-64 ELF crashes it). Else false with *why.
bool check_avr_elf(const std::string& path, std::string* why);

}  // namespace sim
