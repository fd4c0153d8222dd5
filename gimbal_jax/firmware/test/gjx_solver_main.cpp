// The exported solver's self-test as the Cortex-M7 test image's program (QEMU mps2-an500,
// with gjx_m7_startup.cpp): the artifact's self-test targets solved in order after reset()
// (gjx_solver.hpp selftest), one line per target with its status, error, stage iterations
// and the instructions it took (gjx_ticks: QEMU -icount shift=0), then
// "RESULT pass=P fail=F"; before them the instructions of the inner-loop calls (one
// pointing error, one uniform, one normal). Built by firmware/solver_bench.py (the tests,
// reports/benchmarks/firmware.md) from an exported tree.
#include <stdint.h>

#include "core/gjx_kinematics.hpp"
#include "core/gjx_rng.hpp"
#include "gjx_solver.hpp"
#include "gjx_solver_config.hpp"

void gjx_print(const char* s);   // platform: a line of text out
uint32_t gjx_ticks();            // platform: a free-running count of instructions (0: none)

namespace {

struct Line {
  char b[200]; unsigned n = 0;
  Line& s(const char* x) { while (*x && n + 1 < sizeof b) b[n++] = *x++; b[n] = 0; return *this; }
  Line& u(uint32_t v) {
    char t[12];
    int k = 0;
    do { t[k++] = char('0' + v % 10); v /= 10; } while (v);
    while (k && n + 1 < sizeof b) b[n++] = t[--k];
    b[n] = 0;
    return *this;
  }
  Line& x(float f) {  // the float's bits in hex (exact, without printf's float support)
    union { float f; uint32_t u; } c{f};
    static const char* h = "0123456789abcdef";
    for (int k = 7; k >= 0; --k) { char d[2] = {h[(c.u >> (4 * k)) & 15u], 0}; s(d); }
    return *this;
  }
  void out() { gjx_print(b); gjx_print("\n"); }
};

unsigned g_pass = 0, g_fail = 0;

void report(const gjx_solver::SelftestResult& r, void*) {
  (r.ok ? g_pass : g_fail)++;
  Line l;
  l.s("SOLVE ").u(r.index).s(r.ok ? " ok" : " FAIL").s(" status=").u(r.info.status)
   .s(" error=").x(r.info.error).s(" stages=").u(r.info.fabrik_iterations).s(",")
   .u(r.info.generations).s(",").u(r.info.polish_steps).s(" insn=").u(r.ticks);
  l.out();
}

// mean instructions of the calls DE makes per member and per draw (2000 of each)
void measure_calls() {
  const gjx::HybridConfig& c = gjx_solver::config();
  volatile float sink = 0;
  float q[gjx::kMaxJoints] = {};
  const float t[3] = {3.0f, 1.0f, 0.5f};
  const uint32_t kReps = 2000;
  uint32_t a = gjx_ticks();
  for (uint32_t k = 0; k < kReps; ++k) {
    q[0] = -2.5f + 0.0025f * static_cast<float>(k);  // angles across the range
    sink = sink + gjx::pointing_error(c.chain, q, t);
  }
  uint32_t b = gjx_ticks();
  gjx::Pcg64 r = c.seed;
  for (uint32_t k = 0; k < kReps; ++k) sink = sink + static_cast<float>(r.next_double());
  uint32_t d = gjx_ticks();
  for (uint32_t k = 0; k < kReps; ++k) sink = sink + static_cast<float>(r.standard_normal());
  uint32_t e = gjx_ticks();
  Line l;
  l.s("INSN pointing_error=").u((b - a) / kReps).s(" next_double=").u((d - b) / kReps)
   .s(" standard_normal=").u((e - d) / kReps);
  l.out();
}

}  // namespace

int gjx_selftest_main() {
  Line z;
  z.s("SIZE work=").u(static_cast<uint32_t>(gjx_solver_config::kWorkBytes))
   .s(" config=").u(static_cast<uint32_t>(sizeof(gjx::HybridConfig)))
   .s(" solver=").u(static_cast<uint32_t>(sizeof(gjx::Hybrid)));
  z.out();
  measure_calls();
  gjx_solver::selftest(report, nullptr, gjx_ticks);
  Line l; l.s("RESULT pass=").u(g_pass).s(" fail=").u(g_fail); l.out();
  return g_fail ? 1 : 0;
}
