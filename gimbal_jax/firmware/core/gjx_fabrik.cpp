// See gjx_fabrik.hpp; the steps of runtime/fabrik.py fabrik_sweep, in its order.
#include "gjx_fabrik.hpp"

#include <math.h>

namespace gjx {
namespace {

constexpr unsigned kMaxPoints = kMaxJoints + 2;  // J_1..J_n, C, E

// min(max(x, lo), hi) as Python evaluates it (a NaN stays NaN)
inline float clamp(float x, float lo, float hi) { return lo > x ? lo : (hi < x ? hi : x); }

// fabrik._points: the points [J_1..J_n, C, E = C + d LOS] and the world axes of q
void points(const Chain& c, const float* q, float d, float pts[][3], float axes[][3]) {
  Frames f;
  forward(c, q, f);
  for (uint32_t i = 0; i < c.n; ++i)
    for (int k = 0; k < 3; ++k) { pts[i][k] = f.pos[i][k]; axes[i][k] = f.axis[i][k]; }
  for (int k = 0; k < 3; ++k) {
    pts[c.n][k] = f.cam[k];
    pts[c.n + 1][k] = f.cam[k] + d * f.los[k];
  }
}

}  // namespace

float hinge_angle(const float axis[3], const float pivot[3], const float (*points)[3],
                  const float (*goals)[3], unsigned m) {
  const float ax = axis[0], ay = axis[1], az = axis[2];
  float s = 0.0f, c = 0.0f;
  for (unsigned j = 0; j < m; ++j) {
    float vx = points[j][0] - pivot[0], vy = points[j][1] - pivot[1], vz = points[j][2] - pivot[2];
    float wx = goals[j][0] - pivot[0], wy = goals[j][1] - pivot[1], wz = goals[j][2] - pivot[2];
    float k = vx * ax + vy * ay + vz * az;  // v_perp = v - (v . a) a
    vx = vx - k * ax; vy = vy - k * ay; vz = vz - k * az;
    k = wx * ax + wy * ay + wz * az;        // w_perp = w - (w . a) a
    wx = wx - k * ax; wy = wy - k * ay; wz = wz - k * az;
    s += (vy * wz - vz * wy) * ax + (vz * wx - vx * wz) * ay + (vx * wy - vy * wx) * az;
    c += vx * wx + vy * wy + vz * wz;
  }
  return atan2f(s, c);
}

void fabrik_sweep(const Chain& c, float* q, const float t[3], const float* gain) {
  const uint32_t n = c.n;
  Frames f;
  forward(c, q, f);
  const float dv[3] = {t[0] - f.cam[0], t[1] - f.cam[1], t[2] - f.cam[2]};
  const float d = norm3(dv);  // the LOS link's length |T - C|
  float pts[kMaxPoints][3], axes[kMaxJoints][3], lengths[kMaxPoints], reached[kMaxPoints][3];
  points(c, q, d, pts, axes);
  for (uint32_t k = 0; k <= n; ++k) {
    const float u[3] = {pts[k + 1][0] - pts[k][0], pts[k + 1][1] - pts[k][1],
                        pts[k + 1][2] - pts[k][2]};
    lengths[k] = norm3(u);
  }
  // 1. forward reaching, end -> base (Alg. 1 l.6-7):
  //    P'_k = P'_{k+1} + L_k (P_k - P'_{k+1}) / |P_k - P'_{k+1}|, P'_{n+1} = T
  for (int k = 0; k < 3; ++k) reached[n + 1][k] = t[k];
  for (int k = static_cast<int>(n); k >= 0; --k) {
    const float* nx = reached[k + 1];
    const float u[3] = {pts[k][0] - nx[0], pts[k][1] - nx[1], pts[k][2] - nx[2]};
    const float scale = lengths[k] / fmaxf(norm3(u), 1e-30f);
    for (int j = 0; j < 3; ++j) reached[k][j] = nx[j] + scale * u[j];
  }
  // 2. backward reaching with the hinge projection, base -> end (Alg. 1 l.9-11)
  for (uint32_t i = 0; i < n; ++i) {
    if (i) points(c, q, d, pts, axes);
    const float delta = hinge_angle(axes[i], pts[i], pts + i + 1, reached + i + 1, n + 1 - i);
    q[i] = clamp(q[i] + gain[i] * delta, c.lo[i], c.hi[i]);
  }
}

uint32_t run_fabrik(const Chain& c, float* q, const float t[3], float tol, const float* gain,
                    uint32_t max_iterations, float* err) {
  float e = pointing_error(c, q, t);  // make_fabrik init: the error of q_prev
  uint32_t it = 0;
  while (it < max_iterations && e > tol) {  // protocol.iterate (a NaN error stops it)
    fabrik_sweep(c, q, t, gain);
    e = pointing_error(c, q, t);
    ++it;
  }
  *err = e;
  return it;
}

}  // namespace gjx
