"""Verdicts that do not depend on the bootstrap seed (issue 29, Must show: "a
verdict-stability test (the same verdicts under 10 bootstrap seeds)").

With one bootstrap-t run of 2,000 resamples an S2/S3 verdict of the stabilised solver
comparison flipped with the bootstrap seed (measured on the committed results: 65 of
100 seeds changed at least one verdict).  stats.relative_change_resolved averages a bound
near 0 over independent runs and raises the resamples until its sign is resolved (or
flags it, read as no change); these tests hold it to that on the committed results and
on a synthetic interval whose single-run bound sits on 0."""
from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from gimbal_jax.experiments import stabilised as st
from gimbal_jax.experiments import stats
from gimbal_jax.experiments import verdicts as V

REPO = pathlib.Path(__file__).resolve().parent.parent
STAB = REPO / "reports" / "paper" / "stabilised-seeds11"
SEEDS = range(10)


@pytest.fixture(scope="module")
def stab_rows():
    if not STAB.is_dir():
        pytest.skip(f"no committed stabilised results at {STAB} (run gimbal-jax reproduce)")
    from gimbal_jax.experiments.store import load_results
    return load_results(str(STAB))


def _verdict_column(md: list[str]) -> list[tuple[str, ...]]:
    """(scenario, trajectory, solver, verdict) of each row of the paired table."""
    out = []
    for line in md:
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 9 and cells[0] in ("none", "S1", "S2", "S3"):
            out.append((cells[0], cells[1], cells[2], cells[8]))
    return out


def test_solver_comparison_verdicts_identical_under_ten_bootstrap_seeds(stab_rows):
    mds = {s: st.solver_comparison(stab_rows, seed=s) for s in SEEDS}
    first = _verdict_column(mds[0])
    assert len(first) == 32        # 4 solvers × 4 scenarios × 2 trajectories
    for s, md in mds.items():
        assert _verdict_column(md) == first, f"bootstrap seed {s} changes a verdict"
        # the summary bullets count the same directions (their digits may move)
        assert ([ln.split(";")[0] for ln in md if ln.startswith("- **")]
                == [ln.split(";")[0] for ln in mds[0] if ln.startswith("- **")])


def test_compare_paired_verdicts_identical_under_ten_bootstrap_seeds(stab_rows):
    """compare_paired's own two verdicts: the signed-rank reading never used the
    bootstrap; ci_verdict (resolve=True, what solver_comparison prints) is checked above
    and here on two seeds against the table's column."""
    def run(seed, resolve=False):
        comp = stats.compare_paired(stab_rows, by="solver", metric="los_error_deg",
                                    baseline="hybrid", match=("scenario", "trajectory", "seed"),
                                    within=("scenario", "trajectory"), seed=seed,
                                    resolve=resolve)
        return [(c["scenario"], c["trajectory"], c["a"], c["verdict"], c["ci_verdict"])
                for c in comp]
    first = run(0)
    for s in SEEDS[1:]:
        assert [r[:4] for r in run(s)] == [r[:4] for r in first]
    resolved = {s: run(s, resolve=True) for s in (0, 9)}
    assert resolved[0] == resolved[9]
    table = _verdict_column(st.solver_comparison(stab_rows, seed=0))
    assert [r[:3] + (r[4],) for r in resolved[0]] == table


def _knife_edge():
    """Paired samples whose single-run (2,000 resamples, seed 0) upper bound of the
    relative change is 0 to ~1e-14: the shift is bisected onto it."""
    rng = np.random.default_rng(7)
    x = rng.lognormal(0.0, 0.3, 11)
    z = rng.standard_normal(11)
    lo, hi = -0.05, 0.05
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if stats.relative_change(x, x * (1 + mid + 0.01 * z))["ci_high"] < 0:
            lo = mid
        else:
            hi = mid
    return x, x * (1 + 0.5 * (lo + hi) + 0.01 * z)


def test_resolved_interval_on_a_knife_edge_is_seed_independent():
    x, y = _knife_edge()
    single = [V.direction(stats.relative_change(x, y, seed=s)) for s in SEEDS]
    assert len(set(single)) == 2          # one run's verdict is the seed's
    resolved = [stats.relative_change_resolved(x, y, seed=s) for s in SEEDS]
    assert len({V.direction(r) for r in resolved}) == 1
    for r in resolved:
        assert r["ci_runs"] == stats.RESOLVE_RUNS and r["ci_n_boot"] >= 2000
        assert "averaged over 11 independent runs" in r["ci_method"]
        # the flag is exactly the rule: within z Monte-Carlo SEs of 0
        for k in ("low", "high"):
            if math.isfinite(r[f"ci_mc_se_{k}"]) and abs(r[f"ci_{k}"]) <= 0.25 * (
                    r["ci_high"] - r["ci_low"]):
                assert r[f"ci_{k}_unresolved"] == (
                    abs(r[f"ci_{k}"]) <= stats.RESOLVE_Z * r[f"ci_mc_se_{k}"])


def test_resolved_flags_a_bound_left_within_monte_carlo_error():
    """Capped at the first level (max_boot = n_boot) a bound on 0 cannot be resolved
    for every seed; where it is not, the flag is set and the verdict reads no change."""
    x, y = _knife_edge()
    rs = [stats.relative_change_resolved(x, y, seed=s, max_boot=2000) for s in SEEDS]
    flagged = [r for r in rs if r["ci_high_unresolved"]]
    assert flagged, "expected a bound within Monte-Carlo error of 0 at 2,000 resamples"
    for r in flagged:
        assert abs(r["ci_high"]) <= stats.RESOLVE_Z * r["ci_mc_se_high"]
        assert V.direction(r) == "none"
        assert V.comparison("a", "b", r) == "no difference shown"


def test_resolved_leaves_t_intervals_and_clear_bounds_alone():
    rng = np.random.default_rng(1)
    x = rng.lognormal(0.0, 0.3, 11)
    y = 0.6 * x * (1 + rng.normal(0, 0.05, 11))
    plain, res = stats.relative_change(x, y, seed=4), stats.relative_change_resolved(x, y, seed=4)
    assert res["ci_runs"] == 1 and res["ci_n_boot"] == 2000
    assert (res["ci_low"], res["ci_high"]) == (plain["ci_low"], plain["ci_high"])
    assert not res["ci_low_unresolved"] and not res["ci_high_unresolved"]
    small = stats.relative_change_resolved(x[:4], y[:4])      # t interval: deterministic
    assert small["ci_runs"] == 0 and small["ci_n_boot"] == 0
    assert small["ci_low"] == stats.relative_change(x[:4], y[:4])["ci_low"]
    none = stats.relative_change_resolved([], [])
    assert math.isnan(none["estimate"]) and none["ci_runs"] == 0
