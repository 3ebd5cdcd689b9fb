#include "elf_info.h"

#include <errno.h>
#include <fcntl.h>
#include <gelf.h>
#include <libelf.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>

namespace sim {

namespace {

// [off, off + n) lies within a file of `size` bytes (without overflowing).
bool inside(uint64_t off, uint64_t n, uint64_t size) { return off <= size && n <= size - off; }

bool check_headers(int fd, uint64_t size, std::string* why) {
  Elf32_Ehdr h;
  if (size < sizeof h || ::pread(fd, &h, sizeof h, 0) != ssize_t(sizeof h))
    return *why = "too short for an ELF header", false;
  if (std::memcmp(h.e_ident, ELFMAG, SELFMAG) != 0) return *why = "not an ELF file", false;
  if (h.e_ident[EI_CLASS] != ELFCLASS32 || h.e_ident[EI_DATA] != ELFDATA2LSB)
    return *why = "not a 32-bit little-endian ELF (an AVR's)", false;
  // The fields below are read as the host's; both little-endian (the simulator runs on x86).
  if (h.e_machine != EM_AVR)
    return *why = "not an AVR ELF (e_machine " + std::to_string(h.e_machine) + ", AVR is 83)",
           false;
  if (h.e_phnum && (h.e_phentsize != sizeof(Elf32_Phdr) ||
                    !inside(h.e_phoff, uint64_t(h.e_phnum) * sizeof(Elf32_Phdr), size)))
    return *why = "truncated or bad program headers", false;
  if (h.e_shnum && (h.e_shentsize != sizeof(Elf32_Shdr) ||
                    !inside(h.e_shoff, uint64_t(h.e_shnum) * sizeof(Elf32_Shdr), size)))
    return *why = "truncated or bad section headers", false;
  if (h.e_shnum && h.e_shstrndx >= h.e_shnum) return *why = "bad section name index", false;
  for (unsigned i = 0; i < h.e_phnum; i++) {
    Elf32_Phdr ph;
    if (::pread(fd, &ph, sizeof ph, off_t(h.e_phoff + i * sizeof ph)) != ssize_t(sizeof ph) ||
        !inside(ph.p_offset, ph.p_filesz, size))
      return *why = "truncated (segment " + std::to_string(i) + " runs past the end)", false;
  }
  for (unsigned i = 0; i < h.e_shnum; i++) {
    Elf32_Shdr sh;
    if (::pread(fd, &sh, sizeof sh, off_t(h.e_shoff + i * sizeof sh)) != ssize_t(sizeof sh) ||
        (sh.sh_type != SHT_NOBITS && !inside(sh.sh_offset, sh.sh_size, size)))
      return *why = "truncated (section " + std::to_string(i) + " runs past the end)", false;
  }
  return true;
}

}  // namespace

bool check_avr_elf(const std::string& path, std::string* why) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return *why = std::strerror(errno), false;
  struct stat st;
  bool ok = false;
  if (::fstat(fd, &st) != 0) *why = std::strerror(errno);
  else if (!S_ISREG(st.st_mode)) *why = "not a regular file";
  else ok = check_headers(fd, uint64_t(st.st_size), why);
  ::close(fd);
  return ok;
}

bool read_elf_info(const std::string& path, ElfInfo& out) {
  if (elf_version(EV_CURRENT) == EV_NONE) return false;
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return false;
  Elf* e = elf_begin(fd, ELF_C_READ, nullptr);
  if (!e) {
    ::close(fd);
    return false;
  }
  size_t shstrndx = 0;
  elf_getshdrstrndx(e, &shstrndx);
  Elf_Scn* scn = nullptr;
  while ((scn = elf_nextscn(e, scn)) != nullptr) {
    GElf_Shdr sh;
    if (!gelf_getshdr(scn, &sh)) continue;
    const char* name = elf_strptr(e, shstrndx, sh.sh_name);
    if (!name) continue;
    if (!std::strcmp(name, ".text")) out.text = uint32_t(sh.sh_size);
    else if (!std::strcmp(name, ".data")) out.data = uint32_t(sh.sh_size);
    else if (!std::strcmp(name, ".bss")) out.bss = uint32_t(sh.sh_size);
    else if (!std::strcmp(name, ".noinit")) out.noinit = uint32_t(sh.sh_size);
    if (sh.sh_type == SHT_SYMTAB) {
      Elf_Data* d = elf_getdata(scn, nullptr);
      const size_t n = sh.sh_entsize ? sh.sh_size / sh.sh_entsize : 0;
      for (size_t i = 0; d && i < n; i++) {
        GElf_Sym sym;
        if (!gelf_getsym(d, int(i), &sym)) continue;
        const char* sn = elf_strptr(e, sh.sh_link, sym.st_name);
        // The AVR linker puts data-space symbols at 0x800000 + address.
        // __heap_start when the program references it, else _end (both after .noinit).
        if (sn && !std::strcmp(sn, "__heap_start")) out.heap_start = uint16_t(sym.st_value & 0xFFFF);
        if (sn && !std::strcmp(sn, "_end") && !out.heap_start) out.heap_start = uint16_t(sym.st_value & 0xFFFF);
      }
    }
  }
  elf_end(e);
  ::close(fd);
  return true;
}

}  // namespace sim
