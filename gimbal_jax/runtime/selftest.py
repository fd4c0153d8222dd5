"""Self-test vectors of an artifact, checked by the runtime when it loads one.

The exporter stores, computed by the JAX solver in float64:

* ``selftest_fk_q`` (M, n) → ``selftest_fk_camera``, ``selftest_fk_los`` (M, 3):
  forward kinematics (limit 1e-9 m / 1e-9);
* ``selftest_targets`` (K, 3), ``selftest_q_prev`` (K, n) — a few ordinary and
  a few hard targets (near, on the azimuth axis, outside the limits, NaN);
* ``selftest_fabrik_q`` (K, n): the JAX FABRIK stage (deterministic: limit
  1e-6 rad, the twin tolerance of the issue);
* ``selftest_de_*``: one JAX DE generation from a stored population with the
  stored uniforms (deterministic: limit 1e-9);
* ``selftest_lm_*``: the JAX LM polish from stored starts (limit 1e-9 rad);
* ``selftest_q``, ``selftest_error``, ``selftest_status`` (K, …): the JAX
  solver's full result.  The runtime's own solve must return finite angles
  inside the limits, INVALID exactly where JAX did, and an error no worse
  than max(JAX error, tol) + 1e-3 rad (a deterministic solver: + 1e-9 rad) —
  loose, because the stochastic stages draw different random numbers.
"""
from __future__ import annotations


import numpy as np

from ..status import Status
from .de import de_generation
from .kinematics import forward
from .polish import lm_polish

__all__ = ["DETERMINISTIC_ATOL", "FABRIK_ATOL", "STOCHASTIC_SLACK", "run_selftest"]

DETERMINISTIC_ATOL = 1e-9
FABRIK_ATOL = 1e-6
STOCHASTIC_SLACK = 1e-3


def run_selftest(solver, arrays: dict) -> list[str]:
    """Failures (human-readable strings; empty when the artifact passes).

    Leaves the solver's generator advanced: callers ``reset()`` it afterwards.
    """
    fail: list[str] = []
    a = arrays
    if "selftest_targets" not in a:
        return ["no self-test vectors in the artifact"]
    try:
        # 1. forward kinematics
        for i, q in enumerate(np.asarray(a["selftest_fk_q"], np.float64)):
            pose = forward(solver.chain, q)
            d = max(np.max(np.abs(pose.camera - a["selftest_fk_camera"][i])),
                    np.max(np.abs(pose.los - a["selftest_fk_los"][i])))
            if not d <= DETERMINISTIC_ATOL:
                fail.append(f"forward kinematics of vector {i} differs by {d:.3g}")
        targets = np.asarray(a["selftest_targets"], np.float64)
        q_prev = np.asarray(a["selftest_q_prev"], np.float64)
        # 2. FABRIK stage
        if solver.has_fabrik and "selftest_fabrik_q" in a:
            for i, (t, qp) in enumerate(zip(targets, q_prev)):
                tt, qq, finite = solver.sanitize(t, qp)
                q = solver.fabrik_stage(tt, qq)[0] if finite else qq
                d = float(np.max(np.abs(np.asarray(q) - a["selftest_fabrik_q"][i])))
                if not d <= FABRIK_ATOL:
                    fail.append(f"FABRIK seed of vector {i} differs from the exporter's by "
                                f"{d:.3g} rad (limit {FABRIK_ATOL:g})")
        # 3. one DE generation on the stored uniforms
        if solver.has_de and "selftest_de_x" in a:
            obj = solver.objective
            obj.set_target(a["selftest_de_target"], a["selftest_de_q_prev"])
            x0 = np.asarray(a["selftest_de_x"], np.float64)
            f0, e0 = obj(x0)
            x1, f1, _ = de_generation(obj, x0, f0, e0, solver.F, solver.CR, solver.strategy,
                                      solver.bound_rule, np.asarray(a["selftest_de_u"]))
            d = max(np.max(np.abs(x1 - a["selftest_de_x1"])),
                    np.max(np.abs(f1 - a["selftest_de_f1"])))
            if not d <= DETERMINISTIC_ATOL:
                fail.append(f"DE generation differs from the exporter's by {d:.3g}")
        # 4. LM polish
        if solver.polish_steps and "selftest_lm_q0" in a:
            for i, (q0, t) in enumerate(zip(a["selftest_lm_q0"], a["selftest_lm_target"])):
                q = lm_polish(solver.fc, tuple(map(float, t)), q0, solver.polish_steps)[0]
                d = float(np.max(np.abs(np.asarray(q) - a["selftest_lm_q"][i])))
                if not d <= DETERMINISTIC_ATOL:
                    fail.append(f"LM polish of vector {i} differs by {d:.3g} rad")
        # 5. full solves
        slack = DETERMINISTIC_ATOL if solver.deterministic else STOCHASTIC_SLACK
        solver.reset()
        for i, (t, qp) in enumerate(zip(targets, q_prev)):
            q, info = solver.solve(t, qp)
            want_invalid = int(a["selftest_status"][i]) == Status.INVALID
            if not (np.all(np.isfinite(q)) and np.all(q >= solver.lo) and np.all(q <= solver.hi)):
                fail.append(f"solve of vector {i} returned angles outside the limits")
            if (info.status == Status.INVALID) != want_invalid:
                fail.append(f"solve of vector {i}: status {Status(info.status).name}, exporter "
                            f"{Status(int(a['selftest_status'][i])).name}")
            elif not want_invalid:
                bound = max(float(a["selftest_error"][i]), solver.tol) + slack
                if not info.error <= bound:
                    fail.append(f"solve of vector {i}: pointing error {info.error:.3g} rad, "
                                f"above the exporter's bound {bound:.3g} rad")
    except (KeyError, ValueError, IndexError, TypeError) as e:
        fail.append(f"malformed self-test vectors ({type(e).__name__}: {e})")
    return fail
