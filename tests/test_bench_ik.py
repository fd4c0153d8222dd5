"""``gimbal-jax bench ik`` sets DE beside its XLA evaluation floor and evosax (issue 15)."""
from __future__ import annotations

import numpy as np

from gimbal_jax.bench import ik
from gimbal_jax.bench.machine import machine_info


def test_evaluation_floor_is_a_finite_batch_call(chain32, reference):
    fn, args = ik.floor_call(chain32, reference["targets"][:8], pop=8, generations=2)
    best = np.asarray(fn(*args))
    assert best.shape == (8,) and np.all(np.isfinite(best)) and np.all(best >= 0)
    assert set(ik.interleaved({"floor": (fn, args)}, rounds=2)) == {"floor"}


def test_report_gives_de_over_floor_and_over_evosax():
    sps = {"de": 15000.0, "floor": 20000.0, "evosax": 500.0}
    ratios = ik.de_ratios(sps)
    assert ratios == {"floor": 0.75, "evosax": 30.0}
    assert ik.de_ratios({"de": 1.0, "floor": 2.0}) == {"floor": 0.5, "evosax": None}
    anchors = {"XLA evaluation floor": {"n": 10, "solves_per_s": 20000.0},
               "evosax DE": {"n": 10, "solves_per_s": 500.0,
                             "error_rad": {"median": 1e-4, "p95": 5e-4, "max": 1e-3}}}
    e = {"median": 1e-4, "p95": 2e-4, "max": 3e-4}
    de_row = {"error_rad": e, "iterations": {"median": 25, "mean": 24.5, "sd": 1.0},
              "evaluations_mean": 1275.0, "within_tol": 0.3, "solves_per_s": 14000.0,
              "compile_s": 0.5}
    rep = {"machine": machine_info(), "n_targets": 10,
           "geometries": {"g": {"solvers": {"de": de_row}, "anchors": anchors,
                                "de_vs_anchors": {"rounds": 5, "solves_per_s": sps,
                                                  "ratios": ratios}}}}
    md = ik.render_markdown(rep)
    assert "| XLA evaluation floor | 10 | — | — | 20,000.0 | 0.75× |" in md
    assert "| evosax DE | 10 | 1.00e-04 | 5.00e-04 | 500.0 | 30.0× |" in md
    assert ("best of 5 rounds each: 15,000 solves/s, 0.75× the XLA evaluation floor "
            "(goal ≥ 0.6×), 30.0× evosax DE (goal ≥ 30×)") in md
