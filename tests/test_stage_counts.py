"""Every stage of a solver is counted (issue 12: Table 3 counts every stage).

``SolveResult.stage_iterations`` is (3,) per target: geometric iterations (FABRIK,
CCD), population generations (DE, PSO, GA), LM steps (the hybrid's polish, DLS);
``iterations`` is their total.  The report's Table 3 and the claims show each
stage beside the total, and tolerate results stored before the stage columns.
"""
from __future__ import annotations

import numpy as np
import pytest

from conftest import N_SMALL
from gimbal_jax.experiments.claims import STAGE_METRICS, evaluate
from gimbal_jax.experiments.report import table3
from gimbal_jax.sim.summary import SCALAR_METRICS, UNITS
from gimbal_jax.solvers import get_solver, solve_batch
from gimbal_jax.solvers.base import GEOMETRIC, LM, POPULATION, STAGES

FABRIK_CAP = 15


@pytest.fixture(scope="module")
def small(reference):
    return reference["targets"][:N_SMALL], reference["q_ref"][:N_SMALL]


def _stages(res):
    st = np.asarray(res.stage_iterations)
    assert st.shape == (N_SMALL, len(STAGES)) and st.dtype == np.int32
    np.testing.assert_array_equal(np.asarray(res.iterations), st.sum(axis=1))
    return st


def test_hybrid_counts_every_stage(chain64, small):
    """Cold start (q_prev = 0, far from every target): FABRIK runs (≤ its cap), and
    the total is FABRIK + DE + polish, not DE generations alone."""
    targets, _ = small
    solver = get_solver("hybrid", fabrik_iterations=FABRIK_CAP)
    st = _stages(solve_batch(solver, chain64, targets))
    assert np.all(st[:, GEOMETRIC] > 0) and np.all(st[:, GEOMETRIC] <= FABRIK_CAP)
    assert np.all(st[:, POPULATION] <= solver.max_iterations)
    assert np.all((st[:, LM] >= 0) & (st[:, LM] <= 3))
    assert np.all(st.sum(axis=1) > st[:, POPULATION])


def test_hybrid_without_polish_counts_no_polish_steps(chain64, small):
    targets, _ = small
    st = _stages(solve_batch(get_solver("hybrid", pop_size=8, generations=4, polish_steps=0),
                             chain64, targets))
    assert np.all(st[:, LM] == 0)
    assert np.all((st[:, GEOMETRIC] > 0) & (st[:, GEOMETRIC] <= FABRIK_CAP))
    assert np.all(st[:, POPULATION] <= 4)


def test_single_stage_solver_fills_its_own_slot(chain64, small):
    targets, _ = small
    st = _stages(solve_batch(get_solver("fabrik"), chain64, targets))
    assert np.all(st[:, GEOMETRIC] > 0)
    assert np.all(st[:, [POPULATION, LM]] == 0)


def test_stage_metrics_are_run_metric_columns():
    for m, _ in STAGE_METRICS:
        assert m in SCALAR_METRICS and m in UNITS


def _rows(staged: bool):
    rows = []
    for solver, (f, g, p) in {"fabrik": (2.0, 0.0, 0.0), "de": (0.0, 9.0, 0.0),
                              "hybrid": (3.0, 1.0, 2.0)}.items():
        for seed in range(3):
            r = {"solver": solver, "scenario": "S1", "trajectory": "circular", "seed": seed,
                 "los_error_deg": 0.1 + 0.01 * seed, "energy_pos_J": 1.0, "energy_abs_J": 1.0,
                 "ik_iterations": f + g + p + 0.1 * seed}
            if staged:
                r.update(ik_fabrik_iterations=f + 0.1 * seed, ik_de_generations=g,
                         ik_polish_steps=p)
            else:  # stored before stage counting: the hybrid's count was DE only
                r["ik_iterations"] = g if solver == "hybrid" else r["ik_iterations"]
            rows.append(r)
    return rows


def _table_line(md, solver):
    return next(line for line in md if line.startswith(f"| {solver} |"))


def test_table3_shows_each_stage_beside_the_total():
    lat = {s: {"median_ms": 0.1, "mean_ms": 0.1, "sd_ms": 0.01} for s in ("fabrik", "de",
                                                                          "hybrid")}
    md = table3(_rows(True), ["fabrik", "de", "hybrid"], lat)
    head = next(line for line in md if line.startswith("| solver |"))
    for _, label in STAGE_METRICS:
        assert label in head
    cells = [c.strip() for c in _table_line(md, "hybrid").split("|")[1:-1]]
    assert cells[1:6] == ["6.1", "3.1", "1", "2", "12.0"]   # total, 3 stages, paper's
    assert not any("re-run" in line for line in md)


def test_table3_tolerates_results_without_stage_columns():
    md = table3(_rows(False), ["fabrik", "de", "hybrid"], {})   # no latency either
    fab = [c.strip() for c in _table_line(md, "fabrik").split("|")[1:-1]]
    hyb = [c.strip() for c in _table_line(md, "hybrid").split("|")[1:-1]]
    assert fab[1] == "2.1" and fab[2:5] == ["–"] * 3
    assert hyb[1:5] == ["–"] * 4            # its old total counted DE only: not shown
    assert any("re-run" in line for line in md)


def test_claims_compare_the_hybrid_total_with_the_paper():
    claims = {c["id"]: c for c in evaluate(_rows(True))}
    hyb = claims["iterations_hybrid"]
    assert hyb["ours"].startswith("6.1 it.") and "DE/PSO/GA gen. 1" in hyb["ours"]
    assert "ambiguous" in hyb["verdict"]
    gen = claims["hybrid_de_generations"]
    assert gen["ours"].startswith("-88.9 %")              # 1 generation against DE's 9
    old = {c["id"]: c for c in evaluate(_rows(False))}
    assert old["iterations_hybrid"]["verdict"].startswith("not tested")
