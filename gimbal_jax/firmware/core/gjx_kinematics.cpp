// See gjx_kinematics.hpp; each step names the Python it computes.
#include "gjx_kinematics.hpp"

#include <math.h>

namespace gjx {
namespace {

// kinematics.rotation: R = c I + s [a]x + (1 - c) a a^T, row-major
void rotation(const float a[3], float q, float R[9]) {
  const float c = cosf(q), s = sinf(q), C = 1.0f - c;
  const float x = a[0], y = a[1], z = a[2];
  R[0] = c + x * x * C;     R[1] = x * y * C - z * s; R[2] = x * z * C + y * s;
  R[3] = y * x * C + z * s; R[4] = c + y * y * C;     R[5] = y * z * C - x * s;
  R[6] = z * x * C - y * s; R[7] = z * y * C + x * s; R[8] = c + z * z * C;
}

void mv(const float R[9], const float v[3], float out[3]) {  // R @ v
  out[0] = R[0] * v[0] + R[1] * v[1] + R[2] * v[2];
  out[1] = R[3] * v[0] + R[4] * v[1] + R[5] * v[2];
  out[2] = R[6] * v[0] + R[7] * v[1] + R[8] * v[2];
}

void mm(const float A[9], const float B[9], float out[9]) {  // A @ B
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      out[3 * i + j] = A[3 * i] * B[j] + A[3 * i + 1] * B[3 + j] + A[3 * i + 2] * B[6 + j];
}

void cross(const float a[3], const float b[3], float out[3]) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

// T = prod_i Trans(o_i) Rot(a_i, q_i): p <- p + R o_i, w_i = R a_i, R <- R Rot(a_i, q_i),
// from R = I, p = 0 (joint 0 is taken as R = Rot(a_0, q_0), p = o_0: the same numbers, as
// products with the identity are exact); the joint frames into f where it is not null
void chain_pass(const Chain& c, const float* q, float R[9], float p[3], Frames* f) {
  float t[3], Ri[9], RR[9];
  rotation(c.axis[0], q[0], R);
  for (int k = 0; k < 3; ++k) p[k] = c.origin[0][k];
  if (f)
    for (int k = 0; k < 3; ++k) { f->pos[0][k] = p[k]; f->axis[0][k] = c.axis[0][k]; }
  for (uint32_t i = 1; i < c.n; ++i) {
    mv(R, c.origin[i], t);
    for (int k = 0; k < 3; ++k) p[k] += t[k];
    if (f) {
      mv(R, c.axis[i], f->axis[i]);
      for (int k = 0; k < 3; ++k) f->pos[i][k] = p[k];
    }
    rotation(c.axis[i], q[i], Ri);
    mm(R, Ri, RR);
    for (int k = 0; k < 9; ++k) R[k] = RR[k];
  }
}

}  // namespace

void forward(const Chain& c, const float* q, Frames& f) {
  float R[9], p[3], t[3];
  chain_pass(c, q, R, p, &f);
  mv(R, c.cam, t);  // camera = p + R c; LOS = R l; up = R u
  for (int k = 0; k < 3; ++k) f.cam[k] = p[k] + t[k];
  mv(R, c.los, f.los);
  mv(R, c.up, f.up);
}

void camera_ray(const Chain& c, const float* q, float cam[3], float los[3]) {
  float R[9], p[3], t[3];
  chain_pass(c, q, R, p, nullptr);
  mv(R, c.cam, t);
  for (int k = 0; k < 3; ++k) cam[k] = p[k] + t[k];
  mv(R, c.los, los);
}

float angle3(const float a[3], const float b[3]) {
  float cr[3];
  cross(a, b, cr);
  return atan2f(norm3(cr), a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
}

float pointing_error(const Chain& c, const float* q, const float t[3]) {
  float cam[3], los[3];
  camera_ray(c, q, cam, los);
  const float d[3] = {t[0] - cam[0], t[1] - cam[1], t[2] - cam[2]};
  return angle3(los, d);
}

void ray_jacobian(const Chain& c, const float* q, Frames& f, float dcam[][3], float dlos[][3]) {
  forward(c, q, f);
  for (uint32_t j = 0; j < c.n; ++j) {
    const float arm[3] = {f.cam[0] - f.pos[j][0], f.cam[1] - f.pos[j][1],
                          f.cam[2] - f.pos[j][2]};
    cross(f.axis[j], arm, dcam[j]);   // w_j x (C - P_j)
    cross(f.axis[j], f.los, dlos[j]);  // w_j x LOS
  }
}

float norm3(const float v[3]) { return sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

}  // namespace gjx
