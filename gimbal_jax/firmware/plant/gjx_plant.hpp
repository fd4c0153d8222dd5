// The plant twin's two-axis fast path in native code: its constants, state and per-period
// results (firmware/native_plant.py mirrors each struct field for field) and its C ABI.
// plant/gjx_plant.cpp implements it; host/gjx_twin_capi.cpp runs it inside the native
// virtual device's period.  Host only: no board runs a plant.
#pragma once
#include <cstddef>

namespace gjx_plant {
constexpr int N = 2;   // joints of the fast path
}  // namespace gjx_plant

// ------------------------------------------------------------------ parameters / state

extern "C" {

// drive_substep.DriveParams of one joint (SI units as there: ohm, V s/rad, A, N m/A,
// kg m^2, N m, ratio, rad, N m/rad, N m s/rad, N m s/rad, N m, N m, rad/s; decay = e^{-hR/L},
// frac = (1 - e^{-a})/a, the gear-loss split a_rev, b_loss, 1/N) and the supply V.
struct GjxPlantJoint {
    double resistance, back_emf, current_limit, torque_constant, rotor_inertia,
        motor_coulomb, gear_ratio, backlash_width, backlash_stiffness, backlash_damping,
        viscous, coulomb, stribeck, stribeck_velocity, decay, frac, a_rev, b_loss,
        inv_ratio, supply_voltage;
};

// The constants of one control period (firmware/native_plant.py PlantParams, field for field).
struct GjxPlantParams {
    GjxPlantJoint joint[gjx_plant::N];
    double origins[gjx_plant::N][3];   // m, joint origins in the parent frame
    double axes[gjx_plant::N][3];      // unit joint axes
    double com[gjx_plant::N][3];       // m, link COM in the link frame
    double inertia[gjx_plant::N][9];   // kg m^2 about the COM, link frame, row-major
    double mass[gjx_plant::N];         // kg
    double g_base[3];       // m/s^2, gravity in base axes (R_b^T g)
    double smooth;          // friction mode: > 0.5 smooth (tanh), else hard
    double width;           // rad/s, tanh width at the load
    double substeps;        // sub-steps per period
    double rigid_every;     // sub-steps per linearisation group (divides substeps)
};

// PlantState of two joints: q, qd, theta, omega, current, q_lo, theta_lo (2 each), t, t_lo.
struct GjxPlantState {
    double q[gjx_plant::N], qd[gjx_plant::N], theta[gjx_plant::N], omega[gjx_plant::N], current[gjx_plant::N], q_lo[gjx_plant::N], theta_lo[gjx_plant::N];
    double t, t_lo;
};

// StepInfo of one period (per joint): tau_drive N m, work_abs_J, work_pos_J, elec_energy_J,
// elec_energy_pos_J, current_mean A, current_sq_mean A^2, voltage V (saturated),
// voltage_saturated (0/1), current_limited (0/1).
struct GjxPlantInfo {
    double tau_drive[gjx_plant::N], work_abs[gjx_plant::N], work_pos[gjx_plant::N], elec[gjx_plant::N], elec_pos[gjx_plant::N], current_mean[gjx_plant::N],
        current_sq_mean[gjx_plant::N], voltage[gjx_plant::N], voltage_saturated[gjx_plant::N], current_limited[gjx_plant::N];
};

}  // extern "C"

extern "C" {
std::size_t gjx_plant_sizeof_params();
std::size_t gjx_plant_sizeof_state();
std::size_t gjx_plant_sizeof_info();
int gjx_plant_step(const GjxPlantParams* p, GjxPlantState* st, const double* voltage,
                   const double* tau_d, double dt, GjxPlantInfo* info);
void gjx_plant_gravity(const GjxPlantParams* p, const double* q, const double* g, double* tau);
int gjx_plant_run(const GjxPlantParams* p, GjxPlantState* st, const double* voltage,
                  const double* tau_d, double dt, int k, GjxPlantInfo* info);
}  // extern "C"
