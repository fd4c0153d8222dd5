// The board layer's interface: everything the firmware needs from a board, and nothing else.
// board_teensy41.cpp implements it for a Teensy 4.1; another board implements these six
// functions (the core in src/core/ is portable C++17 and knows no hardware).
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "src/gjx_config.hpp"

namespace board {

// Pins, peripherals and the control timer; period_us from gjx_config::kPeriodUs. The timer
// calls on_period() once per period (from its interrupt: keep it short).
void init(uint32_t period_us, void (*on_period)());
// The sensors now: encoder counts, the joint rate from the payload gyro (rad/s, 0 without
// one), motor current (A, 0 when not measured), holding torque (0: not modelled on board).
void read_sensors(gjx::Sensors& s);
// Voltages to the H-bridges (V, signed; clipped to the supply). v = 0 everywhere: motors off.
void write_voltages(const float* v, unsigned n);
// Bytes from the host (USB serial), at most cap; returns the count (0: none waiting).
size_t serial_read(uint8_t* buf, size_t cap);
// A frame to the host. Telemetry may be dropped when the USB buffer is full; other frames
// (ACK, NACK, FAULT, INFO) are always written.
void serial_write(const uint8_t* frame, size_t len, bool telemetry);
// A random, non-zero boot id (the hardware random number generator).
uint32_t boot_id();

}  // namespace board
