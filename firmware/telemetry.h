// The UART to the host (USB-serial chip): 500,000 baud, U2X, 8N1, interrupt driven.
//
// TX: one frame slot. The control step fills a Telemetry directly into it (no copy, no
// 116-byte struct on the ISR stack) and commits it; loop() adds the CRC, COBS-encodes it
// in place and starts sending. The slot is free again when the last byte has gone: 120
// bytes take 2.4 ms, well within even the 5 ms period. Moving the CRC and COBS work out
// of the step keeps ~5,000 cycles off the control step.
// RX: a small ring filled by the RX ISR, drained by loop() into the frame decoder.
#pragma once
#include <dwt/link.h>
#include <stdint.h>

namespace telemetry {

void init();

// The slot to fill this step, or nullptr while the previous frame is still queued or being
// sent (the caller skips the frame and reports kFaultTxOverflow in the next one).
dwt::link::Telemetry* acquire();
void commit();  // the acquired frame is complete

void task();  // loop(): encode and start sending a committed frame

// Next received byte; false if none. For loop() only. A byte lost to a full ring breaks
// its frame, which the decoder then refuses (bad CRC): it is counted there.
bool receive(uint8_t& byte);
// Whether a byte was lost to a full ring since the last call. A whole frame can be lost
// that way (a Stop behind a burst) without any refusal to show for it.
bool take_rx_lost();

// Nothing for loop() to do here: no received byte waiting, no committed frame to encode.
// Interrupts off (loop() checks it before sleeping).
bool idle();

}  // namespace telemetry
