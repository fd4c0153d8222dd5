// One whole period of the native virtual device in one call: the core's Device over the
// plant twin's two-axis fast path (firmware/virtual.py NativeFirmware.tick, its fast path).
// The Python period makes ~40 calls into NumPy and ctypes per 250 us at 4 kHz; this is the
// same sequence, done here:
//   1. the twin's encoder read (twin/plant.py encoder_reading: components/sensors.py
//      eccentric_shaft eq. (S3), encoder_counts eq. (S1), with the caller's normals), the
//      joint rate and the last period's mean current; for the stabilised controller the
//      gravity torque at the decoded angle (counts_to_angle eq. (S2), gjx_plant_gravity);
//   2. Device::control -> the voltage command (float32);
//   3. the load-side torque (components/drivetrain.py parasitic_torque: the cable spring
//      and the motor's cogging, plus the caller's disturbance torque) and one plant period
//      (gjx_plant_step);
//   4. a second encoder read after the period (no gravity term) and Device::finish.
// Every expression in the Python's operation order, no FMA contraction (HOST_FLAGS):
// tests/test_native_period.py checks it equals the Python period frame for frame, bit for bit.
// Host only: the board reads real sensors.
#include <cmath>

#include "gjx_capi.hpp"
#include "gjx_plant.hpp"

using namespace gjx;
using gjx_plant::N;

extern "C" {

// The twin's sensor and parasitic-torque constants (firmware/native_plant.py TwinConsts,
// field for field).  Flags are 0/1 doubles, each a whole-array test of the Python
// (components/xp.py is_zero: a term is skipped when every joint's constant is 0).
struct GjxTwinConsts {
  double counts_per_rev[N];     // encoder counts per revolution of its shaft
  double noise_counts[N];       // SD of the count noise (counts)
  double eccentricity[N];       // rad, the code wheel's once-per-turn error
  double on_motor[N];           // 1: the encoder reads the motor shaft theta; 0: the load q
  double decode_cpr[N];         // the device's decoding (components/plant_arrays.py
  double decode_reduction[N];   //   EncoderDecoding): angle = (c + 1/2) 2 pi / cpr / reduction
  double cable_stiffness[N];    // N m/rad about the power-on pose
  double cogging_amplitude[N];  // N m at the motor shaft
  double cogging_periods[N];    // cycles per motor turn
  double gear_ratio[N];
  double gravity[3];            // m/s^2 in base axes (the stabilised feed-forward's g)
  double has_eccentricity, noisy, has_cable, has_cogging, parasitic, gravity_ff;
};

size_t gjx_sizeof_twin_consts() { return sizeof(GjxTwinConsts); }

}  // extern "C"

namespace {

constexpr double kTwoPi = 2.0 * 3.14159265358979323846;   // components/sensors.py TWO_PI

// twin/plant.py encoder_reading's counts (normals: N draws, or null without noise)
void read_counts(const GjxTwinConsts& c, const GjxPlantState& s, const double* normals,
                 int32_t* counts) {
  for (int j = 0; j < N; ++j) {
    double shaft = c.on_motor[j] > 0.5 ? s.theta[j] : s.q[j];
    if (c.has_eccentricity > 0.5) shaft = shaft + c.eccentricity[j] * std::sin(shaft);
    double x = shaft * (c.counts_per_rev[j] / kTwoPi);
    if (normals) x = x + c.noise_counts[j] * normals[j];
    counts[j] = static_cast<int32_t>(static_cast<int64_t>(std::floor(x)));
  }
}

}  // namespace

extern "C" {

// One period dt (s) of the device box over the plant: state / info advanced in place
// (info's current_mean on entry: the last period's, what the first read reports), normals
// (2N standard-normal draws: the read before the period, then after it; null: no noise),
// tau_ext (N) N m of disturbance on the load (null: none), v (kMaxJoints) the command the
// core gave.  Frames as host/gjx_capi.cpp's device records into out; returns their length,
// or (size_t)-1 when the plant refuses the step (rigid_every does not divide substeps).
size_t gjx_twin_period(void* box, const GjxPlantParams* p, const GjxTwinConsts* c,
                       GjxPlantState* st, GjxPlantInfo* info, const double* normals,
                       const double* tau_ext, double dt, float* v, uint8_t* out, size_t cap) {
  DeviceBox& b = *static_cast<DeviceBox*>(box);
  b.out = Out{out, cap, 0};
  const double* n0 = (normals && c->noisy > 0.5) ? normals : nullptr;
  const double* n1 = n0 ? normals + N : nullptr;

  Sensors s{};
  read_counts(*c, *st, n0, s.counts);
  for (int j = 0; j < N; ++j) {
    s.rate[j] = static_cast<float>(st->qd[j]);
    s.current[j] = static_cast<float>(info->current_mean[j]);
  }
  if (c->gravity_ff > 0.5) {
    double q[N], tau_g[N];
    for (int j = 0; j < N; ++j)
      q[j] = (static_cast<double>(s.counts[j]) + 0.5) * (kTwoPi / c->decode_cpr[j]) /
             c->decode_reduction[j];
    gjx_plant_gravity(p, q, c->gravity, tau_g);
    for (int j = 0; j < N; ++j) s.tau_grav[j] = static_cast<float>(tau_g[j]);
  }
  for (unsigned j = 0; j < kMaxJoints; ++j) v[j] = 0.0f;
  b.dev.control(s, v);

  double u[N], tau[N];
  for (int j = 0; j < N; ++j) {
    u[j] = static_cast<double>(v[j]);
    double t = 0.0;   // np.zeros, then the terms the config has
    if (c->parasitic > 0.5) {
      if (c->has_cable > 0.5) t = t - c->cable_stiffness[j] * st->q[j];
      if (c->has_cogging > 0.5)
        t = t - c->gear_ratio[j] * c->cogging_amplitude[j] *
                    std::sin(c->cogging_periods[j] * st->theta[j]);
    }
    if (tau_ext) t = t + tau_ext[j];
    tau[j] = t;
  }
  if (gjx_plant_step(p, st, u, tau, dt, info) != 0) return static_cast<size_t>(-1);

  Sensors f{};
  read_counts(*c, *st, n1, f.counts);
  for (int j = 0; j < N; ++j) {
    f.rate[j] = static_cast<float>(st->qd[j]);
    f.current[j] = static_cast<float>(info->current_mean[j]);
  }
  b.dev.finish(f);
  return b.out.len;
}

}  // extern "C"
