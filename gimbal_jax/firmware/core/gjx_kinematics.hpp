// Forward kinematics of the exported chain in float32, the twin of
// gimbal_jax/runtime/kinematics.py (forward, FastChain.joint_frames / ray_jacobian /
// error, angle3): T = prod_i Trans(o_i) Rot(a_i, q_i), Rodrigues rotations, the pointing
// error atan2(|l x d|, l . d), d = T - C. One straightforward pass per configuration (the
// Python's closed forms are the same equations, expanded).
#pragma once
#include <stdint.h>

#include "gjx_joints.hpp"

namespace gjx {

struct Chain {  // the artifact's chain_* arrays (runtime/artifact.py CHAIN_KEYS), float32
  uint32_t n;                                  // joints
  float origin[kMaxJoints][3];                 // m, joint i's origin in joint i-1's frame
  float axis[kMaxJoints][3];                   // unit, joint i's axis in its own frame
  float lo[kMaxJoints], hi[kMaxJoints];        // rad, the joint limits
  float cam[3], los[3], up[3];                 // camera origin (m), LOS and up in the last frame
};

struct Frames {  // FastChain.joint_frames (+ the camera's up), base frame
  float pos[kMaxJoints][3];   // P_i, joint i's origin
  float axis[kMaxJoints][3];  // w_i = R_1...R_{i-1} a_i, joint i's world axis
  float cam[3], los[3], up[3];
};

// forward(chain, q): positions, world axes, camera centre, LOS and up for q (n rad)
void forward(const Chain& c, const float* q, Frames& f);
// FastChain.ray: the camera centre and LOS of q (what the pointing error needs)
void camera_ray(const Chain& c, const float* q, float cam[3], float los[3]);
// angle3(a, b) = atan2(|a x b|, a . b), rad
float angle3(const float a[3], const float b[3]);
// FastChain.error: the pointing error (rad) of q for the target t (m)
float pointing_error(const Chain& c, const float* q, const float t[3]);
// FastChain.ray_jacobian: dC/dq_j = w_j x (C - P_j), dLOS/dq_j = w_j x LOS (3 per joint)
void ray_jacobian(const Chain& c, const float* q, Frames& f, float dcam[][3], float dlos[][3]);
// |v|; the solver keeps components below 1e15 (sanitize), so squares cannot overflow
float norm3(const float v[3]);

}  // namespace gjx
