// C ABI of the exported solver's stages for the host (ctypes: gimbal_jax/firmware/
// native_solver.py, tests/test_export_c.py): every stage on a caller-given HybridConfig,
// the generator on a caller-given state. Callers allocate every object; nothing here
// allocates.
#include <string.h>

#include <new>

#include "gjx_de.hpp"
#include "gjx_fabrik.hpp"
#include "gjx_hybrid.hpp"
#include "gjx_kinematics.hpp"
#include "gjx_polish.hpp"
#include "gjx_rng.hpp"

using namespace gjx;

namespace {

struct HybridBox {  // a solver, its scratch, and a trace of its generations
  Hybrid h;
  float* trace = nullptr;       // (capacity, n, P): the population after each generation
  uint32_t capacity = 0, generations = 0;
};

void record(const HybridWork& w, uint32_t gen, uint32_t, void* ctx) {
  HybridBox& b = *static_cast<HybridBox*>(ctx);
  const HybridConfig& c = b.h.config();
  const size_t m = static_cast<size_t>(c.chain.n) * c.de.pop;
  if (gen <= b.capacity) memcpy(b.trace + (gen - 1) * m, w.x, m * sizeof(float));
  b.generations = gen;
}

Pcg64 rng_of(const uint64_t s[4]) { return Pcg64{s[0], s[1], s[2], s[3]}; }
void store(const Pcg64& r, uint64_t s[4]) {
  s[0] = r.state_hi; s[1] = r.state_lo; s[2] = r.inc_hi; s[3] = r.inc_lo;
}

}  // namespace

extern "C" {

size_t gjx_sizeof_hybrid_config() { return sizeof(HybridConfig); }
size_t gjx_sizeof_solve_info() { return sizeof(SolveInfo); }
size_t gjx_sizeof_hybrid() { return sizeof(HybridBox); }
size_t gjx_hybrid_work_bytes(uint32_t n, uint32_t pop) { return hybrid_work_bytes(n, pop); }

// the generator: raw words, Generator.random(), Generator.standard_normal(); s in/out
void gjx_rng_raw(uint64_t* s, size_t count, uint64_t* out) {
  Pcg64 r = rng_of(s);
  for (size_t i = 0; i < count; ++i) out[i] = r.next64();
  store(r, s);
}
void gjx_rng_doubles(uint64_t* s, size_t count, double* out) {
  Pcg64 r = rng_of(s);
  for (size_t i = 0; i < count; ++i) out[i] = r.next_double();
  store(r, s);
}
void gjx_rng_normals(uint64_t* s, size_t count, double* out) {
  Pcg64 r = rng_of(s);
  for (size_t i = 0; i < count; ++i) out[i] = r.standard_normal();
  store(r, s);
}

// DE's stall rule over a sequence of best errors (rad) from ref0: the generations it lets
// run before it stops (count errors if it never does)
uint32_t gjx_stall_run(const float* errors, uint32_t count, float ref0, uint32_t k, float tol) {
  float ref = ref0;
  uint32_t stalled = 0, g = 0;
  while (g < count && !(k && stalled >= k)) stall_update(&ref, &stalled, errors[g++], tol);
  return g;
}

// forward kinematics: camera and LOS of q
void gjx_forward_ray(const HybridConfig* c, const float* q, float* cam, float* los) {
  Frames f;
  forward(c->chain, q, f);
  memcpy(cam, f.cam, sizeof f.cam);
  memcpy(los, f.los, sizeof f.los);
}
float gjx_pointing_error(const HybridConfig* c, const float* q, const float* t) {
  return pointing_error(c->chain, q, t);
}

// the FABRIK stage from q (in place): sweeps run, *err its error
uint32_t gjx_fabrik_run(const HybridConfig* c, const float* t, float* q, float* err) {
  return run_fabrik(c->chain, q, t, c->fabrik_tol, c->gain, c->fabrik_iterations, err);
}

// the LM polish from q (in place); *err in: the error if known (< 0: compute)
uint32_t gjx_lm_polish(const HybridConfig* c, const float* t, float* q, uint32_t steps,
                       float floor, float tol, float* err) {
  return lm_polish(c->chain, t, q, steps, floor, tol, err);
}

// one DE generation of the population x (n, P) for (t, q_prev) on the given uniforms u
// (4 + 2n, P) (the artifact's selftest_de_*): x, f, e out; mem: hybrid_work_bytes(n, P)
uint32_t gjx_de_generation_on(const HybridConfig* c, const float* t, const float* q_prev,
                              float* x, float* f, float* e, const double* u, void* mem) {
  const unsigned n = c->chain.n, pop = c->de.pop;
  HybridWork w = carve_work(mem, n, pop);
  float q[kMaxJoints];
  for (unsigned i = 0; i < pop; ++i) {
    for (unsigned j = 0; j < n; ++j) q[j] = x[j * pop + i];
    f[i] = objective(c->chain, c->weights, q, t, q_prev, &e[i]);
  }
  for (unsigned row = 0; row < 4 + 2 * n; ++row)
    for (unsigned i = 0; i < pop; ++i)
      de_take_uniform(c->chain, c->de, w.de, row, i, u[row * pop + i]);
  de_finish_draws(c->de, w.de);
  return de_generation(c->chain, c->weights, c->de, x, f, e, argmin(f, pop), t, q_prev, w.de);
}

// the solver: box (gjx_sizeof_hybrid bytes), mem its scratch (hybrid_work_bytes)
void gjx_hybrid_open(void* box, const HybridConfig* c, void* mem) {
  HybridBox* b = new (box) HybridBox();
  b->h.init(*c, carve_work(mem, c->chain.n, c->de.pop));
}
void gjx_hybrid_reset(void* box) { static_cast<HybridBox*>(box)->h.reset(); }
void gjx_hybrid_rng(void* box, uint64_t* s, int set) {  // read (set 0) or write the state
  HybridBox& b = *static_cast<HybridBox*>(box);
  if (set) b.h.rng = rng_of(s);
  else store(b.h.rng, s);
}
// the trace buffer (capacity generations of (n, P)) the next solves fill; null: none
void gjx_hybrid_trace(void* box, float* buf, uint32_t capacity) {
  HybridBox& b = *static_cast<HybridBox*>(box);
  b.trace = buf;
  b.capacity = capacity;
  b.h.set_observer(buf ? record : nullptr, &b);
}
uint32_t gjx_hybrid_solve(void* box, const float* t, const float* q_prev, float* q,
                          SolveInfo* info) {
  HybridBox& b = *static_cast<HybridBox*>(box);
  b.generations = 0;
  b.h.solve(t, q_prev, q, info);
  return b.generations;
}
// hybrid.seeded_population for (q_prev, q_seed): the population (n, P) into x
void gjx_hybrid_seeded_population(void* box, const float* q_prev, const float* q_seed,
                                  float* x) {
  HybridBox& b = *static_cast<HybridBox*>(box);
  b.h.seeded_population(q_prev, q_seed);
  const HybridConfig& c = b.h.config();
  memcpy(x, b.h.work().x, sizeof(float) * c.chain.n * c.de.pop);
}

}  // extern "C"
