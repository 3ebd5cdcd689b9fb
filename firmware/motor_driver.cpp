#include "motor_driver.h"

#include <avr/interrupt.h>
#include <avr/io.h>

#include "atomic.h"
#include "port.h"

namespace motor {
namespace {
// The timer outputs must be the pins the map names.
static_assert(pins::kMotor1Enable.port == 'D' && pins::kMotor1Enable.bit == 6, "OC0A");
static_assert(pins::kMotor2Enable.port == 'D' && pins::kMotor2Enable.bit == 5, "OC0B");

// Phase-correct PWM, TOP 0xFF (mode 1). COM bits select whether the pins follow the timer.
constexpr uint8_t kTimerOff = _BV(WGM00);
constexpr uint8_t kTimerOn = _BV(WGM00) | _BV(COM0A1) | _BV(COM0B1);

volatile int16_t g_pwm1 = 0, g_pwm2 = 0;

// VPROPI: ADC counts (AVcc = 5 V reference, 10 bits) to mA, fixed point Q8.
constexpr float kMilliampPerCount = 5000.0f / 1024.0f / pins::kSenseVoltsPerAmp;
constexpr uint16_t kMaQ8 = uint16_t(kMilliampPerCount * 256.0f + 0.5f);
static_assert(kMilliampPerCount * 1023.0f < 32767.0f, "current must fit int16 mA");
uint16_t g_adc[2] = {0, 0};
uint8_t g_adc_ch = 0xFF;  // channel being converted, 0xFF = none

// Signed compare value for a duty, with error diffusion: the 8-bit value is rounded and
// what the rounding dropped is carried into the next step, so over a few steps the mean
// voltage is what the law asked for. Left alone, one count (87 mV at 22.2 V, 0.24 rad/s of
// steady wheel rate) is below what the torque law corrects and drifts the heading.
// A NaN duty (never expected: the loop limits it) gives 0, not full drive.
// The carried remainder (|r| <= 1/2 count) is kept in 1/254 counts: RAM is scarce.
int8_t g_residual[2] = {0, 0};
volatile bool g_held = false;  // hold_off() until release()
int16_t compare_value(float duty, int8_t& residual) {
  float x = duty * float(pins::kPwmTop) + float(residual) * (1.0f / 254.0f);
  if (x != x) x = 0;
  if (x > float(pins::kPwmTop)) x = float(pins::kPwmTop);
  if (x < -float(pins::kPwmTop)) x = -float(pins::kPwmTop);
  const int16_t q = int16_t(x < 0 ? x - 0.5f : x + 0.5f);
  const float r = (x - float(q)) * 254.0f;  // in [-127, 127]
  residual = int8_t(r < 0 ? r - 0.5f : r + 0.5f);
  return q;
}

void start_conversion(uint8_t ch) {
  g_adc_ch = ch;
  ADMUX = _BV(REFS0) | (ch == 0 ? pins::kMotor1SenseAdc : pins::kMotor2SenseAdc);
  ADCSRA = _BV(ADEN) | _BV(ADSC) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);  // 125 kHz
}
}  // namespace

void init() {
  safe_stop();
  TIMSK0 = 0;  // the core's millis() overflow interrupt: off (Timer0 is ours now)
  TCCR0B = 0;
  TCNT0 = 0;
  TCCR0A = kTimerOff;
  TCCR0B = _BV(CS00);  // no prescaler
  TIFR0 = _BV(TOV0) | _BV(OCF0A) | _BV(OCF0B);
}

// Brake: nSLEEP high with ENABLE low is the DRV8801's slow-decay state (both low-side
// FETs on, the motor windings shorted), so a stopped robot is held back by the back EMF
// instead of coasting. Only boot.cpp's .init3 code (before setup()) leaves nSLEEP low.
void safe_stop() {
  const uint8_t sreg = SREG;
  cli();
  TCCR0A = kTimerOff;  // pins revert to PORTD (low) immediately
  OCR0A = 0;
  OCR0B = 0;
  port::output_low(pins::kMotor1Enable);
  port::output_low(pins::kMotor2Enable);
  port::write(pins::kMotorSleep, true);
  g_pwm1 = 0;
  g_pwm2 = 0;
  g_residual[0] = g_residual[1] = 0;
  SREG = sreg;
}

void drive(float duty1, float duty2) {
  const int16_t q1 = compare_value(duty1, g_residual[0]);
  const int16_t q2 = compare_value(duty2, g_residual[1]);
  const bool fwd1 = q1 >= 0, fwd2 = q2 >= 0;
  const uint8_t c1 = uint8_t(fwd1 ? q1 : -q1), c2 = uint8_t(fwd2 ? q2 : -q2);
  const uint8_t sreg = SREG;
  cli();  // PHASE, compare values and the mirrors change together
  if (g_held) {
    SREG = sreg;
    return;
  }
  port::write(pins::kMotor1Phase, fwd1);
  port::write(pins::kMotor2Phase, fwd2);
  OCR0A = c1;  // double-buffered: takes effect at the next TOP, glitch-free
  OCR0B = c2;
  TCCR0A = kTimerOn;
  port::write(pins::kMotorSleep, true);
  g_pwm1 = q1;
  g_pwm2 = q2;
  SREG = sreg;
}

void hold_off() {
  safe_stop();
  g_held = true;
}

// With interrupts held off: between a plain read and the clear, the nested tick's
// hold_off() for this very step would be cleared unseen.
bool release() { return atomic_take(g_held); }

int16_t pwm1() { return g_pwm1; }
int16_t pwm2() { return g_pwm2; }

void sense_init() {
  DIDR0 = _BV(pins::kMotor1SenseAdc) | _BV(pins::kMotor2SenseAdc);  // analog only
  start_conversion(0);
}

void sense_poll() {
  if (g_adc_ch != 0xFF) {
    if (ADCSRA & _BV(ADSC)) return;  // still converting: keep the old value, try next time
    g_adc[g_adc_ch] = ADC;
  }
  start_conversion(g_adc_ch == 0 ? 1 : 0);
}

int16_t current1_mA() { return int16_t((uint32_t(g_adc[0]) * kMaQ8) >> 8); }
int16_t current2_mA() { return int16_t((uint32_t(g_adc[1]) * kMaQ8) >> 8); }

}  // namespace motor
