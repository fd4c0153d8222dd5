// Teensy 4.1 board layer (hardware.hpp): hardware quadrature decoders, PWM + direction to the
// H-bridges, an ADXRS290-class gyro over SPI, USB serial, IntervalTimer for the period.
// NOT compiled in this repository's tests (it needs Teensyduino's core and libraries): keep
// it thin; everything it calls into (src/core) is tested on the host and on an emulated M7.
// Pin map: README.md ("Wiring"); change it here and there together.
#include <Arduino.h>
#include <Entropy.h>
#include <IntervalTimer.h>
#include <QuadEncoder.h>
#include <SPI.h>
#include <math.h>

#include "hardware.hpp"

namespace {

// ------------------------------------------------------------------ pins (README "Wiring")
// Quadrature decoder channel k (1..4) per joint: phase A / B pins (any of 0-5, 7, 30, 31, 33)
QuadEncoder g_enc[] = {QuadEncoder(1, 0, 1, 0), QuadEncoder(2, 2, 3, 0),
                       QuadEncoder(3, 4, 5, 0)};
constexpr unsigned kEncoders = sizeof(g_enc) / sizeof(g_enc[0]);
constexpr uint8_t kPwmPin[] = {6, 9, 22};      // FlexPWM pins, one per joint
constexpr uint8_t kDirPin[] = {24, 25, 26};    // H-bridge direction
constexpr uint8_t kEnablePin = 28;             // H-bridge enable (all joints): low = off
constexpr uint8_t kCurrentPin[] = {A0, A1, A2};  // current-sense amplifier outputs
constexpr float kCurrentAPerV = 0.0f;          // A per volt of the sense output; 0: unmeasured
constexpr float kCurrentZeroV = 1.65f;         // sense output at 0 A
constexpr uint8_t kGyroCs = 10;                // SPI: 11 MOSI, 12 MISO, 13 SCK
constexpr uint32_t kPwmHz = 20000;
constexpr int kPwmBits = 12;

// ADXRS290-class pitch/roll gyro (check against your part's data sheet): registers
constexpr uint8_t kGyroPowerCtl = 0x10, kGyroDataX = 0x08;
constexpr float kGyroRadPerLsb = (1.0f / 200.0f) * 3.14159265f / 180.0f;  // 200 LSB per deg/s
// joint rate from the gyro axes (gimbal on a fixed base, README "Gyro"): joint 0 (azimuth)
// = sign0 * w_x / cos(elevation), joint 1 (elevation) = sign1 * w_y
constexpr float kGyroSign[] = {1.0f, 1.0f};
const SPISettings kGyroSpi(4000000, MSBFIRST, SPI_MODE3);

uint32_t g_telemetry_dropped = 0;

void gyro_write(uint8_t reg, uint8_t value) {
  SPI.beginTransaction(kGyroSpi);
  digitalWriteFast(kGyroCs, LOW);
  SPI.transfer(reg & 0x7F);
  SPI.transfer(value);
  digitalWriteFast(kGyroCs, HIGH);
  SPI.endTransaction();
}

void gyro_read_xy(float* wx, float* wy) {
  uint8_t b[4];
  SPI.beginTransaction(kGyroSpi);
  digitalWriteFast(kGyroCs, LOW);
  SPI.transfer(0x80 | kGyroDataX);  // read, auto-increment X_L, X_H, Y_L, Y_H
  for (int i = 0; i < 4; ++i) b[i] = SPI.transfer(0);
  digitalWriteFast(kGyroCs, HIGH);
  SPI.endTransaction();
  *wx = static_cast<int16_t>(b[0] | (b[1] << 8)) * kGyroRadPerLsb;
  *wy = static_cast<int16_t>(b[2] | (b[3] << 8)) * kGyroRadPerLsb;
}

gjx::DeviceConfig g_cfg;  // for the decoding of counts (elevation angle of the projection)

}  // namespace

namespace board {

void init(uint32_t period_us, void (*on_period)()) {
  gjx_config::make_config(g_cfg);
  pinMode(kEnablePin, OUTPUT);
  digitalWriteFast(kEnablePin, LOW);
  analogWriteResolution(kPwmBits);
  for (unsigned j = 0; j < gjx_config::kJoints && j < kEncoders; ++j) {
    pinMode(kDirPin[j], OUTPUT);
    analogWriteFrequency(kPwmPin[j], kPwmHz);
    analogWrite(kPwmPin[j], 0);
    g_enc[j].setInitConfig();
    g_enc[j].init();
  }
  Serial.begin(gjx_config::kSerialBaud);  // USB: the baud rate is ignored
  if (g_cfg.has_gyro) {
    pinMode(kGyroCs, OUTPUT);
    digitalWriteFast(kGyroCs, HIGH);
    SPI.begin();
    gyro_write(kGyroPowerCtl, 0x03);  // measurement mode, temperature on
    delay(100);                       // the gyro's start-up time
  }
  Entropy.Initialize();
  static IntervalTimer timer;
  timer.priority(32);
  timer.begin(on_period, period_us);
}

void read_sensors(gjx::Sensors& s) {
  s = gjx::Sensors{};
  for (unsigned j = 0; j < gjx_config::kJoints && j < kEncoders; ++j) {
    s.counts[j] = g_enc[j].getPosition();
    if (kCurrentAPerV != 0.0f)
      s.current[j] = (analogRead(kCurrentPin[j]) * (3.3f / 1023.0f) - kCurrentZeroV) *
                     kCurrentAPerV;
  }
  if (g_cfg.has_gyro && gjx_config::kJoints >= 2) {
    float wx, wy;
    gyro_read_xy(&wx, &wy);
    const float el = (s.counts[1] + 0.5f) * 6.2831853f / g_cfg.counts_per_rev[1] /
                     g_cfg.reduction[1];
    const float c = cosf(el);
    s.rate[0] = kGyroSign[0] * wx / (fabsf(c) > 0.2f ? c : (c < 0 ? -0.2f : 0.2f));
    s.rate[1] = kGyroSign[1] * wy;
  }
}

void write_voltages(const float* v, unsigned n) {
  bool any = false;
  const int full = (1 << kPwmBits) - 1;
  for (unsigned j = 0; j < n && j < kEncoders; ++j) {
    float duty = v[j] / gjx_config::kSupplyV[j];
    digitalWriteFast(kDirPin[j], duty < 0.0f ? HIGH : LOW);
    duty = fabsf(duty);
    if (duty > 1.0f) duty = 1.0f;
    const int counts = static_cast<int>(duty * full + 0.5f);
    analogWrite(kPwmPin[j], counts);
    any = any || counts > 0;
  }
  digitalWriteFast(kEnablePin, any ? HIGH : LOW);
}

size_t serial_read(uint8_t* buf, size_t cap) {
  const int a = Serial.available();
  if (a <= 0) return 0;
  const size_t k = static_cast<size_t>(a) < cap ? static_cast<size_t>(a) : cap;
  return Serial.readBytes(reinterpret_cast<char*>(buf), k);
}

void serial_write(const uint8_t* frame, size_t len, bool telemetry) {
  if (telemetry && Serial.availableForWrite() < static_cast<int>(len)) {
    ++g_telemetry_dropped;  // a host that does not read: drop telemetry, never responses
    return;
  }
  Serial.write(frame, len);
  if (telemetry) Serial.send_now();
}

uint32_t boot_id() {
  uint32_t id = Entropy.random() ^ ARM_DWT_CYCCNT;
  return id ? id : 1;
}

}  // namespace board
