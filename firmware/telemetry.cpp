#include "telemetry.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "atomic.h"
#include "pins.h"

namespace telemetry {
namespace {
using dwt::link::Telemetry;

// COBS code byte, 116 payload bytes, 2 CRC bytes, the 0x00 delimiter: 120 bytes.
constexpr uint8_t kPayload = sizeof(Telemetry);
constexpr uint8_t kFrame = kPayload + 4;
uint8_t g_tx[kFrame];
// Free -> (acquire) Filling -> (commit) Committed -> (task) Sending -> (UDRE ISR) Free.
enum Slot : uint8_t { kFree, kFilling, kCommitted, kSending };
volatile uint8_t g_slot = kFree;
volatile uint8_t g_tx_pos = 0;

constexpr uint8_t kRxSize = 64;  // power of two; 1.3 ms of back-to-back bytes at 500 kbaud
static_assert((kRxSize & (kRxSize - 1)) == 0, "ring index masks");
uint8_t g_rx[kRxSize];
volatile uint8_t g_rx_head = 0;  // written by the ISR
volatile uint8_t g_rx_tail = 0;  // written by loop()
volatile bool g_rx_lost = false;  // set by the ISR, taken by the control step

// U2X: 16 MHz / (8 * 500,000) - 1 = 3, exact (0 % error).
constexpr uint16_t kUbrr = uint16_t(F_CPU / (8UL * pins::kBaud) - 1);
static_assert(F_CPU % (8UL * pins::kBaud) == 0, "baud rate must be exact");
}  // namespace

void init() {
  UCSR0B = 0;
  UCSR0A = _BV(U2X0);  // before UBRR0: simavr computes the bit time when UBRR0 is written
  UBRR0 = kUbrr;
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

Telemetry* acquire() {
  if (g_slot != kFree) return nullptr;
  g_slot = kFilling;
  return reinterpret_cast<Telemetry*>(g_tx + 1);  // packed: any address will do
}

void commit() { g_slot = kCommitted; }

void task() {
  if (g_slot != kCommitted) return;
  dwt::link::encode_frame_in_place(g_tx, kPayload);
  g_tx_pos = 0;
  g_slot = kSending;
  // The UDRE ISR sends it. Its own UCSR0B write cannot race this one: UDRIE0 is off
  // until here, so the ISR is not running.
  UCSR0B |= _BV(UDRIE0);
}

bool take_rx_lost() { return atomic_take(g_rx_lost); }

bool idle() { return g_slot != kCommitted && g_rx_tail == g_rx_head; }

bool receive(uint8_t& byte) {
  const uint8_t tail = g_rx_tail;
  if (tail == g_rx_head) return false;
  byte = g_rx[tail];
  // g_rx is not volatile: without the barrier the compiler may read it after freeing the
  // slot, when the RX ISR may already have overwritten it.
  asm volatile("" ::: "memory");
  g_rx_tail = uint8_t((tail + 1) & (kRxSize - 1));
  return true;
}

}  // namespace telemetry

using namespace telemetry;

ISR(USART_UDRE_vect) {
  const uint8_t pos = g_tx_pos;
  UDR0 = g_tx[pos];
  g_tx_pos = uint8_t(pos + 1);
  if (pos + 1 == kFrame) {
    UCSR0B &= uint8_t(~_BV(UDRIE0));
    g_slot = kFree;
  }
}

ISR(USART_RX_vect) {
  const uint8_t b = UDR0;
  const uint8_t head = g_rx_head, next = uint8_t((head + 1) & (kRxSize - 1));
  if (next == g_rx_tail) {  // full: drop (the frame's CRC will fail), and say so
    g_rx_lost = true;
    return;
  }
  g_rx[head] = b;
  g_rx_head = next;
}
