// softfd_bridge pin map (Arduino Uno, ATmega328P): the one place the wiring is defined.
// Segment i (0, 1, 2) has a pressurising pump, a depressurising pump (both PWM through a motor
// driver: duty = analogWrite value / 255) and an electric valve (digital).
//
//   segment | inflate pump | deflate pump | valve
//   --------+--------------+--------------+------
//      0    |  D3  (OC2B)  |  D5  (OC0B)  |  D7
//      1    |  D6  (OC0A)  |  D9  (OC1A)  |  D8
//      2    |  D10 (OC1B)  |  D11 (OC2A)  |  D12
//
// Valves: HIGH = open (air flows through the pump), LOW = closed (chamber sealed). The safe state
// (watchdog, start-up, zero command) is every pump at 0 and every valve closed, as in the simulator.
#pragma once
#include <Arduino.h>

static const uint8_t PIN_INFLATE[3] = {3, 6, 10};
static const uint8_t PIN_DEFLATE[3] = {5, 9, 11};
static const uint8_t PIN_VALVE[3] = {7, 8, 12};
static const uint8_t VALVE_OPEN = HIGH;
static const uint8_t VALVE_SAFE = LOW;
