"""The claims registry (issue 29): it covers every claim the issue lists, each verdict
follows from its row's figures by the report's one rule (synthetic rows), the verdicts
are stable under the bootstrap seed, the SD interval covers, and reproduce's
committed-against-fresh comparison applies its stated rule.  No JAX."""
import os

import numpy as np
import pytest

from gimbal_jax.experiments import claims as C
from gimbal_jax.experiments import reproduction as R
from gimbal_jax.experiments.spread import SD_COVERAGE, sd_interval

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: the claims issue 29 names (items 1-8) and the 16 the table held before
REQUIRED = {
    "mean_error_hybrid", "mean_error_fabrik", "mean_error_de", "hybrid_vs_pso", "hybrid_vs_ga",
    "de_energy_pos", "de_energy_abs", "hybrid_de_generations", "iterations_fabrik",
    "iterations_de", "iterations_hybrid", "iterations_pso", "iterations_ga",
    "fabrik_dynamic_45", "cycle_20ms", "hardware_hybrid_010",
    "de_vs_ga_convergence",                                             # 1
    "fabrik_best_continuous", "de_best_abrupt",                         # 2
    "dof_ranking_consistent", "dof_time_increase",                      # 3
    "de_consistent_workspace", "fabrik_oscillation_near_limits",        # 4
    "hybrid_plateau_iterations", "de_plateau_iterations", "hybrid_vs_de_plateau",   # 5
    "sd_error_hybrid", "sd_error_fabrik", "sd_error_de",                # 6
    "sd_iterations_fabrik", "sd_iterations_de", "sd_iterations_hybrid",
    "fabrik_complexity_joints", "de_complexity_gnd",                    # 7
    "hardware_protocol_sim", "hardware_protocol_hil", "hardware_protocol_sd",   # 8
}


def test_registry_covers_the_listed_claims():
    assert REQUIRED <= set(C.REGISTRY), sorted(REQUIRED - set(C.REGISTRY))
    for cid in C.REGISTRY:
        assert cid in C.SOURCES or any(cid.startswith(p) for p in (
            "mean_error", "sd_", "hybrid_", "de_", "iterations_", "time_ratio", "fabrik_dyn",
            "cycle", "hardware_hybrid")), cid


def _rows(scale: dict, n_seeds=6, spread=0.05, seed=1):
    """Synthetic paper-protocol rows: solver s has error ≈ scale[s] (and energy, iterations
    from it), the same seed-level noise for every solver (common random numbers)."""
    rng = np.random.default_rng(seed)
    out = []
    for sc in ("S1", "S2"):
        for tr in ("circular", "moving45"):
            for k in range(n_seeds):
                noise = 1 + spread * rng.standard_normal()
                for s, e in scale.items():
                    e = e * (1 + 0.02 * rng.standard_normal())     # each solver's own
                    out.append({"solver": s, "scenario": sc, "trajectory": tr, "seed": k,
                                "los_error_deg": e * noise, "energy_pos_J": e * 10 * noise,
                                "energy_abs_J": e * 10 * noise, "ik_iterations": 4.2 * noise,
                                "ik_fabrik_iterations": 4.2 * noise, "ik_de_generations": 0.0,
                                "ik_polish_steps": 0.0})
    return out


def test_verdicts_follow_from_the_figures():
    rows = _rows({"fabrik": 0.12, "de": 0.08, "hybrid": 0.05, "pso": 0.05 / 0.6,
                  "ga": 0.05 / 0.7})
    got = {r["id"]: r for r in C.evaluate(rows)}
    assert got["mean_error_hybrid"]["verdict"] == "holds"
    assert got["mean_error_fabrik"]["verdict"] == "holds"
    assert got["hybrid_vs_pso"]["verdict"] == "holds"        # -40 % by construction
    assert got["hybrid_vs_ga"]["verdict"] == "holds"
    assert got["hybrid_vs_fabrik"]["verdict"] == "holds"     # 0.05/0.12 - 1
    assert got["hybrid_lowest_error"]["verdict"] == "holds"
    # DE's energy is 0.08/0.12 of FABRIK's: -33 %, the paper's -12 % lies outside
    assert got["de_energy_pos"]["verdict"].startswith("holds only in direction")
    # the same rows with the hybrid worst: the ordering fails, the claims do not hold
    bad = {r["id"]: r for r in C.evaluate(_rows({"fabrik": 0.12, "de": 0.08, "hybrid": 0.2}))}
    assert bad["hybrid_lowest_error"]["verdict"].startswith("does not hold (de, fabrik better")
    assert bad["hybrid_vs_fabrik"]["verdict"] == "does not hold (the opposite direction)"
    assert "ours 4× the paper's" in bad["mean_error_hybrid"]["verdict"]
    # identical solvers: no difference shown, never a direction
    same = {r["id"]: r for r in C.evaluate(_rows({"fabrik": 0.1, "hybrid": 0.1}))}
    assert same["hybrid_vs_fabrik"]["verdict"] == "does not hold (no difference shown)"
    assert same["hybrid_lowest_error"]["verdict"].startswith("not shown")


def test_undefined_intervals_read_not_testable():
    rows = _rows({"fabrik": 0.12, "hybrid": 0.05}, n_seeds=1)[:2]   # one run each
    got = {r["id"]: r for r in C.evaluate(rows)}
    assert got["mean_error_hybrid"]["verdict"].startswith("not testable")
    assert got["hybrid_vs_fabrik"]["verdict"].startswith("not testable")
    assert got["sd_error_hybrid"]["verdict"].startswith("not testable")


def test_sd_rows_and_the_lower_bound_rule():
    rows = _rows({"fabrik": 0.12, "de": 0.08, "hybrid": 0.05}, spread=0.45)
    got = {r["id"]: r for r in C.evaluate(rows)}
    d = sd_interval([r["los_error_deg"] for r in rows if r["solver"] == "hybrid"])
    inside = d["ci_low"] <= 0.02 <= d["ci_high"]
    assert (got["sd_error_hybrid"]["verdict"] == "holds") == inside
    # iterations: SD over runs ≈ 0.45 · 4.2 = 1.9 > 0.8 → FABRIK's bound already exceeds it
    assert got["sd_iterations_fabrik"]["verdict"].startswith("does not hold (our lower bound")
    assert got["sd_iterations_de"]["verdict"].startswith("not testable (ours is a lower bound")


def test_table_has_every_registry_id_once_in_order():
    rows = _rows({"fabrik": 0.12, "de": 0.08, "hybrid": 0.05})
    md = C.table(C.evaluate(rows), C.evaluate(rows, design="stabilised"), [],
                 {"the 20 °/s + impulse protocol": "left out (--no-claim-studies)"})
    ids = [line.split(" | ")[0].lstrip("| ") for line in md[2:]]
    assert ids == list(C.REGISTRY)
    line = next(x for x in md if x.startswith("| hardware_protocol_hil "))
    assert "not tested (left out (--no-claim-studies))" in line
    assert "same verdict" in next(x for x in md if x.startswith("| mean_error_hybrid "))
    assert sum(C.counts(md).values()) == len(C.REGISTRY)


def test_sd_interval_coverage_at_the_reports_n():
    """Bonett's interval at n = 36 (the paper protocol's runs per solver): ≥ 93 % for
    normal samples, and the documented figures within Monte-Carlo error."""
    rng = np.random.default_rng(7)
    reps, n = 1500, 36
    hit_n = hit_l = 0
    s_l = np.sqrt((np.exp(0.25) - 1) * np.exp(0.25))
    for _ in range(reps):
        d = sd_interval(rng.normal(size=n))
        hit_n += d["ci_low"] <= 1.0 <= d["ci_high"]
        d = sd_interval(rng.lognormal(0, 0.5, size=n))
        hit_l += d["ci_low"] <= s_l <= d["ci_high"]
    assert hit_n / reps >= 0.93
    assert abs(100 * hit_n / reps - SD_COVERAGE[36][0]) < 2.0
    assert abs(100 * hit_l / reps - SD_COVERAGE[36][1]) < 3.0
    assert np.isnan(sd_interval([1.0, 2.0, 3.0])["ci_low"])        # n < 5: no interval
    assert sd_interval([2.0] * 6)["ci_high"] == 0.0


@pytest.mark.parametrize("folder, design", [("run-seeds3", "paper"),
                                            ("stabilised-seeds11", "stabilised")])
def test_claim_verdicts_are_stable_under_the_bootstrap_seed(folder, design):
    from gimbal_jax.experiments.store import load_results
    path = os.path.join(REPO, "reports", "paper", folder)
    if not os.path.isfile(os.path.join(path, "manifest.json")):
        pytest.skip(f"{path}: no committed results")
    rows = load_results(path)
    base = {r["id"]: r["verdict"] for r in C.evaluate(rows, design=design, seed=0)}
    for seed in range(1, 10):
        assert {r["id"]: r["verdict"] for r in C.evaluate(rows, design=design,
                                                          seed=seed)} == base, seed


def test_reproduction_comparison_rules():
    old = {"source": "abc", "runs": 3, "figures": {
        "a/x/los_error_deg": {"value": 1.0, "ci_low": 0.9, "ci_high": 1.1, "n": 3},
        "a/y/los_error_deg": {"value": 2.0, "ci_low": 1.5, "ci_high": 2.5, "n": 3},
        "a/z/los_error_deg": {"value": None, "ci_low": None, "ci_high": None, "n": 0},
        "a/gone/los_error_deg": {"value": 1.0, "ci_low": None, "ci_high": None, "n": 1}}}
    fresh = {"a/x/los_error_deg": {"value": 1.0005, "ci_low": 0.9, "ci_high": 1.1, "n": 3},
             "a/y/los_error_deg": {"value": 2.2, "ci_low": 1.6, "ci_high": 2.6, "n": 3},
             "a/z/los_error_deg": {"value": None, "ci_low": None, "ci_high": None, "n": 0},
             "a/new/los_error_deg": {"value": 1.0, "ci_low": None, "ci_high": None, "n": 1}}
    same, table = R.compare(old, fresh, "abc")             # same code: 0.1 %
    assert "**2 agree, 1 differ**" in same[0] and "1 were not computed now, 1 are new" in same[0]
    assert any("a/y/los_error_deg" in x for x in same)
    other, _ = R.compare(old, fresh, "def")                # other code: inside the CI
    assert "**3 agree, 0 differ**" in other[0]
    assert "nothing to compare" in R.compare(None, fresh, "abc")[0][0]
    rows = [{"solver": "hybrid", "scenario": "S1", "trajectory": "circular", "seed": k,
             "plant.backlash_width": 0.0, "los_error_deg": 1.0 + k} for k in range(3)]
    figs = R.figures_of({"budget": rows})
    assert figs["budget/hybrid/S1/circular/0.0/los_error_deg"]["value"] == 2.0
