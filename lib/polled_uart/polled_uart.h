// A polled UART for the small AVR programs that are not firmware (bench/stages,
// sim/checks): 500000 baud with U2X, 8N1, as the firmware's link (pins.h, kBaud), no
// interrupts, so that it adds none to what they time or check. Header only: each
// program takes what it calls.
#pragma once
#include <avr/io.h>
#include <stdint.h>

namespace polled_uart {

inline void init() {
  UCSR0A = _BV(U2X0);
  UBRR0 = uint16_t(F_CPU / (8UL * 500000UL) - 1);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
  UCSR0B = _BV(RXEN0) | _BV(TXEN0);
}
// Waits for any byte from the host: nothing printed before it listens is lost (simavr's
// pty drops what comes before it is opened).
inline void wait_for_host() {
  while (!(UCSR0A & _BV(RXC0))) {
  }
  (void)UDR0;
}
inline void put(char c) {
  while (!(UCSR0A & _BV(UDRE0))) {
  }
  UDR0 = uint8_t(c);
}
inline void put(const char* s) {
  while (*s) put(*s++);
}
inline void put(uint32_t v) {  // decimal
  char buf[10];
  uint8_t n = 0;
  do {
    buf[n++] = char('0' + v % 10);
    v /= 10;
  } while (v);
  while (n) put(buf[--n]);
}

}  // namespace polled_uart
