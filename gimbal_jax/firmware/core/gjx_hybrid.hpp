// The exported hybrid IK solver in float32: FABRIK seed -> DE -> LM polish, the twin of
// gimbal_jax/runtime/hybrid.py (make_hybrid, seeded_population) behind the sanitising and the
// status of gimbal_jax/runtime/solver.py (RuntimeSolver.sanitize, RuntimeSolver.solve):
//   1. FABRIK from q_prev to its tolerance (gjx_fabrik.hpp);
//   2. skipped DE when the objective is the pointing error alone and the seed meets the DE
//      tolerance; else the population seeded (Alg. 1 l.2-3): uniform inside the limits,
//      members 2..1+n_spread N(seed, spread^2) clamped, member 1 q_prev, member 0 the seed;
//   3. DE generations until the best member's error <= the DE tolerance, or the stall rule
//      stops them (de.stall_generations >= 1; gjx_de.hpp stall_update);
//   4. polish_steps LM steps from the best (gjx_polish.hpp), kept if they lower the error.
// Random numbers: NumPy's PCG64 stream of the runtime (gjx_rng.hpp), drawn in the runtime's
// order, so a sequence of solves after reset() draws what RuntimeSolver's does after its
// reset(). No heap: the caller owns the config and the scratch (hybrid_work_bytes).
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "gjx_de.hpp"
#include "gjx_kinematics.hpp"
#include "gjx_rng.hpp"

namespace gjx {

// gimbal_jax/status.py Status
enum SolveStatus : uint8_t { STATUS_OK = 0, STATUS_CLAMPED = 1, STATUS_NOT_CONVERGED = 2,
                             STATUS_SINGULAR = 3, STATUS_UNREACHABLE = 4, STATUS_INVALID = 5 };

constexpr float kPolishFloor = 1e-9f;  // polish.POLISH_FLOOR, rad
constexpr float kFarM = 1e15f;         // solver.FAR_M: farther targets moved along their ray

struct HybridConfig {  // the artifact: chain and solver parameters (solver.py's sections)
  Chain chain;
  float fabrik_tol;                // fabrik.tol, rad
  uint32_t fabrik_iterations;      // fabrik.max_iterations
  float gain[kMaxJoints];          // fabrik.joint_gain
  DeParams de;                     // de.*
  Weights weights;                 // weights.*
  uint32_t n_spread;               // hybrid.n_spread
  float spread;                    // hybrid.spread, rad
  uint32_t polish_steps;           // hybrid.polish_steps
  Pcg64 seed;                      // np.random.default_rng(seed)'s initial PCG64 state
};

struct SolveInfo {  // solver.SolveInfo (error rad; the iterations per stage)
  float error;
  uint32_t status, iterations, fabrik_iterations, generations, polish_steps, evaluations;
};

struct HybridWork {  // the population and one generation's scratch
  float* x;  // (n, P) rad, joint-major
  float* f;  // (P) objective
  float* e;  // (P) rad, pointing error
  DeWork de;
};

constexpr size_t work_align(size_t bytes) { return (bytes + 7u) / 8u * 8u; }
// bytes of scratch for n joints and P members: floats x, f, e, trial, ft, et, fresh;
// uint16 offsets; uint8 cross, j_rand
constexpr size_t hybrid_work_bytes(unsigned n, unsigned pop) {
  return work_align(sizeof(float) * (3u * n * pop + 4u * pop)) +
         work_align(sizeof(uint16_t) * 3u * pop) + work_align(n * pop) + work_align(pop);
}
// the scratch laid out in mem (hybrid_work_bytes(n, pop) bytes, 8-byte aligned)
HybridWork carve_work(void* mem, unsigned n, unsigned pop);

class Hybrid {
 public:
  // called after each DE generation (tests, traces): the population, generation, best
  using Observer = void (*)(const HybridWork& w, uint32_t generation, uint32_t best, void* ctx);

  void init(const HybridConfig& c, const HybridWork& w);  // and reset()
  void reset() { rng = c_->seed; }                        // RuntimeSolver.reset()
  void set_observer(Observer o, void* ctx) { observer_ = o; ctx_ = ctx; }
  // RuntimeSolver.solve: q (n rad) always finite and inside the limits; q_prev (n rad) may be
  // null (zeros). A target that is not three finite numbers is solved 1 m ahead of the first
  // joint and reported INVALID with q = the sanitised q_prev and error pi.
  void solve(const float target[3], const float* q_prev, float* q, SolveInfo* info);
  // RuntimeSolver.sanitize: t, qp (n) from the inputs; returns whether the target was finite
  bool sanitize(const float target[3], const float* q_prev, float t[3], float* qp) const;
  // hybrid.seeded_population into work().x (draws n P uniforms, n n_spread normals)
  void seeded_population(const float* q_prev, const float* q_seed);
  const HybridWork& work() const { return w_; }
  const HybridConfig& config() const { return *c_; }

  Pcg64 rng;  // the solver's generator (RuntimeSolver.rng)

 private:
  const HybridConfig* c_ = nullptr;
  HybridWork w_{};
  Observer observer_ = nullptr;
  void* ctx_ = nullptr;
};

}  // namespace gjx
