// See gjx_polish.hpp; the operations of runtime/polish.py (residual_jacobian, solve_small,
// lm_step, lm_polish) in their order.
#include "gjx_polish.hpp"

#include <math.h>

namespace gjx {
namespace {

inline float clamp(float x, float lo, float hi) { return lo > x ? lo : (hi < x ? hi : x); }

}  // namespace

bool solve_small(uint32_t n, const float* A, const float* b, float* x) {
  if (n == 2) {  // Cramer's rule
    const float a = A[0], bb = A[1], c = A[2], dd = A[3];
    const float det = a * dd - bb * c;
    if (det == 0.0f) return false;
    x[0] = (dd * b[0] - bb * b[1]) / det;
    x[1] = (a * b[1] - c * b[0]) / det;
    return true;
  }
  float M[kMaxJoints][kMaxJoints + 1];
  for (uint32_t i = 0; i < n; ++i) {
    for (uint32_t j = 0; j < n; ++j) M[i][j] = A[i * n + j];
    M[i][n] = b[i];
  }
  for (uint32_t k = 0; k < n; ++k) {
    uint32_t p = k;  // the first row of the largest |M[i][k]|
    for (uint32_t i = k + 1; i < n; ++i)
      if (fabsf(M[i][k]) > fabsf(M[p][k])) p = i;
    for (uint32_t j = 0; j <= n; ++j) { const float s = M[k][j]; M[k][j] = M[p][j]; M[p][j] = s; }
    for (uint32_t i = k + 1; i < n; ++i) {
      if (M[k][k] == 0.0f) return false;
      const float f = M[i][k] / M[k][k];
      for (uint32_t j = k; j <= n; ++j) M[i][j] -= f * M[k][j];
    }
  }
  for (int i = static_cast<int>(n) - 1; i >= 0; --i) {
    float s = 0.0f;  // sum(M[i][j] x[j] for j > i), left to right
    for (uint32_t j = static_cast<uint32_t>(i) + 1; j < n; ++j) s += M[i][j] * x[j];
    if (M[i][i] == 0.0f) return false;
    x[i] = (M[i][n] - s) / M[i][i];
  }
  return true;
}

bool lm_step(const Chain& c, const float t[3], float* q, float* err, float* lam) {
  const uint32_t n = c.n;
  // residual_jacobian: r = LOS - u, col_j = dLOS_j + (dC_j - (u . dC_j) u) / |d|
  Frames f;
  float dcs[kMaxJoints][3], dls[kMaxJoints][3], cols[kMaxJoints][3];
  ray_jacobian(c, q, f, dcs, dls);
  const float d[3] = {t[0] - f.cam[0], t[1] - f.cam[1], t[2] - f.cam[2]};
  const float dist = fmaxf(norm3(d), 1e-30f);
  const float u[3] = {d[0] / dist, d[1] / dist, d[2] / dist};
  const float r[3] = {f.los[0] - u[0], f.los[1] - u[1], f.los[2] - u[2]};
  for (uint32_t j = 0; j < n; ++j) {
    const float* dc = dcs[j];
    const float k = u[0] * dc[0] + u[1] * dc[1] + u[2] * dc[2];
    for (int m = 0; m < 3; ++m) cols[j][m] = dls[j][m] + (dc[m] - k * u[m]) / dist;
  }
  // A = J^T J + lam (diag(J^T J) + 1e-9); g = J^T r
  float A[kMaxJoints * kMaxJoints] = {}, g[kMaxJoints] = {}, delta[kMaxJoints] = {},
        q_new[kMaxJoints] = {};
  for (uint32_t i = 0; i < n; ++i) {
    for (uint32_t j = 0; j < n; ++j)
      A[i * n + j] = cols[i][0] * cols[j][0] + cols[i][1] * cols[j][1] + cols[i][2] * cols[j][2];
    g[i] = cols[i][0] * r[0] + cols[i][1] * r[1] + cols[i][2] * r[2];
  }
  for (uint32_t i = 0; i < n; ++i) A[i * n + i] = A[i * n + i] + *lam * (A[i * n + i] + 1e-9f);
  bool ok = solve_small(n, A, g, delta);
  for (uint32_t i = 0; ok && i < n; ++i) {
    ok = isfinite(delta[i]);
    q_new[i] = clamp(q[i] - delta[i], c.lo[i], c.hi[i]);
    ok = ok && isfinite(q_new[i]);
  }
  float err_new = 0.0f;
  if (ok) {
    err_new = pointing_error(c, q_new, t);
    ok = isfinite(err_new) && err_new < *err;
  }
  if (ok) {
    for (uint32_t i = 0; i < n; ++i) q[i] = q_new[i];
    *err = err_new;
    *lam = *lam * 0.3f;
  } else {
    *lam = *lam * 10.0f;
  }
  *lam = fminf(fmaxf(*lam, 1e-12f), 1e8f);
  return ok;
}

uint32_t lm_polish(const Chain& c, const float t[3], float* q, uint32_t steps, float floor,
                   float tol, float* err) {
  float e = *err < 0.0f ? pointing_error(c, q, t) : *err;
  bool met = e <= tol;
  uint32_t to_tol = met ? 0 : steps;
  float lam = 1e-3f;  // lam0
  for (uint32_t k = 0; k < steps; ++k) {
    if (e <= floor) break;
    lm_step(c, t, q, &e, &lam);
    if (!met && e <= tol) { met = true; to_tol = k + 1; }
  }
  *err = e;
  return to_tol;
}

}  // namespace gjx
