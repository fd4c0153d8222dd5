// gimbal_jax device firmware: the portable core (src/core) on a board (hardware.hpp).
// Per control period: read the sensors, run the device (state machine + controller),
// write the voltages, send telemetry. Bytes from the host are handed to the device as
// they arrive. Generated constants: src/gjx_config.hpp (`gimbal-jax firmware`).
#include "hardware.hpp"
#include "src/core/gjx_device.hpp"

static gjx::DeviceConfig g_config;
static gjx::Device g_device;
static volatile uint32_t g_periods = 0;  // periods the timer has started
static uint32_t g_done = 0;              // periods the loop has run
static bool g_running = false;           // a period's control ran and awaits its telemetry

static void on_period() { g_periods = g_periods + 1; }

static void emit(const uint8_t* frame, size_t len, bool telemetry, void*) {
  board::serial_write(frame, len, telemetry);
}

void setup() {
  gjx_config::make_config(g_config);
  float zero[gjx::kMaxJoints] = {0};
  board::init(g_config.period_us, on_period);
  board::write_voltages(zero, g_config.n);  // motors off before anything else
  gjx::Sensors s;
  board::read_sensors(s);
  g_device.boot(g_config, board::boot_id(), s, emit, nullptr);
}

void loop() {
  uint8_t buf[256];
  size_t k;
  while ((k = board::serial_read(buf, sizeof buf)) > 0) g_device.receive(buf, k);
  const uint32_t started = g_periods;
  if (started == g_done) return;
  const uint32_t missed = started - g_done - 1;  // periods the loop was too late for
  if (missed) {  // close the late period, skip the missed ones (FLAG_OVERRUN)
    if (g_running) {
      gjx::Sensors late;
      board::read_sensors(late);
      g_device.finish(late);
      g_running = false;
    }
    g_device.skip(missed);
  }
  g_done = started;
  gjx::Sensors s;
  float v[gjx::kMaxJoints];
  board::read_sensors(s);
  // The reading at the start of this period closes the last one (its TELEMETRY: the clock
  // one period on, these readings, last period's voltages; as hil/device.py reports the
  // plant after its step) and feeds this one's controller.
  if (g_running) g_device.finish(s);
  g_device.control(s, v);
  board::write_voltages(v, g_config.n);
  g_running = true;
}
