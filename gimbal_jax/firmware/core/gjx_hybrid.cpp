// See gjx_hybrid.hpp; the stages of runtime/hybrid.py make_hybrid (init, step, finish) and
// runtime/solver.py RuntimeSolver (sanitize, solve), in their order.
#include "gjx_hybrid.hpp"

#include <math.h>

#include "gjx_fabrik.hpp"
#include "gjx_polish.hpp"

namespace gjx {
namespace {

constexpr float kPi = 3.14159265358979323846f;

inline float clamp(float x, float lo, float hi) { return lo > x ? lo : (hi < x ? hi : x); }

// |v| without overflow for any finite components (solver.py's math.hypot)
float safe_norm3(const float v[3]) {
  const float m = fmaxf(fabsf(v[0]), fmaxf(fabsf(v[1]), fabsf(v[2])));
  if (!(m > 0.0f) || !isfinite(m)) return m;
  const float a = v[0] / m, b = v[1] / m, c = v[2] / m;
  return m * sqrtf(a * a + b * b + c * c);
}

}  // namespace

HybridWork carve_work(void* mem, unsigned n, unsigned pop) {
  float* fl = static_cast<float*>(mem);
  HybridWork w;
  w.x = fl;
  w.f = w.x + n * pop;
  w.e = w.f + pop;
  w.de.trial = w.e + pop;
  w.de.ft = w.de.trial + n * pop;
  w.de.et = w.de.ft + pop;
  w.de.fresh = w.de.et + pop;
  unsigned char* b = static_cast<unsigned char*>(mem) +
                     work_align(sizeof(float) * (3u * n * pop + 4u * pop));
  w.de.offsets = reinterpret_cast<uint16_t*>(b);
  b += work_align(sizeof(uint16_t) * 3u * pop);
  w.de.cross = b;
  w.de.jrand = b + work_align(n * pop);
  return w;
}

void Hybrid::init(const HybridConfig& c, const HybridWork& w) {
  c_ = &c;
  w_ = w;
  reset();
}

bool Hybrid::sanitize(const float target[3], const float* q_prev, float t[3], float* qp) const {
  const Chain& ch = c_->chain;
  const float* o = ch.origin[0];  // the first joint: where "ahead" and "far" are measured
  const bool finite = isfinite(target[0]) && isfinite(target[1]) && isfinite(target[2]);
  if (!finite) {
    t[0] = o[0] + 1.0f; t[1] = o[1]; t[2] = o[2];
  } else {
    const float d[3] = {target[0] - o[0], target[1] - o[1], target[2] - o[2]};
    const float r = safe_norm3(d);
    const float s = r > kFarM ? kFarM / r : 1.0f;  // keep squares finite (FAR_M)
    for (int k = 0; k < 3; ++k) t[k] = r > kFarM ? o[k] + s * d[k] : target[k];
  }
  for (uint32_t i = 0; i < ch.n; ++i) {
    const float v = q_prev && isfinite(q_prev[i]) ? q_prev[i] : 0.0f;
    qp[i] = clamp(v, ch.lo[i], ch.hi[i]);
  }
  return finite;
}

void Hybrid::seeded_population(const float* q_prev, const float* q_seed) {
  const Chain& ch = c_->chain;
  const unsigned n = ch.n, pop = c_->de.pop;
  float* x = w_.x;
  // de.random_population: lo + rng.random((n, P)) (hi - lo), member 0 q_prev
  for (unsigned j = 0; j < n; ++j)
    for (unsigned i = 0; i < pop; ++i)
      x[j * pop + i] = ch.lo[j] + static_cast<float>(rng.next_double()) * (ch.hi[j] - ch.lo[j]);
  // members 2 .. 1 + n_spread: clip(seed + spread z, lo, hi), z = standard_normal((n, k))
  for (unsigned j = 0; j < n; ++j)
    for (unsigned k = 0; k < c_->n_spread; ++k) {
      const float z = static_cast<float>(rng.standard_normal());
      const float v = q_seed[j] + c_->spread * z;
      x[j * pop + 2 + k] = v < ch.lo[j] ? ch.lo[j] : (v > ch.hi[j] ? ch.hi[j] : v);
    }
  for (unsigned j = 0; j < n; ++j) {
    x[j * pop + 1] = q_prev[j];
    x[j * pop] = q_seed[j];
  }
}

void Hybrid::solve(const float target[3], const float* q_prev, float* q, SolveInfo* info) {
  const HybridConfig& c = *c_;
  const Chain& ch = c.chain;
  const unsigned n = ch.n, pop = c.de.pop;
  const float tol = c.de.tol;
  float t[3], qp[kMaxJoints], seed[kMaxJoints], best[kMaxJoints];
  const bool finite = sanitize(target, q_prev, t, qp);
  // 1. FABRIK from q_prev through its protocol: init, then its step to tolerance
  for (unsigned j = 0; j < n; ++j) seed[j] = qp[j];
  float seed_error;
  const uint32_t f_it = run_fabrik(ch, seed, t, c.fabrik_tol, c.gain, c.fabrik_iterations,
                                   &seed_error);
  float err = seed_error;
  uint32_t gens = 0;
  bool de_ran = false;
  for (unsigned j = 0; j < n; ++j) best[j] = seed[j];
  if (!(c.weights.pure && seed_error <= tol)) {  // else DE would stop at generation 0
    // 2. the DE population around the seed (Alg. 1 l.2-3), evaluated (de.make_de init)
    de_ran = true;
    seeded_population(qp, seed);
    float m[kMaxJoints];
    for (unsigned i = 0; i < pop; ++i) {
      for (unsigned j = 0; j < n; ++j) m[j] = w_.x[j * pop + i];
      w_.f[i] = objective(ch, c.weights, m, t, qp, &w_.e[i]);
    }
    uint32_t b = argmin(w_.f, pop);
    // 3. DE generations while the best member's error > tol and, with the stall rule on,
    // fewer than k generations have gone without improving it (protocol.iterate)
    const uint32_t k = c.de.stall_generations;
    float ref = w_.e[b];
    uint32_t stalled = 0;
    while (gens < c.de.generations && w_.e[b] > tol && !(k && stalled >= k)) {
      de_draw(ch, c.de, rng, w_.de);
      b = de_generation(ch, c.weights, c.de, w_.x, w_.f, w_.e, b, t, qp, w_.de);
      ++gens;
      if (k) stall_update(&ref, &stalled, w_.e[b], c.de.stall_tol);
      if (observer_) observer_(w_, gens, b, ctx_);
    }
    for (unsigned j = 0; j < n; ++j) best[j] = w_.x[j * pop + b];
    err = w_.e[b];
  }
  uint32_t evals = f_it * (n + 1) + (de_ran ? pop * (gens + 1) : 0);
  uint32_t p_it = 0;
  if (c.polish_steps) {  // 4. the LM polish from the DE best (or the seed, its error known)
    float qpol[kMaxJoints];
    for (unsigned j = 0; j < n; ++j) qpol[j] = best[j];
    float err_p = de_ran ? -1.0f : seed_error;
    const uint32_t to_tol = lm_polish(ch, t, qpol, c.polish_steps, kPolishFloor, tol, &err_p);
    p_it = err <= tol ? 0 : to_tol;
    if (err_p < err) {
      for (unsigned j = 0; j < n; ++j) best[j] = qpol[j];
      err = err_p;
    }
    evals += c.polish_steps * (n + 1);
  }
  // solver.py solve's finish: clamp, status, invalid lanes
  bool ok_q = isfinite(err);
  for (unsigned j = 0; j < n; ++j) ok_q = ok_q && isfinite(best[j]);
  uint32_t status;
  if (finite && ok_q) {
    bool at_limit = false;
    for (unsigned j = 0; j < n; ++j) {
      q[j] = clamp(best[j], ch.lo[j], ch.hi[j]);
      at_limit = at_limit || q[j] <= ch.lo[j] + 1e-6f || q[j] >= ch.hi[j] - 1e-6f;
    }
    status = err <= tol ? STATUS_OK : (at_limit ? STATUS_CLAMPED : STATUS_NOT_CONVERGED);
  } else {
    for (unsigned j = 0; j < n; ++j) q[j] = qp[j];
    err = kPi;
    status = STATUS_INVALID;
  }
  if (info) *info = SolveInfo{err, status, f_it + gens + p_it, f_it, gens, p_it, evals};
}

}  // namespace gjx
