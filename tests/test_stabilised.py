"""Issue 12: setpoint predictors, the stabilised controller, its linear design model and
``gimbal-jax tune`` (gradients, guard rails, resume)."""
from __future__ import annotations

import argparse
import json
import math
import os

import numpy as np
import pytest

from conftest import assert_one_line_error
from gimbal_jax.components import predictor as P
from gimbal_jax.components.stabilised import StabGains, stab_init, stab_step

STAB_CFG = os.path.join(os.path.dirname(__file__), "..", "configs", "gimbal",
                        "two_axis_stabilised.yaml")


# ----------------------------------------------------------------------------- predictors

def _run_predictor(kind, z_of_t, T=0.02, k=6, params=None):
    params = params or P.default_predictor_params()
    s = P.predictor_init(np.asarray([z_of_t(-2 * T)]), np)
    s = P.PredictorState(x=np.asarray([z_of_t(-T)]),
                         v=np.asarray([(z_of_t(-T) - z_of_t(-2 * T)) / T]),
                         a=np.zeros(1), z1=np.asarray([z_of_t(-T)]),
                         z2=np.asarray([z_of_t(-2 * T)]))
    for i in range(k):
        s = P.predictor_update(kind, params, s, np.asarray([z_of_t(i * T)]), T, np)
    return s, (k - 1) * T


@pytest.mark.parametrize("kind, poly, exact", [
    (P.HOLD, lambda t: 0.3, True),
    (P.CV, lambda t: 0.3 + 2.0 * t, True),
    (P.CA, lambda t: 0.3 + 2.0 * t - 5.0 * t * t, True),
    (P.CV, lambda t: 0.3 + 2.0 * t - 5.0 * t * t, False),
])
def test_predictors_exact_on_their_model(kind, poly, exact):
    s, t0 = _run_predictor(kind, poly)
    for tau in (0.0, 0.007, 0.019):
        q, qd, _ = P.predictor_output(s, tau)
        err = abs(float(q[0]) - poly(t0 + tau))
        # every kind passes through the last IK solution at τ = 0
        assert (err < 1e-9) == (exact or tau == 0.0), (P.PREDICTORS[kind], tau, err)


def test_alpha_beta_converges_on_a_ramp_and_kalman_gains():
    ramp = lambda t: 0.1 + 1.5 * t
    s, t0 = _run_predictor(P.ALPHA_BETA, ramp, k=200)
    assert abs(float(s.v[0]) - 1.5) < 1e-6 and abs(float(s.x[0]) - ramp(t0)) < 1e-8
    for lam in (0.1, 1.0, 7.0):
        a, b = P.kalman_gains(np.asarray(lam), np)
        # the steady-state Kalman gains satisfy Kalata's λ² = β² / (1 − α)
        assert 0 < a < 1 and 0 < b < 2
        assert math.isclose(float(b * b / (1 - a)), lam * lam, rel_tol=1e-9)
    s2, _ = _run_predictor(P.KALMAN, ramp, k=200,
                           params=P.PredictorParams(0.5, 0.2, np.asarray(1.0)))
    assert abs(float(s2.v[0]) - 1.5) < 1e-6


# ----------------------------------------------------------------------------- controller

def _gains(n=2, **kw):
    base = dict(kp_pos=60.0, ki_pos=400.0, k_ff=1.0, kp_rate=250.0, ki_rate=8000.0, k_acc=1.0,
                dob_hz=50.0, k_grav=1.0, k_fric=1.0, inertia_n=3e-4, coulomb_n=5e-3,
                viscous_n=1e-3, fric_width=1e-3, omega_max=4.0, ref_hz=50.0, accel_max=1e6, v_max=12.0)
    base.update(kw)
    return StabGains(**{k: np.full(n, v) for k, v in base.items()})


def test_stab_step_numpy_equals_jax_and_anti_windup():
    import jax.numpy as jnp
    rng = np.random.default_rng(0)
    g = _gains()
    s = stab_init(np.zeros(2), np.zeros(2), np.zeros(2), np)
    for k in range(20):   # the same state into both (float32 JAX against float64 NumPy)
        q, w, r, rd, rdd, tg = (rng.normal(size=2) * 1e-2 for _ in range(6))
        sj = type(s)(*(jnp.asarray(x, jnp.float32) for x in s))
        vj, sj, _ = stab_step(g, sj, jnp.asarray(q, jnp.float32), jnp.asarray(w, jnp.float32),
                              r, rd, rdd, tg, 2.5e-4, 1.0, 10.0, 0.3, 0.3, jnp)
        v, s, sat = stab_step(g, s, q, w, r, rd, rdd, tg, 2.5e-4, 1.0, 10.0, 0.3, 0.3, np)
        np.testing.assert_allclose(np.asarray(vj), v, rtol=1e-4, atol=1e-4)
        for a_, b_ in zip(sj, s):
            np.testing.assert_allclose(np.asarray(a_), b_, rtol=1e-4, atol=1e-6)
    # a large error saturates the voltage; the rate integrator then holds
    s0 = stab_init(np.zeros(2), np.full(2, 1.0), np.zeros(2), np)
    args = (np.zeros(2), np.zeros(2), np.full(2, 1.0), np.zeros(2), np.zeros(2), np.zeros(2),
            2.5e-4, 1.0, 10.0, 0.3, 0.3, np)
    v, s1, sat = stab_step(g, s0, *args)      # ω_max clamps the track loop: ∫e holds
    assert not np.any(sat) and np.all(s1.int_pos == 0.0) and np.all(s1.int_rate > 0)
    v, s1, sat = stab_step(g._replace(omega_max=np.full(2, 40.0)), s0, *args)
    assert np.all(sat) and np.all(v == 12.0) and np.all(s1.int_rate == 0.0)
    # the reference governor: a setpoint step is followed at no more than a_max
    s0 = stab_init(np.zeros(2), np.zeros(2), np.zeros(2), np)
    v, s1, sat = stab_step(g._replace(accel_max=np.full(2, 400.0)), s0, *args)
    np.testing.assert_allclose(s1.ref_rate, 400.0 * 2.5e-4)
    np.testing.assert_allclose(s1.ref, 0.5 * 400.0 * 2.5e-4 ** 2)
    # r = q̂ this period: only the acceleration feed-forward J_n a_max acts (C3)–(C4)
    assert not np.any(sat)
    np.testing.assert_allclose(v, 10.0 * 3e-4 * 400.0 / 0.3 + 0.3 * 0.0, rtol=1e-9)


# ----------------------------------------------------------------------------- linear model

@pytest.fixture(scope="module")
def design_problem():
    from gimbal_jax.config import load_config
    from gimbal_jax.config.schema import parse
    from gimbal_jax.model.plant import plant_model_from_config
    from gimbal_jax.sim.controller import controller_from_config
    from gimbal_jax.tune import design
    from gimbal_jax.tune.spec import TuneSpec
    cfg = load_config(STAB_CFG)
    plant = plant_model_from_config(cfg)
    dt = 1.0 / cfg.hardware.control_rate_hz
    ctl = controller_from_config(cfg, plant, dt)
    sp = parse(TuneSpec, {"base_config": STAB_CFG, "objective": {"uncertainty": 0.0}})
    return design.build(sp, cfg, plant, ctl.gains, dt, 1)


def test_dlyap_doubling_matches_the_series():
    import jax.numpy as jnp
    from gimbal_jax.tune.linear import dlyap
    rng = np.random.default_rng(1)
    a = rng.normal(size=(5, 5))
    a *= 0.9 / np.max(np.abs(np.linalg.eigvals(a)))
    q = np.eye(5)
    x = np.zeros((5, 5))
    ak = np.eye(5)
    for _ in range(3000):
        x += ak @ q @ ak.T
        ak = a @ ak
    np.testing.assert_allclose(np.asarray(dlyap(jnp.asarray(a), jnp.asarray(q))), x,
                               rtol=2e-3, atol=2e-3)


def test_design_loss_gradient_matches_finite_differences(design_problem):
    import jax.numpy as jnp
    prob, _, _ = design_problem
    theta = {k: jnp.asarray(v, jnp.float32) for k, v in prob.theta0.items()}
    (loss, _), grads = prob.loss(theta)
    assert np.isfinite(float(loss))
    # a small step: the ρ term is a max over eigenvalues and relu'd, piecewise smooth; at
    # the shipped gains a step of 1e-2 in kp_pos[0] crosses its kink (measured)
    h = 2e-3
    for k, j in (("kp_rate", 1), ("kp_pos", 0), ("ki_rate", 1)):
        up = dict(theta, **{k: theta[k].at[j].add(h)})
        dn = dict(theta, **{k: theta[k].at[j].add(-h)})
        fd = (float(prob.loss(up)[0][0]) - float(prob.loss(dn)[0][0])) / (2 * h)
        g = float(grads[k][j])
        assert abs(g - fd) <= 0.05 * abs(fd) + 1e-3, (k, j, g, fd)


def test_linear_loop_spectral_radius_matches_eigenvalues(design_problem):
    """The design model's ρ equals numpy's eigenvalues of its own Φ (jacfwd of one step)."""
    prob, figs_of, rho_step = design_problem
    f = figs_of(prob.theta0)
    assert len(f) == 2
    for fj in f:
        assert 0.9 < float(fj.rho) < 1.0       # stable, with slow integrator modes
    assert math.isclose(rho_step, 0.97 ** 0.25, rel_tol=1e-12)


# ----------------------------------------------------------------------------- tune CLI

def _spec(tmp_path, text, name="spec.yaml"):
    p = tmp_path / name
    p.write_text(text.replace("BASE", os.path.abspath(STAB_CFG)))
    return str(p)


def _main(argv, capsys):
    from gimbal_jax.cli.main import main
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_tune_rejects_malformed_specs(tmp_path, capsys):
    cases = {
        "base_config: BASE\noptimizer: {steps: -3}\n": "optimizer.steps",
        "base_config: BASE\nparameters: [kp_rate, kp_bogus]\n": "parameters[1]",
        "base_config: BASE\noptimizer: {name: newton}\n": "optimizer.name",
        "base_config: nowhere.yaml\n": "base_config",
        "base_config: BASE\nvalidation: {scenarios: [S9]}\n": "validation.scenarios[0]",
        "base_config: [\n": "invalid YAML",
    }
    for i, (text, where) in enumerate(cases.items()):
        rc, out, err = _main(["tune", _spec(tmp_path, text, f"s{i}.yaml"),
                              "--out", str(tmp_path / f"o{i}")], capsys)
        assert rc == 2 and where in err and "Traceback" not in err, (text, err)
        assert err.count("\n") == 1
    # a paper-hardware config: the cascaded controller is not what tune tunes
    paper = os.path.join(os.path.dirname(STAB_CFG), "two_axis.yaml")
    p = tmp_path / "paper.yaml"
    p.write_text(f"base_config: {paper}\n")
    rc, _, err = _main(["tune", str(p), "--out", str(tmp_path / "op")], capsys)
    assert rc == 2 and "controller.kind" in err


def test_tune_starts_from_an_unstable_loop_and_a_nan_loss_stops_with_its_step(tmp_path, capsys):
    """Gains that make the loop unstable give a finite loss whose ρ term is large (the
    variance sums run on Φ scaled below ρ = 1: tune/linear.RHO_CAP), so the tuner can
    start there; a loss that is not finite still stops with the step and parameters."""
    import json

    import jax.numpy as jnp
    import yaml

    from gimbal_jax.tune.design import Problem
    from gimbal_jax.tune.optimise import TuneError, optimise
    from gimbal_jax.tune.spec import Optimizer
    cfg = tmp_path / "unstable.yaml"
    data = yaml.safe_load(open(STAB_CFG))
    data["controller"]["gains"]["kp_rate"] = 200000.0
    cfg.write_text(yaml.safe_dump(data))
    spec = _spec(tmp_path, f"base_config: {cfg}\noptimizer: {{steps: 3}}\n"
                         "objective: {uncertainty: 0.0}\n")   # the nominal plant alone
    rc, _, err = _main(["tune", spec, "--out", str(tmp_path / "o"), "--no-validate"], capsys)
    assert rc == 0, err
    h = json.load(open(tmp_path / "o" / "history.json"))
    assert np.isfinite(h[0]["loss"]) and h[0]["rho"] > 50.0, h[0]

    def nan_loss(theta):
        bad = jnp.sum(theta["kp_rate"]) * jnp.nan
        return (bad, {"s2": bad}), {"kp_rate": theta["kp_rate"]}
    z = {"kp_rate": np.zeros(2)}
    prob = Problem(("kp_rate",), z, z, z, None, nan_loss, ("s2",))
    with pytest.raises(TuneError, match=r"step 0: the loss is nan .*kp_rate=\[1\.0, 1\.0\]"):
        optimise(prob, Optimizer(steps=2), str(tmp_path / "n"), fingerprint="x",
                 checkpoint_every=5)


def test_tune_interrupt_then_resume_equals_one_run(tmp_path, capsys):
    from gimbal_jax.cli import tune as cli_tune
    from gimbal_jax.tune.optimise import TuneError
    spec = _spec(tmp_path, "base_config: BASE\noptimizer: {steps: 6}\n"
                           "objective: {uncertainty: 0.0}\ncheckpoint_every: 2\n")
    ns = lambda out: argparse.Namespace(spec=spec, out=str(out), restart=False,
                                        no_validate=True, json=False, no_cache=False,
                                        x64=False)
    with pytest.raises(TuneError) as e:
        cli_tune.run(ns(tmp_path / "a"), stop_after=3)
    assert e.value.exit_code == 130 and "resume" in str(e.value)
    assert os.path.exists(tmp_path / "a" / "checkpoint.npz")
    # a checkpoint written by another version is not resumed (a copy of it, edited)
    import shutil
    shutil.copytree(tmp_path / "a", tmp_path / "c")
    ck = tmp_path / "c" / "checkpoint.npz"
    with np.load(ck) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    meta["versions"] = dict(meta["versions"], gimbal_jax="0.0.1")
    arrays["meta"] = np.asarray(json.dumps(meta))
    np.savez(ck, **arrays)
    rc, out, err = _main(["tune", spec, "--out", str(tmp_path / "c"), "--no-validate"], capsys)
    assert_one_line_error(rc, err, "was written by gimbal_jax 0.0.1", "this is gimbal_jax ",
                          "--restart")
    rc, out, err = _main(["tune", spec, "--out", str(tmp_path / "a"), "--no-validate"], capsys)
    assert rc == 0 and "resuming" in out + err
    rc, _, _ = _main(["tune", spec, "--out", str(tmp_path / "b"), "--no-validate"], capsys)
    ha = json.load(open(tmp_path / "a" / "history.json"))
    hb = json.load(open(tmp_path / "b" / "history.json"))
    assert [h["loss"] for h in ha] == [h["loss"] for h in hb] and len(ha) == 6
    assert open(tmp_path / "a" / "tuned.yaml").read().split("\n", 1)[1] == \
        open(tmp_path / "b" / "tuned.yaml").read().split("\n", 1)[1]
    # the tuned config loads and keeps the stabilised controller
    from gimbal_jax.config import load_config
    c = load_config(tmp_path / "b" / "tuned.yaml")
    assert c.controller.kind == "stabilised" and c.controller.given()["kp_rate"]


# ----------------------------------------------------------------------------- report sections

def _rows(solver, sc, tr, base, n=8, **extra):
    import zlib
    rng = np.random.default_rng(zlib.crc32(f"{solver}/{sc}/{tr}".encode()))
    return [dict(solver=solver, scenario=sc, trajectory=tr, seed=s,
                 los_error_deg=base * (1 + 0.05 * rng.normal()), electrical_energy_J=1.0,
                 saturated_steps=extra.get("sat", 0), winding_over_limit=0.0,
                 current_rms_over_rated=0.2, ik_error_rad=extra.get("ik", 1e-7),
                 ik_iterations=3.0) for s in range(n)]


def test_stabilised_sections_from_rows():
    from gimbal_jax.experiments import stabilised as st
    stab = (_rows("hybrid", "none", "circular", 0.001) + _rows("hybrid", "S2", "circular", 0.02)
            + _rows("hybrid", "S1", "circular", 0.02)            # above its 0.01 target
            + _rows("hybrid", "S3", "circular", 0.004, sat=2)    # below, but saturates
            + _rows("de", "none", "circular", 0.004, ik=3e-5) + _rows("de", "S2", "circular", 0.021, ik=3e-5)
            + _rows("de", "S1", "circular", 0.02, ik=3e-5) + _rows("de", "S3", "circular", 0.0045, ik=3e-5))
    paper = _rows("hybrid", "S2", "circular", 1.1, n=3)
    md, res = st.targets(stab)
    verdict = {(r["scenario"], r["trajectory"]): r["ok"] for r in res}
    assert verdict[("none", "circular")] and verdict[("S2", "circular")]
    assert not verdict[("S1", "circular")] and not verdict[("S3", "circular")]
    assert "2 of 4 targets met" in "\n".join(md)
    side = "\n".join(st.side_by_side(paper, stab))
    assert "| S2 | circular |" in side and "× |" in side and "(n=3)" in side
    comp = "\n".join(st.solver_comparison(stab))
    assert "| none | circular | de |" in comp and "**de**" in comp
    assert "visible part of the loop's error budget" in comp      # DE: 3e-5 rad vs 0.004°
    rows = [dict(r, **{"plant.backlash_width": bw}) for bw, base in ((0.0, 0.001), (0.017, 0.5))
            for r in _rows("analytic", "S2", "circular", base, n=4)]
    b = "\n".join(st.budget(rows, ["plant.backlash_width"], ["designed", "free play"],
                            scenarios=("S2",)))
    assert b.count("| designed | 0.00") == 1 and b.count("| free play | 0.4") + b.count("| free play | 0.5") == 1


def test_predictor_parameters_tuned_by_gradients():
    """alpha-beta on the circular target: Adam lowers the reference error, and the
    gradient agrees with a finite difference."""
    import jax
    import jax.numpy as jnp
    from gimbal_jax.config import load_config
    from gimbal_jax.model.chain import chain_from_config
    from gimbal_jax.tune import predictor as tp
    from gimbal_jax.config.controller import PredictorParams
    chain = chain_from_config(load_config(STAB_CFG).gimbal)
    dt, ik_every = 1e-3, 20
    q = tp.reference_angles(chain, ("circular",), 2.0, dt, 10.0)
    th = jnp.asarray(tp.initial_theta("alpha_beta", PredictorParams(0.3, 0.05)), jnp.float32)
    # jitted: run eagerly, the scan's surroundings compile op by op (seconds of tiny programs)
    f = jax.jit(lambda t: tp.reference_error("alpha_beta", t, q, ik_every, dt))
    g = np.asarray(jax.jit(jax.grad(f))(th))
    h = 1e-2
    fd = (float(f(th.at[0].add(h))) - float(f(th.at[0].add(-h)))) / (2 * h)
    assert abs(g[0] - fd) <= 0.05 * abs(fd) + 1e-12
    before, after, (e0, e1) = tp.tune_predictor("alpha_beta", PredictorParams(0.3, 0.05), q,
                                                ik_every, dt, steps=40)
    assert e1 < 0.5 * e0 and 0 < after["alpha"] <= 1 and after["beta"] < 4 - 2 * after["alpha"]
