// Levenberg-Marquardt polish in float32, the twin of gimbal_jax/runtime/polish.py:
// residual r(q) = LOS(q) - (T - C(q)) / |T - C(q)|, the analytic Jacobian
// dr/dq_j = w_j x LOS + (I - u u^T)(w_j x (C - P_j)) / |d|, the step
// (J^T J + lam (diag(J^T J) + 1e-9 I)) delta = -J^T r clamped to the limits, accepted if the
// pointing error falls (lam x 0.3), else rejected (lam x 10), lam kept in [1e-12, 1e8].
#pragma once
#include <stdint.h>

#include "gjx_kinematics.hpp"

namespace gjx {

// solve_small: x with A x = b (n <= kMaxJoints; A row-major n x n): Cramer's rule for n = 2,
// else Gaussian elimination with partial pivoting. False where Python's division by zero
// raises (a zero determinant or pivot).
bool solve_small(uint32_t n, const float* A, const float* b, float* x);
// lm_step: one damped Gauss-Newton step from q (n rad, in place) with error *err and damping
// *lam (both updated); returns whether it was accepted
bool lm_step(const Chain& c, const float t[3], float* q, float* err, float* lam);
// lm_polish: at most `steps` steps from q (in place; fewer once the error <= floor); *err in:
// the error of q if the caller has it (a negative value: compute it), out: the final error.
// Returns the steps until the error first fell to tol: 0 when it already was, `steps` when
// it never did (polish.lm_polish's third result).
uint32_t lm_polish(const Chain& c, const float t[3], float* q, uint32_t steps, float floor,
                   float tol, float* err);

}  // namespace gjx
