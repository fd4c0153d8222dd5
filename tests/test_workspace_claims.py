"""Claims 2–4 of issue 29 (studies/workspace_claims.py, studies/ik_workspace.py):
the near_limits trajectory, the oscillation metric, the IK-only targets, the verdicts
from synthetic rows, the trace metric on a synthetic sweep folder and the two specs."""
from __future__ import annotations

import itertools
import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

from conftest import CONFIGS, REPO
from gimbal_jax.components import trajectories as T
from gimbal_jax.config import load_config
from gimbal_jax.studies import ik_workspace as W
from gimbal_jax.studies import workspace_claims as C
from gimbal_jax.model import chain_from_config
from gimbal_jax.names import TRAJECTORIES

NL = TRAJECTORIES.index("near_limits")


@pytest.fixture(scope="module")
def chain2():
    return chain_from_config(load_config(str(CONFIGS / "two_axis.yaml")).gimbal)


# ------------------------------------------------------------------ the trajectory

def test_near_limits_stays_inside_the_limits_and_comes_close(chain2):
    """Over a period, the exact joint angles (analytic IK, the same 10 m targets the loop
    tracks) stay inside the stops and come within 3.5° of azimuth's +170° and 2° of
    elevation's −45°."""
    import jax

    from gimbal_jax.solvers import analytic_ik

    t = np.linspace(0.0, T.PERIODS_S[NL], 2001)
    pts = np.stack([T.target_point(np.int32(NL), ti, xp=np) for ti in t])
    q = np.degrees(np.asarray(jax.vmap(lambda x: analytic_ik(chain2, x, jnp.zeros(2))[0])(
        jnp.asarray(pts))))
    lim = np.degrees(np.asarray(chain2.limits))
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    assert 0.0 < lim[0, 1] - q[:, 0].max() < 3.5
    assert 0.0 < q[:, 1].min() - lim[1, 0] < 2.0


def test_near_limits_same_in_numpy_and_jax_and_traced():
    """One law: NumPy, jax.numpy with a concrete index and with a traced index agree."""
    import jax

    t = np.linspace(0.0, 9.0, 97)
    a_np, e_np = T.angles_deg(np.int32(NL), t, np)
    a_j, e_j = T.angles_deg(jnp.int32(NL), jnp.asarray(t), jnp)
    a_tr, e_tr = jax.jit(lambda k, tt: T.angles_deg(k, tt, jnp))(jnp.int32(NL), jnp.asarray(t))
    for a, e in ((a_j, e_j), (a_tr, e_tr)):
        np.testing.assert_allclose(np.asarray(a), a_np, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(e), e_np, rtol=0, atol=1e-12)
    a0, da, e0, de, f = T.NEAR_LIMITS
    np.testing.assert_allclose(a_np, a0 + da * np.sin(2 * math.pi * f * t), atol=1e-12)
    assert T.PERIODS_S[NL] == pytest.approx(1.0 / f)
    assert T.reversal_times("near_limits", 8.0) == []


def test_existing_trajectories_keep_their_indices_and_values():
    """Adding near_limits at the end changed no other trajectory: the first five keep
    their index and the closed forms of the module docstring, under a traced index too
    (a sweep of all five before and after the change gave bit-identical results.json
    and traces.npz: measured when it was added)."""
    import jax

    assert TRAJECTORIES[:5] == ("sinusoidal", "circular", "step", "moving20", "moving45")
    t = np.linspace(0.0, 7.0, 71)
    want = {0: (30 * np.sin(2 * math.pi * 0.25 * t), 10 + 0 * t),
            1: (20 * np.cos(2 * math.pi * 0.2 * t), 10 + 20 * np.sin(2 * math.pi * 0.2 * t)),
            2: (np.where(t >= 0.5, 10.0, 0.0), 5 + 0 * t)}
    traced = jax.jit(lambda k, tt: T.angles_deg(k, tt, jnp))
    for k in range(5):
        a, e = T.angles_deg(np.int32(k), t, np)
        if k in want:
            np.testing.assert_allclose(a, want[k][0], atol=1e-12)
            np.testing.assert_allclose(e, want[k][1], atol=1e-12)
        at, et = traced(jnp.int32(k), jnp.asarray(t))     # XLA's libm: to rounding
        np.testing.assert_allclose(np.asarray(at), a, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(et), e, rtol=0, atol=1e-12)


# ------------------------------------------------------------------ the metric

def test_oscillation_metric_on_synthetic_sequences():
    t = np.arange(50, dtype=float)
    line = W.oscillation(3.0 + 0.2 * t)
    assert line["d2_rms"] == pytest.approx(0.0, abs=1e-12) and line["reversals"] == 0
    parab = W.oscillation(0.5 * t ** 2)                     # Δ² = 1 everywhere
    assert parab["d2_rms"] == pytest.approx(1.0) and parab["reversals"] == 0
    alt = W.oscillation(0.01 * (-1.0) ** t)                 # ±a alternation: |Δ²| = 4a
    assert alt["d2_rms"] == pytest.approx(0.04) and alt["reversals"] == 48
    assert alt["steps"] == 49
    # two columns add their reversals; the dead band hides increments of float noise
    two = W.oscillation(np.stack([0.01 * (-1.0) ** t, 1e-7 * (-1.0) ** t], 1), deadband=1e-5)
    assert two["reversals"] == 48
    assert W.oscillation(np.stack([(-1.0) ** t] * 2, 1))["reversals"] == 96
    assert math.isnan(W.oscillation([1.0, 2.0])["d2_rms"])
    with pytest.raises(ValueError):
        W.oscillation(np.zeros((3, 2, 2)))


def test_ik_workspace_targets(chain2):
    """The grid covers every cell inside the margin, each near-limit target has one joint
    within [0.25, 3]° of a stop (every stop its share), and a target is reachable with
    zero error at its joint angles."""
    from gimbal_jax.model.geometry import pointing_error

    rng = np.random.default_rng(0)
    lim = np.asarray(chain2.limits, float)
    g = W.grid_angles(lim, 4, rng)
    m = math.radians(W.INTERIOR_MARGIN_DEG)
    assert g.shape == (16, 2)
    assert np.all(g >= lim[:, 0] + m) and np.all(g <= lim[:, 1] - m)
    cell = np.floor((g - (lim[:, 0] + m)) / ((lim[:, 1] - lim[:, 0] - 2 * m) / 4))
    assert len({tuple(c) for c in cell.astype(int)}) == 16
    q = W.near_limit_angles(lim, 40, rng)
    gap = np.degrees(np.minimum(q - lim[:, 0], lim[:, 1] - q))
    assert np.all(gap.min(1) >= W.NEAR_LIMIT_MIN_DEG - 1e-9)
    assert np.all(gap.min(1) <= W.NEAR_LIMIT_DEG + 1e-9)
    stops = [(int(np.argmin(gp)), bool(q[i, np.argmin(gp)] > 0)) for i, gp in enumerate(gap)]
    assert {s: stops.count(s) for s in set(stops)} == {(j, u): 10 for j in (0, 1)
                                                      for u in (False, True)}
    tg = W.targets_at(chain2, q)
    err = [float(pointing_error(chain2, jnp.asarray(qi), jnp.asarray(ti))) for qi, ti in
           zip(q, tg)]
    assert max(err) < 1e-9


@pytest.mark.slow
def test_ik_workspace_runs_small():
    """A tiny check end to end (FABRIK only, 2 runs × 4 targets, 0.4 s of tracking):
    JSON-able, one value per run everywhere, FABRIK's cold workspace solves within its
    tolerance (1e-4 rad), positive times per solve on two and three axes, and its
    tracking of circular without excess reversals."""
    r = W.ik_workspace(str(CONFIGS / "two_axis.yaml"), str(CONFIGS / "three_axis.yaml"),
                       solvers=("fabrik",), seeds=2, grid_per_axis=2, track_duration_s=0.4)
    json.dumps(r)
    ws = r["spread"]["fabrik"]["workspace"]["cold"]
    assert all(len(v) == 2 for v in ws.values())
    assert max(ws["max_deg"]) <= math.degrees(1e-4) * 1.01
    tu = r["time_us"]["fabrik"]
    assert len(tu["two_axis"]) == len(tu["three_axis"]) == 2
    assert min(tu["two_axis"] + tu["three_axis"]) > 0
    trk = r["tracking"]["fabrik"]["circular"]
    assert len(trk["d2_rms_deg"]) == 2 and all(np.isfinite(trk["d2_rms_deg"]))
    assert trk["reversals"] == trk["reversals_exact"]


# ------------------------------------------------------------------ the verdicts

SCEN = ("S1", "S2", "S3")
PAPER_TRAJ = ("circular", "sinusoidal", "step", "moving45")
SEEDS = (0, 1, 2, 3)


def _noise(*key) -> float:
    """A deterministic factor near 1 per (scenario, trajectory, seed): shared by every
    solver of a cell, as common random numbers make it."""
    h = sum(ord(c) * (i + 1) for i, c in enumerate(repr(key)))
    return 1.0 + 0.05 * math.sin(h)


def _rows(level, trajectories=PAPER_TRAJ, metric="los_error_deg", extra=None):
    """Rows for every solver × scenario × trajectory × seed: metric = level(solver,
    trajectory) × the cell's noise × a tiny per-run jitter."""
    out = []
    for s, sc, tr, sd in itertools.product(C.SOLVERS, SCEN, trajectories, SEEDS):
        jit = 1.0 + 0.002 * math.cos(7 * sd + len(s) + len(tr))
        r = {"solver": s, "scenario": sc, "trajectory": tr, "seed": sd,
             "case": len(out), metric: level(s, tr) * _noise(sc, tr, sd) * jit}
        if extra:
            r.update(extra(s, tr, r))
        out.append(r)
    return out


BASE = {"fabrik": 1.0, "de": 2.0, "hybrid": 1.5, "pso": 3.0, "ga": 2.5}


def test_fabrik_best_continuous_holds_and_fails():
    rows = _rows(lambda s, tr: BASE[s])
    r = C.claim_rows(rows, None, None, None)[0]
    assert r["id"] == "fabrik_best_continuous" and r["verdict"] == "holds"
    # hybrid lower on the continuous ones: the ordering fails, naming it
    rows = _rows(lambda s, tr: 0.5 if (s == "hybrid" and tr in C.CONTINUOUS) else BASE[s])
    v = C.claim_rows(rows, None, None, None)[0]["verdict"]
    assert v.startswith("does not hold") and "hybrid" in v
    # FABRIK's lead only on the non-continuous trajectories does not count
    rows = _rows(lambda s, tr: BASE[s] if tr in ("step", "moving45") else
                 (2.0 if s == "fabrik" else 1.0))
    assert C.claim_rows(rows, None, None, None)[0]["verdict"].startswith("does not hold")


def _revlim(level_rev, level_nl):
    def extra(s, tr, r):
        return {"reversal_peak_deg": (level_rev(s) * _noise(tr, r["seed"], r["scenario"])
                                      if tr != "near_limits" else None)}
    return _rows(lambda s, tr: level_nl(s) if tr == "near_limits" else 1.0,
                 trajectories=("moving20", "moving45", "near_limits"), extra=extra)


def test_de_best_abrupt():
    lv = {"fabrik": 2.0, "de": 1.0, "hybrid": 1.8, "pso": 3.0, "ga": 2.5}
    rows = _revlim(lambda s: lv[s], lambda s: lv[s])
    r = C.claim_rows(None, None, rows, None)[1]
    assert r["id"] == "de_best_abrupt" and r["verdict"] == "holds"
    assert "moving45 reversal peak" in r["ours"] and "near_limits LOS error" in r["ours"]
    # DE tied with the hybrid near the limits: not shown, naming that comparison
    rows = _revlim(lambda s: lv[s], lambda s: 1.0 if s in ("de", "hybrid") else lv[s])
    v = C.claim_rows(None, None, rows, None)[1]["verdict"]
    assert v.startswith("not shown") and "hybrid (near_limits LOS error)" in v


def test_dof_ranking_consistent():
    two = _rows(lambda s, tr: BASE[s])
    three = _rows(lambda s, tr: 1.3 * BASE[s])
    r = C.claim_rows(two, three, None, None)[2]
    assert r["id"] == "dof_ranking_consistent" and r["verdict"] == "holds"
    assert "10 of 10 pairs ordered" in r["ours"]
    swapped = _rows(lambda s, tr: {"pso": 2.5, "ga": 3.0}.get(s, BASE[s]))
    v = C.claim_rows(two, swapped, None, None)[2]["verdict"]
    assert v.startswith("does not hold") and "pso vs ga" in v
    # a pair tied on both: consistent, and listed
    tied = _rows(lambda s, tr: 1.0 if s in ("fabrik", "hybrid") else BASE[s])
    r = C.claim_rows(tied, tied, None, None)[2]
    assert r["verdict"] == "holds" and "tied on two axes: fabrik/hybrid" in r["ours"]
    # every pair tied on two axes and ordered on three: the relations changed
    flat = _rows(lambda s, tr: 1.0, extra=lambda s, tr, r: {
        "los_error_deg": _noise(r["scenario"], tr, r["seed"])})      # the same for all
    v = C.claim_rows(flat, three, None, None)[2]["verdict"]
    assert v.startswith("does not hold (10 of 10 comparisons change") and \
        "no difference → lower" in v
    # tied on both: holds
    assert C.claim_rows(flat, flat, None, None)[2]["verdict"] == "holds"


def _ik_ws(ratio=1.5, sd_de=0.5, sd_fab=1.0, osc_de=0.1, osc_fab=1.0):
    n = 8
    j = [1.0 + 0.01 * math.sin(i) for i in range(n)]
    spread = {s: {st: {c: {"mean_deg": [1.0] * n,
                           "sd_deg": [(sd_de if s == "de" else sd_fab) * x for x in j],
                           "p95_deg": [2.0] * n, "max_deg": [3.0] * n}
                       for c in ("cold", "warm")} for st in ("workspace", "near_limits")}
              for s in ("fabrik", "de")}
    time_us = {s: {"two_axis": [100.0 * x for x in j],
                   "three_axis": [100.0 * ratio * x * (1 + 0.003 * (-1) ** i)
                                  for i, x in enumerate(j)]} for s in ("fabrik", "de")}
    track = {s: {tr: {"d2_rms_deg": [(osc_de if s == "de" else osc_fab)
                                     * (0.2 if tr == "circular" else 1.0) * x for x in j],
                      "reversals": [4] * n, "reversals_exact": [4] * n,
                      "error_deg": [0.01] * n}
                 for tr in ("near_limits", "circular")} for s in ("fabrik", "de")}
    return {"settings": {"seeds": n, "grid_targets": 64, "near_limit_targets": 64,
                         "near_limit_deg": [0.25, 3.0], "track_duration_s": 8.0,
                         "ik_rate_hz": 50.0},
            "spread": spread, "time_us": time_us, "tracking": track, "cost_s": 1.0}


def test_dof_time_increase_against_three_halves():
    r = C.claim_rows(None, None, None, _ik_ws(ratio=1.5))[3]
    assert r["id"] == "dof_time_increase"
    assert r["verdict"] == "fabrik: holds; de: holds"
    v = C.claim_rows(None, None, None, _ik_ws(ratio=1.0))[3]["verdict"]
    assert v == ("fabrik: does not hold (no difference shown); "
                 "de: does not hold (no difference shown)")
    v = C.claim_rows(None, None, None, _ik_ws(ratio=3.0))[3]["verdict"]
    assert v.startswith("fabrik: holds only in direction")


def test_de_consistent_workspace():
    r = C.claim_rows(None, None, None, _ik_ws(sd_de=0.5, sd_fab=1.0))[4]
    assert r["id"] == "de_consistent_workspace" and r["verdict"] == "holds"
    v = C.claim_rows(None, None, None, _ik_ws(sd_de=2.0, sd_fab=1.0))[4]["verdict"]
    assert v.startswith("does not hold") and "fabrik (workspace, cold start)" in v


def test_fabrik_oscillation_near_limits():
    def extra(s, tr, r):
        return {C.OSC_METRIC: (3.0 if s == "fabrik" else 1.0) * _noise(r["seed"], r["scenario"])}
    rows = _rows(lambda s, tr: 1.0, trajectories=("near_limits",), extra=extra)
    r = C.claim_rows(None, None, rows, _ik_ws(osc_de=0.1, osc_fab=1.0))[5]
    assert r["id"] == "fabrik_oscillation_near_limits" and r["verdict"] == "holds"
    assert "near_limits higher than circular" in r["ours"]
    v = C.claim_rows(None, None, rows, _ik_ws(osc_de=3.0, osc_fab=1.0))[5]["verdict"]
    assert v.startswith("does not hold") and "IK only" in v


def test_missing_inputs_are_not_tested_and_the_section_renders():
    rows = C.claim_rows(None, None, None, None)
    assert [r["id"] for r in rows] == list(C.IDS)
    assert all(r["verdict"].startswith("not tested (") for r in rows)
    md = C.section(_rows(lambda s, tr: BASE[s]), _rows(lambda s, tr: 1.2 * BASE[s]),
                   _revlim(lambda s: BASE[s], lambda s: BASE[s]), _ik_ws())
    text = "\n".join(md)
    assert "**Comparisons.**" in text and "**Two against three axes**" in text
    assert "**IK precision across the workspace**" in text and "**Oscillation" in text
    assert "fabrik lower than de" in text       # a comparison reading, by the rule
    assert "than hybrid" not in text.split("no difference shown")[-1][:12]


# ------------------------------------------------------------------ the trace metric

def test_trace_oscillation_on_a_synthetic_folder(tmp_path):
    """LOS on the target (plus a constant offset) reads 0; a ±a elevation alternation at
    the trace rate reads 4a."""
    from gimbal_jax.experiments.report import target_path

    duration, n = 2.0, 200
    t = (np.arange(n) + 1) * duration / n
    rows, azel = [], []
    for case, (tr, seed, a) in enumerate([("near_limits", 0, 0.0), ("near_limits", 1, 0.01),
                                          ("moving45", 2, 0.0)]):
        tgt, _ = target_path(tr, seed, t)
        los = tgt.astype(np.float64) + np.array([0.2, -0.1])
        los[:, 1] += a * (-1.0) ** np.arange(n)
        azel.append(los)
        rows.append({"solver": "fabrik", "scenario": "S1", "trajectory": tr, "seed": seed,
                     "case": case})
    (tmp_path / "results.json").write_text(json.dumps(rows))
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"spec": {"simulation": {"duration_s": duration}}}))
    np.savez(tmp_path / "traces.npz", case_id=np.arange(3), trace_deg=np.zeros((3, n)),
             los_azel_deg=np.stack(azel))
    got = C.with_trace_oscillation(rows, str(tmp_path))
    osc = [g[C.OSC_METRIC] for g in got]
    assert osc[0] < 1e-5 and osc[2] < 2e-4
    assert osc[1] == pytest.approx(0.04, rel=1e-3)


# ------------------------------------------------------------------ the specs

@pytest.mark.parametrize("name,cases,trajs", [
    ("three_axis.yaml", 180, ("circular", "sinusoidal", "step", "moving45")),
    ("reversals_limits.yaml", 135, ("moving20", "moving45", "near_limits"))])
def test_specs_load_and_expand(name, cases, trajs):
    """The specs expand (without running) to the paper design: every solver, S1–S3, the
    paper's seeds and simulation settings; three_axis.yaml is paper.yaml on the
    three-axis config."""
    from gimbal_jax.experiments.run import plan
    from gimbal_jax.experiments.spec import load_spec

    sp, base, cfg, groups = plan(str(REPO / "sweeps" / name))
    paper, _ = load_spec(str(REPO / "sweeps" / "paper.yaml"))
    assert sum(len(g.rows) for g in groups) == cases
    assert tuple(sp.trajectories) == trajs
    assert tuple(sp.solvers) == tuple(paper.solvers) and tuple(sp.scenarios) == ("S1", "S2", "S3")
    assert sp.seed_list == paper.seed_list and sp.simulation == paper.simulation
    assert cfg.gimbal.n_joints == (3 if name.startswith("three") else 2)
    if name.startswith("three"):
        assert tuple(sp.trajectories) == tuple(paper.trajectories)


def test_numpy_twin_tracks_near_limits_as_the_jax_loop():
    """One law on both sides: the NumPy closed-loop twin (twin/closed_loop.py, which the
    hardware loop's planner shares) tracks near_limits as the JAX loop does (float64,
    60 steps, the analytic solver; as tests/test_sim.py does for circular)."""
    from gimbal_jax.model.plant import plant_model_from_config, plant_model_to_numpy
    from gimbal_jax.sim import SimSpec, default_gains, make_cases, run_batch
    from gimbal_jax.solvers import get_solver
    from gimbal_jax.twin import closed_loop as npl

    plant64 = plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"),
                                      dtype=jnp.float64)
    spec = SimSpec(solver="analytic", duration_s=0.06, trace_every=1)
    cases = make_cases(plant64, get_solver("analytic").default_params(), scenarios=("S1",),
                       trajectories=("near_limits",), seeds=(3,))
    jx = run_batch(spec, cases, chunk_size=1)
    g = {k: np.asarray(v, np.float64) for k, v in default_gains(2)._asdict().items()}
    twin = npl.simulate(plant_model_to_numpy(plant64), g, scenario=1, trajectory=NL, seed=3,
                        n_steps=60)
    np.testing.assert_allclose(np.degrees(twin["errors_rad"]), np.asarray(jx.trace_deg[0]),
                               rtol=1e-6, atol=1e-9)
    assert np.all(np.isfinite(jx.trace_deg[0]))
