// Data-space addresses of the ATmega328P registers the simulated robot looks at, taken
// from avr-libc's own <avr/iom328p.h> (the header the firmware is compiled against), so
// the simulator and the firmware cannot disagree about an address. mk/sim.mk puts
// avr-libc's include directory *after* the host's (-idirafter), so only <avr/...> comes
// from there. Include this header last: it defines many short macros (PORTB, SP, ...).
#pragma once
#include <stdint.h>

#define _AVR_IO_H_ 1
#define _SFR_IO8(x) ((x) + 0x20)  // I/O address x is data address x + 0x20
#define _SFR_IO16(x) ((x) + 0x20)
#define _SFR_MEM8(x) (x)
#define _SFR_MEM16(x) (x)
#define _VECTOR(n) (n)
#include <avr/iom328p.h>

namespace reg {
constexpr uint16_t kPinB = PINB, kDdrB = DDRB, kPortB = PORTB;
constexpr uint16_t kPinC = PINC, kDdrC = DDRC, kPortC = PORTC;
constexpr uint16_t kPinD = PIND, kDdrD = DDRD, kPortD = PORTD;
constexpr uint16_t kTccr0a = TCCR0A, kTccr0b = TCCR0B, kOcr0a = OCR0A, kOcr0b = OCR0B;
constexpr uint16_t kGpior0 = GPIOR0;
constexpr uint16_t kEimsk = EIMSK;
constexpr uint16_t kMcusr = MCUSR;
constexpr uint16_t kWdtcsr = WDTCSR;
constexpr uint16_t kTimsk1 = TIMSK1, kTifr1 = TIFR1;
constexpr uint16_t kTccr1b = TCCR1B, kOcr1aL = OCR1AL, kOcr1aH = OCR1AH;
constexpr uint8_t kOcie1a = OCIE1A, kOcf1a = OCF1A;
// SPL/SPH live in avr-libc's <avr/common.h>, not the device header: I/O 0x3D/0x3E.
constexpr uint16_t kSpl = _SFR_IO8(0x3D), kSph = _SFR_IO8(0x3E);
constexpr uint16_t kRamStart = 0x100;  // first SRAM byte after the extended I/O space
constexpr uint16_t kRamEnd = RAMEND;
constexpr uint8_t kWdrf = WDRF;
constexpr uint8_t kInt0Vector = INT0_vect_num, kInt1Vector = INT1_vect_num;
constexpr uint8_t kTimer1CompAVector = TIMER1_COMPA_vect_num;  // the control tick
constexpr uint8_t kVectorCount = _VECTORS_SIZE / 4;            // reset + 25 interrupts
constexpr uint8_t kWgm00 = WGM00, kWgm01 = WGM01, kWgm02 = WGM02;
constexpr uint8_t kCom0a0 = COM0A0, kCom0b0 = COM0B0;

// PINx / DDRx / PORTx of a pins::PortPin port letter.
inline uint16_t pin_of(char port) { return port == 'B' ? kPinB : port == 'C' ? kPinC : kPinD; }
inline uint16_t ddr_of(char port) { return port == 'B' ? kDdrB : port == 'C' ? kDdrC : kDdrD; }
inline uint16_t port_of(char port) { return port == 'B' ? kPortB : port == 'C' ? kPortC : kPortD; }
}  // namespace reg
