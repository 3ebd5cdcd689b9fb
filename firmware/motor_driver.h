// Two DRV8801 drivers: ENABLE = Timer0 PWM (OC0A motor 1, OC0B motor 2), PHASE = sign,
// one shared nSLEEP; VPROPI current magnitude on A0/A1 (pins.h).
#pragma once
#include <stdint.h>

namespace motor {

// Timer0: phase-correct 8-bit PWM, no prescaler, 16 MHz / 510 = 31.37 kHz. Takes Timer0
// from the Arduino core (its overflow interrupt for millis() is switched off). Leaves the
// motors stopped and braking (safe_stop).
void init();

// Motors stopped now, braking: compare values 0, outputs disconnected from the timer (the
// ENABLE pins go low at once instead of at the next PWM TOP), drivers awake (nSLEEP high):
// ENABLE low + nSLEEP high is the DRV8801's low-side slow-decay (brake) state. Safe to
// call from any context. Only boot.cpp (before setup()) puts the drivers to sleep (coast).
void safe_stop();

// Signed duty fractions (ControlLoop's LoopOutput::duty, already limited to +-pwm):
// |duty| * 255 on ENABLE, sign on PHASE (high = positive = forward), drivers awake.
void drive(float duty1, float duty2);

// For an ISR that finds the control step hung (time_base.cpp): stopped as by safe_stop(),
// and drive() refused until release(), so that the step, should it end after all, cannot
// set the duty it computed from counts two periods old.
void hold_off();
// Ends hold_off(); true if it was on. Called at the start of each control step.
bool release();

// Signed compare values last applied (-255..255), for telemetry.
int16_t pwm1();
int16_t pwm2();

// Current sensing without waiting for the ADC (one conversion is 104 us): call at the
// start and at the end of every control step; each call collects the conversion started
// by the previous call (if finished) and starts the other channel.
void sense_poll();
void sense_init();
int16_t current1_mA();  // magnitude only (VPROPI has no sign)
int16_t current2_mA();

}  // namespace motor
