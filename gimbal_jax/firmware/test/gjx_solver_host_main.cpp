// The exported solver's checks as a host program for the sanitizers (ASan + UBSan cannot be
// loaded into Python by ctypes): the self-test of gjx_solver.hpp, then hostile inputs
// (non-finite, huge, zero, on the axis; q_prev non-finite or outside the limits; null) whose
// angles must come back finite and inside the limits. Prints "PASS <check>" /
// "FAIL <check>" lines and "RESULT pass=P fail=F". Built by tests/test_export_c.py.
#include <math.h>
#include <stdio.h>

#include "gjx_solver.hpp"
#include "gjx_solver_config.hpp"

namespace {

int g_pass = 0, g_fail = 0;

void check(bool ok, const char* name) {
  (ok ? g_pass : g_fail)++;
  printf("%s %s\n", ok ? "PASS" : "FAIL", name);
}

}  // namespace

int main() {
  check(gjx_solver::selftest(nullptr, nullptr, nullptr) == 0, "selftest");
  const float inf = INFINITY, big = 3.0e38f;
  const float targets[][3] = {{NAN, 0, 0}, {inf, 1, 1}, {-inf, 0, 0}, {big, big, -big},
                              {1e-30f, 0, 0}, {0, 0, 0}, {0, 0, 1e20f}, {2, 1, 0.5f},
                              {-5, 0.01f, 0}, {1e15f, -1e15f, 1e15f}};
  const float q_prevs[][gjx::kMaxJoints] = {{0}, {NAN, inf}, {-inf, 100}, {1e30f, -1e30f}};
  const gjx::HybridConfig& c = gjx_solver::config();
  bool ok = true;
  for (const auto& t : targets) {
    for (int k = -1; k < 4; ++k) {
      float q[gjx::kMaxJoints];
      gjx::SolveInfo info;
      gjx_solver::solve(t, k < 0 ? nullptr : q_prevs[k], q, &info);
      for (unsigned j = 0; j < gjx_solver::joints(); ++j)
        ok = ok && isfinite(q[j]) && q[j] >= c.chain.lo[j] && q[j] <= c.chain.hi[j];
      ok = ok && isfinite(info.error) && info.status <= gjx::STATUS_INVALID;
    }
  }
  check(ok, "hostile inputs: angles finite and inside the limits");
  printf("RESULT pass=%d fail=%d\n", g_pass, g_fail);
  return g_fail ? 1 : 0;
}
