// See gjx_solver.hpp: the solver of gjx_solver_config.hpp in static storage, and its
// self-test on the vectors of gjx_solver_selftest.hpp.
#include "gjx_solver.hpp"

#include <math.h>

#include "gjx_solver_config.hpp"
#include "gjx_solver_selftest.hpp"

namespace gjx_solver {
namespace {

gjx::HybridConfig g_config;
alignas(8) unsigned char g_work[gjx_solver_config::kWorkBytes];
gjx::Hybrid g_solver;
bool g_ready = false;

gjx::Hybrid& solver() {
  if (!g_ready) {
    gjx_solver_config::make_config(g_config);
    g_solver.init(g_config, gjx::carve_work(g_work, gjx_solver_config::kJoints,
                                            gjx_solver_config::kPop));
    g_ready = true;
  }
  return g_solver;
}

}  // namespace

void solve(const float target[3], const float* q_prev, float* q, gjx::SolveInfo* info) {
  solver().solve(target, q_prev, q, info);
}
void reset() { solver().reset(); }
const gjx::HybridConfig& config() { return solver().config(); }
unsigned joints() { return gjx_solver_config::kJoints; }

unsigned selftest(void (*report)(const SelftestResult& r, void* ctx), void* ctx,
                  uint32_t (*clock)()) {
  namespace v = gjx_solver_selftest;
  gjx::Hybrid& s = solver();
  s.reset();
  unsigned failures = 0;
  for (unsigned i = 0; i < v::kCount; ++i) {
    SelftestResult r{i, true, {}, 0};
    float q[gjx_solver_config::kJoints];
    const uint32_t t0 = clock ? clock() : 0;
    s.solve(v::kTargets[i], v::kQPrev[i], q, &r.info);
    r.ticks = clock ? clock() - t0 : 0;
    r.ok = r.info.status == v::kStatus[i] && fabsf(r.info.error - v::kError[i]) <= 1e-5f;
    const float q_tol = v::kError[i] <= s.config().de.tol ? 1e-5f : 2e-3f;
    for (unsigned j = v::kFreeFirst[i] ? 1 : 0; j < gjx_solver_config::kJoints; ++j)
      r.ok = r.ok && fabsf(q[j] - v::kQ[i][j]) <= q_tol;
    failures += !r.ok;
    if (report) report(r, ctx);
  }
  s.reset();
  return failures;
}

}  // namespace gjx_solver

extern "C" {
void gjx_solver_solve(const float* target, const float* q_prev, float* q, gjx::SolveInfo* info) {
  gjx_solver::solve(target, q_prev, q, info);
}
void gjx_solver_reset(void) { gjx_solver::reset(); }
const gjx::HybridConfig* gjx_solver_get_config(void) { return &gjx_solver::config(); }
unsigned gjx_solver_check(void) { return gjx_solver::selftest(nullptr, nullptr, nullptr); }
}
