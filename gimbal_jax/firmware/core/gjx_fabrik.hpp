// FABRIK for revolute joints in float32, the twin of gimbal_jax/runtime/fabrik.py
// (Aristidou & Lasenby 2011; paper sec. 2.2.1, Algorithm 1 l.4-12): forward reaching from
// E' = T to the base, then the backward pass with hinge constraints, each joint turned by
// its gain times the least-squares hinge angle and clamped to its limits.
#pragma once
#include <stdint.h>

#include "gjx_kinematics.hpp"

namespace gjx {

// hinge_angle: the angle (rad) about `axis` through `pivot` that best moves the m points
// onto their goals, atan2(sum a . (v_perp x w_perp), sum v_perp . w_perp)
float hinge_angle(const float axis[3], const float pivot[3], const float (*points)[3],
                  const float (*goals)[3], unsigned m);
// fabrik_sweep: one forward + backward reaching iteration on q (n rad, in place)
void fabrik_sweep(const Chain& c, float* q, const float t[3], const float* gain);
// run_fabrik / make_fabrik through protocol.iterate: sweeps from q (in place) while the
// pointing error > tol, at most max_iterations; returns the sweeps run, *err the error of q
uint32_t run_fabrik(const Chain& c, float* q, const float t[3], float tol, const float* gain,
                    uint32_t max_iterations, float* err);

}  // namespace gjx
