// gimbal_jax device firmware: the portable core (src/core) on a board (hardware.hpp).
// Per control period: read the sensors, run the device (state machine + controller),
// write the voltages, send telemetry. Bytes from the host are handed to the device as
// they arrive. Generated constants: src/gjx_config.hpp (`gimbal-jax firmware`).
#include "hardware.hpp"
#include "src/core/gjx_device.hpp"

// On-board IK (SET_TARGET, docs/protocol.md "On-board IK"): built in when the exported solver
// is in src/ (`gimbal-jax firmware DIR --config CFG --solver ARTIFACT`, or the files of
// `gimbal-jax export --target c` copied there); -DGJX_ONBOARD_IK=0 leaves it out anyway.
// Without it the device does not advertise SET_TARGET and NACKs it unknown.
#ifndef GJX_ONBOARD_IK
#if __has_include("src/gjx_solver.hpp")
#define GJX_ONBOARD_IK 1
#else
#define GJX_ONBOARD_IK 0
#endif
#endif
#if GJX_ONBOARD_IK
#include "src/gjx_solver.hpp"
static uint32_t ik_solve(const float target[3], const float* q_prev, float* q, void*) {
  gjx::SolveInfo info;
  gjx_solver::solve(target, q_prev, q, &info);
  return info.status;
}
static void ik_reset(void*) { gjx_solver::reset(); }
static const gjx::IkSolver g_ik = {ik_solve, ik_reset, nullptr};
#endif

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
#if GJX_ONBOARD_IK
  // the solver is offered only if it reproduces the NumPy runtime on the artifact's
  // self-test targets (gjx_solver_selftest.hpp); a failing build keeps SET_TARGET unknown
  if (gjx_solver::joints() == g_config.n && gjx_solver::selftest(nullptr, nullptr, nullptr) == 0)
    g_device.set_solver(&g_ik);
#endif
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
