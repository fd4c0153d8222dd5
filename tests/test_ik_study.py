"""Cold-start IK convergence and complexity studies (studies/ik_study.py, issue 29
claims 1, 5, 7): spec errors, the plateau rule, exact evaluation counts, the verdicts on
synthetic inputs, and one tiny end-to-end run of each study that writes and reloads."""
from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from gimbal_jax.config import ConfigError
from gimbal_jax.studies import ik_study as S
from gimbal_jax.experiments import stats
from gimbal_jax.studies.ik_study_report import CLAIM_IDS

from conftest import CONFIGS, REPO


def _write(tmp_path, text, name="spec.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


CONV = f"""kind: ik_convergence
gimbal: {CONFIGS / 'two_axis.yaml'}
solvers: [de, ga, hybrid]
targets: {{source: reference, count: 4, seed: 1}}
iterations: 12
population: 8
fabrik_iterations: 4
plateau: {{threshold_rad: 1.0e-3}}
"""

COMP = """kind: ik_complexity
joints: [2, 3]
populations: [8, 16]
generations: [2, 4]
population: 8
generation: 2
fabrik_iterations: 3
batch: 4
calls: 1
repeats: 2
"""


# ----------------------------------------------------------------------------- specs

@pytest.mark.parametrize("text, key", [
    (CONV.replace("iterations: 12", "iteratoins: 12"), "iteratoins"),
    (CONV.replace("[de, ga, hybrid]", "[de, gaa]"), "solvers[1]"),
    (CONV.replace("[de, ga, hybrid]", "[de, de]"), "solvers"),
    (CONV.replace("source: reference", "source: moon"), "targets.source"),
    (CONV.replace("population: 8", "population: 2"), "population"),
    (CONV.replace("threshold_rad: 1.0e-3", "threshold_rad: -1"), "plateau.threshold_rad"),
    (CONV.replace("kind: ik_convergence", "kind: ik_complexity"), "kind"),
])
def test_convergence_spec_errors_name_file_and_key(tmp_path, text, key):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        S.load_convergence_spec(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: {key}: ") and "\n" not in msg, msg


def test_convergence_spec_missing_gimbal_file(tmp_path):
    path = _write(tmp_path, CONV.replace(str(CONFIGS / "two_axis.yaml"), "nope.yaml"))
    with pytest.raises(ConfigError, match=r"spec.yaml: gimbal: file not found"):
        S.load_convergence_spec(path)


@pytest.mark.parametrize("text, key", [
    (COMP.replace("joints: [2, 3]", "joints: [3, 2]"), "joints"),
    (COMP.replace("joints: [2, 3]", "joints: [1, 3]"), "joints[0]"),
    (COMP.replace("repeats: 2", "repeats: 1"), "repeats"),
    (COMP + "colour: red\n", "colour"),
])
def test_complexity_spec_errors_name_file_and_key(tmp_path, text, key):
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        S.load_complexity_spec(path)
    assert str(e.value).startswith(f"{path}: {key}: "), str(e.value)


def test_shipped_specs_load():
    sp, cfg = S.load_convergence_spec(str(REPO / "sweeps" / "ik_convergence.yaml"))
    assert cfg.endswith("two_axis.yaml") and set(sp.solvers) >= {"de", "ga", "hybrid"}
    assert S.load_complexity_spec(str(REPO / "sweeps" / "ik_complexity.yaml")).repeats >= 2


# ----------------------------------------------------------------------------- plateau

def test_plateau_rule_on_synthetic_histories():
    c = np.array([[1.0, 0.5, 1e-5, 1e-5, 1e-5],     # below from iteration 3 on
                  [1.0, 1e-5, 1e-3, 1e-5, 1e-5],    # dips, comes back up: counts from 4
                  [1.0, 1.0, 1.0, 1.0, 1e-5],       # only the last iteration
                  [1.0, 1.0, 1.0, 1.0, 1.0],        # never: censored
                  [1e-6] * 5,                        # from the first iteration
                  [1.0, np.nan, 1e-5, 1e-5, 1e-5]])  # NaN is not below
    k = S.plateau_index(c, 1e-4)
    np.testing.assert_array_equal(k[[0, 1, 2, 4, 5]], [3, 4, 5, 1, 3])
    assert math.isnan(k[3])
    # factor rule: within 2x of the final error also counts (1.0 -> its final 1.0)
    kf = S.plateau_index(c, 1e-4, factor=2.0)
    assert kf[3] == 1 and kf[0] == 3
    d = np.array([[1.0, 0.3, 0.11, 0.1, 0.1]])   # 0.11 <= 2 x 0.1, 0.3 is not
    assert S.plateau_index(d, 1e-9, factor=2.0)[0] == 3
    ev = np.arange(1, 6, dtype=float)[None].repeat(6, 0) * 10
    np.testing.assert_array_equal(S.at_index(ev, k)[[0, 1, 4]], [30, 40, 10])
    assert math.isnan(S.at_index(ev, k)[3])
    with pytest.raises(ValueError):
        S.plateau_index(np.zeros(3), 1e-4)


def test_error_at_evaluations_is_a_step_function():
    curves = np.array([[0.5, 0.2, 0.1]])
    evals = np.array([[100.0, 150.0, 200.0]])
    got = S.error_at_evaluations(curves, evals, np.array([50.0, 100, 149, 150, 200, 201]))
    np.testing.assert_array_equal(got[0, 1:5], [0.5, 0.5, 0.2, 0.1])
    assert math.isnan(got[0, 0]) and math.isnan(got[0, 5])


def test_paired_ratio_is_the_ratio_of_means():
    x = np.array([10.0, 12, 9, 11, 14, 8, 10, 13])
    r = S.paired_ratio(x, 3 * x + np.array([1.0, -1, 2, -2, 0, 1, -1, 0]))
    assert r["estimate"] == pytest.approx(np.mean(3 * x) / np.mean(x), rel=1e-12)
    assert r["ci_low"] < 3 < r["ci_high"] and r["n_pairs"] == 8


# ----------------------------------------------------------------------------- counts

def test_de_evaluations_are_exactly_N_times_G_plus_one():
    """A full-budget DE solve reports N (G + 1) evaluations and G generations, and one
    traced generation holds exactly N pointing-error evaluations (atan2), for every
    (N, D) tried: DE's work is G·N evaluations of a D-joint objective."""
    from gimbal_jax.solvers import get_solver, solve_batch
    ch = S.synthetic_chain(2)
    pts = S.random_targets(ch, 8, 0, (0.5, 20.0))
    s = get_solver("de", pop_size=8, generations=3)
    r = solve_batch(s, ch, pts, S.cold_start(ch, 0.05, 8), params=S.full_budget_params(s, 2))
    assert np.all(np.asarray(r.evaluations) == 8 * (3 + 1))
    assert np.all(np.asarray(r.iterations) == 3)
    for n in (2, 3):
        chn = S.synthetic_chain(n)
        assert chn.n_joints == n
        ptn = S.random_targets(chn, 1, 0, (0.5, 20.0))
        for N in (8, 16):
            c = S._step_counts("de", chn, dict(pop_size=N, generations=3), ptn[0],
                               S.cold_start(chn, 0.05, 1)[0])
            assert c["step"]["atan2"] == N and c["init"]["atan2"] == N
    # the traced work of a generation grows with N and with D
    a = S._step_counts("de", ch, dict(pop_size=8, generations=3), pts[0], np.zeros(2))
    b = S._step_counts("de", ch, dict(pop_size=16, generations=3), pts[0], np.zeros(2))
    assert b["step"]["elements"] > 1.8 * a["step"]["elements"]


def test_random_targets_lie_on_a_reachable_line_of_sight():
    from gimbal_jax.model.geometry import camera_ray
    ch = S.synthetic_chain(3)
    pts = S.random_targets(ch, 5, 7, (1.0, 2.0))
    np.testing.assert_array_equal(pts, S.random_targets(ch, 5, 7, (1.0, 2.0)))
    cam, _ = camera_ray(ch, jnp.zeros(3))
    dist = np.linalg.norm(pts - np.asarray(cam), axis=1)
    assert np.all((dist > 0.9) & (dist < 2.2))


def test_loglog_slope():
    assert S.loglog_slope([1, 2, 4, 8], [3, 6, 12, 24]) == pytest.approx(1.0)
    assert S.loglog_slope([2, 4, 8], [1, 4, 16]) == pytest.approx(2.0)


# ----------------------------------------------------------------------------- verdicts

def _setting(T):
    return {"targets": T, "source": "synthetic", "chain": "two_axis.yaml",
            "q0_deg": [-153.0, -38.25], "plateau_rule": "rule", "budget": 100,
            "population": 50, "threshold_rad": 1e-4}


def _conv(iters: dict, T=24, seed=0):
    """A summary from synthetic curves: each solver's error drops below 1e-4 rad at the
    given iteration per target (T,) and stays there; 50 evaluations per iteration."""
    B = 100
    curves, evals = {}, {}
    for name, k in iters.items():
        c = np.full((T, B), 1e-2)
        for t in range(T):
            c[t, int(k[t]) - 1:] = 1e-6
        curves[name] = c
        evals[name] = np.tile(50.0 * (np.arange(1, B + 1) + 1), (T, 1))
    out = S.summarise_convergence(curves, evals, 1e-4)
    return {"setting": _setting(T), **S._plain(out)}


def _rows(conv, comp=None):
    return {r["id"]: r for r in S.claim_rows(conv, comp)}


def test_convergence_verdicts_follow_the_ratio_rule():
    rng = np.random.default_rng(0)
    de = rng.integers(20, 31, 24).astype(float)
    conv = _conv({"de": de, "ga": 3 * de + rng.integers(-2, 3, 24),
                  "hybrid": 12 + rng.integers(-2, 3, 24)})
    rows = _rows(conv)
    assert list(rows) == list(CLAIM_IDS)
    assert rows["de_vs_ga_convergence"]["verdict"] == "holds"
    assert rows["hybrid_vs_de_plateau"]["verdict"] == "holds"
    assert rows["de_plateau_iterations"]["verdict"] == "holds"        # mean ~25
    assert rows["hybrid_plateau_iterations"]["verdict"] == "holds"    # mean ~12
    assert "3×" in rows["de_vs_ga_convergence"]["paper"]
    # GA as fast as DE: no difference; GA slower by 10x: direction only
    rows = _rows(_conv({"de": de, "ga": de + rng.integers(-1, 2, 24), "hybrid": de}))
    assert rows["de_vs_ga_convergence"]["verdict"] == "does not hold (no difference shown)"
    assert rows["hybrid_vs_de_plateau"]["verdict"] == "does not hold (no difference shown)"
    rows = _rows(_conv({"de": de, "ga": np.minimum(10 * de, 100), "hybrid": 2 * de}))
    assert rows["de_vs_ga_convergence"]["verdict"] == \
        "holds only in direction (magnitude differs)"
    assert rows["hybrid_vs_de_plateau"]["verdict"] == "does not hold (the opposite direction)"
    assert rows["hybrid_plateau_iterations"]["verdict"].startswith("does not hold")


def test_missing_solvers_and_studies_are_not_tested():
    rng = np.random.default_rng(1)
    rows = _rows(_conv({"de": rng.integers(20, 31, 8).astype(float)}, T=8))
    assert rows["de_vs_ga_convergence"]["verdict"].startswith("not tested")
    assert rows["hybrid_plateau_iterations"]["verdict"].startswith("not tested")
    assert not rows["de_plateau_iterations"]["verdict"].startswith("not test")
    assert rows["fabrik_complexity_joints"]["verdict"].startswith("not tested")
    assert all(r["verdict"].startswith("not tested") for r in S.claim_rows(None, None))


def _comp(fab_slopes, gnd_slopes):
    d = lambda v: stats.describe(v)
    sl = {k: {"per_repeat": v, "ci": d(v), "x": [2, 3, 4], "median_ms": [1.0, 2.0, 3.0]}
          for k, v in (("fabrik_joints", fab_slopes), ("de_joints", gnd_slopes),
                       ("de_population", gnd_slopes), ("de_generations", gnd_slopes),
                       ("de_gnd", gnd_slopes))}
    return {"setting": {"batch": 4, "repeats": len(fab_slopes), "fabrik_iterations": 15,
                        "populations": [8, 16], "generations": [2, 4], "joints": [2, 3],
                        "text": "t", "n0": 2},
            "slopes": sl, "counts": {"fabrik_elements_slope_joints": 1.5,
                                     "de_elements_slope_population": 1.0,
                                     "de_elements_slope_joints": 0.8,
                                     "fabrik_elements_per_iteration": [1, 2],
                                     "de_evaluations_exact": True},
            "cost": {"configs": 1, "solves": 1, "wall_s": 1.0}}


def test_complexity_verdicts_read_the_slope_interval():
    rows = _rows(None, _comp([0.9, 1.05, 1.1, 0.95, 1.0], [0.97, 1.02, 1.0, 0.99, 1.03]))
    assert rows["fabrik_complexity_joints"]["verdict"] == "holds"
    assert rows["de_complexity_gnd"]["verdict"] == "holds"
    rows = _rows(None, _comp([2.4, 2.5, 2.45, 2.38, 2.5], [0.5, 0.55, 0.6, 0.52, 0.58]))
    assert rows["fabrik_complexity_joints"]["verdict"].startswith("does not hold (ours 2.")
    assert rows["de_complexity_gnd"]["verdict"].startswith("does not hold (ours 0.5")
    rows = _rows(None, _comp([1.0, float("nan")], [1.0, float("nan")]))
    assert rows["fabrik_complexity_joints"]["verdict"].startswith("not testable")


def test_section_renders_synthetic_summaries(tmp_path):
    rng = np.random.default_rng(2)
    de = rng.integers(20, 31, 12).astype(float)
    conv = _conv({"de": de, "ga": 3 * de, "hybrid": de / 2}, T=12)
    conv.update(cost={"targets": 12, "solves": 36, "wall_s": 1.5},
                hybrid_fabrik_stage_mismatch=0)
    conv["setting"].update(text="cold start", hybrid="h")
    md = "\n".join(S.section(conv, _comp([1.0, 1.1], [0.9, 1.0]), str(tmp_path)))
    assert (tmp_path / "ik_convergence.png").stat().st_size > 1000
    assert (tmp_path / "ik_complexity.png").stat().st_size > 1000
    assert "![Cold-start convergence](ik_convergence.png)" in md
    assert "| ga |" in md and "Cost: 12 targets, 36 batched solves, 1.5 s" in md
    assert "GA needs 3×" in md and "nan" not in md


# ----------------------------------------------------------------------------- end to end

@pytest.mark.slow
def test_convergence_end_to_end_writes_and_reloads(tmp_path):
    out = tmp_path / "out"
    got = S.run_convergence(_write(tmp_path, CONV), str(out))
    conv, comp = S.load_results(str(out))
    assert comp is None and conv["setting"] == got["setting"]
    assert conv["setting"]["targets"] == 4 and conv["setting"]["budget"] == 12
    assert conv["hybrid_fabrik_stage_mismatch"] == 0
    assert conv["setting"]["distance_to_solution_deg"]["min"] > 0
    with np.load(out / S.CONVERGENCE_CURVES) as z:
        assert z["curve_de"].shape == (4, 12) and z["evals_hybrid"].shape == (4, 12)
        # DE's best error never increases (greedy selection, objective = error)
        assert np.all(np.diff(z["curve_de"], axis=1) <= 1e-12)
        np.testing.assert_array_equal(z["evals_de"][0], 8 * (np.arange(1, 13) + 1))
        np.testing.assert_array_equal(
            S.plateau_index(z["curve_ga"], 1e-3), np.asarray(
                conv["solvers"]["ga"]["iterations_to_plateau"], dtype=float))
    assert set(conv["ratios"]) == {"de_vs_ga", "hybrid_vs_de"}
    rows = S.claim_rows(conv, None)
    assert [r["id"] for r in rows][:4] == list(CLAIM_IDS)[:4]
    assert all(r["verdict"] for r in rows)
    md = S.section(conv, None, str(tmp_path / "fig"))
    assert (tmp_path / "fig" / "ik_convergence.png").is_file() and md


@pytest.mark.slow
def test_complexity_end_to_end_writes_and_reloads(tmp_path):
    out = tmp_path / "out"
    got = S.run_complexity(_write(tmp_path, COMP), str(out))
    _, comp = S.load_results(str(out))
    assert comp["counts"] == got["counts"]
    assert comp["counts"]["de_evaluations_exact"] and comp["counts"]["fabrik_evaluations_exact"]
    assert len(comp["configs"]) == 6     # FABRIK n = 2, 3; DE (2,8,2) (3,8,2) (2,16,2) (2,8,4)
    for r in comp["configs"]:
        assert len(r["ms_per_solve"]) == 2 and all(t > 0 for t in r["ms_per_solve"])
    assert len(comp["slopes"]["de_gnd"]["per_repeat"]) == 2
    rows = {r["id"]: r for r in S.claim_rows(None, comp)}
    assert rows["de_complexity_gnd"]["verdict"] and rows["fabrik_complexity_joints"]["verdict"]
