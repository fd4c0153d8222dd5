// The exported solver with the artifact's chain and parameters baked in
// (gjx_solver_config.hpp, written by `gimbal-jax export --target c`): one instance in static
// storage, no heap. Build with core/gjx_{rng,ziggurat,kinematics,fabrik,de,polish,hybrid}.cpp
// and this folder's gjx_solver.cpp (C++17, -ffp-contract=off for NumPy's float32 results).
#pragma once
#include <stdint.h>

#include "core/gjx_hybrid.hpp"

namespace gjx_solver {

// RuntimeSolver.solve (gimbal_jax/runtime/solver.py) in float32: joint angles q (rad,
// always finite and inside the limits) for a target point (m, base frame) from the previous
// solution q_prev (rad; null: zeros); info may be null.
void solve(const float target[3], const float* q_prev, float* q, gjx::SolveInfo* info);
// RuntimeSolver.reset(): back to the artifact's seed (the next solves draw what the NumPy
// runtime's do after its reset()).
void reset();
const gjx::HybridConfig& config();
unsigned joints();

struct SelftestResult {
  unsigned index;        // the vector (gjx_solver_selftest.hpp)
  bool ok;               // status and error as the NumPy runtime's, q within tolerance
  gjx::SolveInfo info;   // this solve's
  uint32_t ticks;        // clock() after - before the solve (0 without a clock)
};
// The artifact's self-test targets solved in order after reset(), each checked against the
// NumPy runtime's result on the same targets (gjx_solver_selftest.hpp: same status; error
// within 1e-5 rad; q within 1e-5 rad where the error is <= tol, else 2e-3 rad, the joint a
// target on the first joint's axis leaves free not compared). report (may be null) gets
// each result; clock (may be null) brackets each solve. Returns the failures; reset() after.
unsigned selftest(void (*report)(const SelftestResult& r, void* ctx), void* ctx,
                  uint32_t (*clock)());

}  // namespace gjx_solver

extern "C" {
void gjx_solver_solve(const float* target, const float* q_prev, float* q, gjx::SolveInfo* info);
void gjx_solver_reset(void);
const gjx::HybridConfig* gjx_solver_get_config(void);
unsigned gjx_solver_check(void);  // selftest(nullptr, nullptr, nullptr)
}
