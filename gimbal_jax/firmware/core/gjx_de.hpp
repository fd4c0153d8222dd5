// Differential evolution in float32, the twin of gimbal_jax/runtime/de.py (Storn & Price
// 1997; paper sec. 2.2.2, Algorithm 1 l.13-22) and of the bound rules of
// gimbal_jax/components/bounds.py. Strategies (names.DE_STRATEGIES order):
//   rand1bin  v = x_r1 + F (x_r2 - x_r3);  best1bin  v = x_best + F (x_r1 - x_r2);
//   current_to_best1bin  v = x_i + F (x_best - x_i) + F (x_r1 - x_r2);
// binomial crossover (u_j = v_j if rand <= CR or j = j_rand), out-of-bounds components by
// the named rule, greedy selection f(u) <= f(x). The population is joint-major, x[j * P + i].
// One generation takes one (4 + 2n, P) block of uniforms, row by row (runtime/de.py
// _donors_and_crossover): rows 0-2 the donor offsets, 3 j_rand, 4..4+n crossover, the rest
// the bound rule; the integer decisions are made on the double uniforms, as NumPy makes them.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "gjx_kinematics.hpp"
#include "gjx_rng.hpp"

namespace gjx {

enum Strategy : uint8_t { RAND1BIN = 0, BEST1BIN = 1, CURRENT_TO_BEST1BIN = 2 };
enum BoundRule : uint8_t { BOUND_REINIT = 0, BOUND_REFLECT = 1, BOUND_MIDPOINT = 2,
                           BOUND_CLIP = 3 };

struct Weights {  // de.Objective's weights (the artifact's solver.weights), float32
  float motion, smooth, limit, margin, roll;  // margin rad; roll used for n >= 3 only
  float inertia[kMaxJoints];
  uint8_t pure;  // all weights 0: f = e, the paper's objective
};

// de.Objective: f = e + w_motion sum I_i dq_i^2 + w_smooth max dq_i^2
//   + w_limit sum relu(m0 - margin_i)^2 (+ w_roll |roll| for n >= 3), dq = q - q_prev;
// returns f, *e the pointing error (rad) of q
float objective(const Chain& c, const Weights& w, const float* q, const float t[3],
                const float* q_prev, float* e);
// Objective.roll_error: the image's signed roll (rad) about the LOS against the base +z
float roll_error(const Chain& c, const float* q);

struct DeParams {
  uint32_t pop, generations;
  float F, tol;      // tol rad: DE stops once the best member's error <= tol
  double CR;         // compared with the double uniforms
  uint8_t strategy, bound_rule;
  uint32_t stall_generations;  // the stall rule's k (0: off)
  float stall_tol;             // rad, its least improvement
};

// The stall rule of gimbal_jax/components/stall.py: after a generation whose best error is
// `error` (rad), the reference error *ref moves to it if it improved on *ref by more than
// tol (rad) and *count (generations without such an improvement) restarts at 0, else
// *count grows by one; DE stops once *count >= stall_generations (k >= 1).
inline void stall_update(float* ref, uint32_t* count, float error, float tol) {
  if (error < *ref - tol) {
    *ref = error;
    *count = 0;
  } else {
    *count += 1;
  }
}

struct DeWork {  // one generation's draws and trials (caller-owned; hybrid_work carves it)
  float* trial;       // (n, P) trial vectors
  float* ft;          // (P) their objective
  float* et;          // (P) their pointing error
  float* fresh;       // (n, P) the reinit rule's fresh values lo + u (hi - lo)
  uint16_t* offsets;  // (3, P) donor offsets o_1..o_3, then the donors r = (i + o) mod P
  uint8_t* cross;     // (n, P) crossover mask
  uint8_t* jrand;     // (P) j_rand
};

// _donors_and_crossover, one uniform at a time: u the block's (row, i) entry
void de_take_uniform(const Chain& c, const DeParams& p, DeWork& w, unsigned row, unsigned i,
                     double u);
// the block's donors and masks once every row is in (o_2 skips o_1, o_3 skips both)
void de_finish_draws(const DeParams& p, DeWork& w);
// rng.random((4 + 2n, P)): one generation's block drawn into w
void de_draw(const Chain& c, const DeParams& p, Pcg64& rng, DeWork& w);
// _generation: mutation, crossover, bounds, greedy selection on (x, f, e) in place, b the
// best member; returns the new best (argmin f, its first index)
uint32_t de_generation(const Chain& c, const Weights& wt, const DeParams& p, float* x, float* f,
                       float* e, uint32_t b, const float t[3], const float* q_prev, DeWork& w);
// argmin f over the P members (its first index, as np.argmin)
uint32_t argmin(const float* f, uint32_t pop);

}  // namespace gjx
