"""``gimbal-jax linearise`` (issue 27 item 8): the written model loads back (NPZ and .mat),
its loop transfer gives the printed margins by an independent computation (scipy.linalg
and a crossing search of this file's own), closing its open loop gives its closed loop,
and bad input is one line with exit status 2."""
from __future__ import annotations

import json
import math
import os
import sys

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error

linalg = pytest.importorskip("scipy.linalg")
sio = pytest.importorskip("scipy.io")

STAB = CONFIGS / "two_axis_stabilised.yaml"
PAPER = CONFIGS / "two_axis.yaml"
JOINTS = ("azimuth", "elevation")
MATRICES = ("Phi", "Gamma", "C", "D", "A", "B", "C_open", "D_open")


def _run(run_cli, args):
    rc, out, err = run_cli(["linearise", *map(str, args)])
    assert rc == 0, err
    return out, err


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """{config: (JSON document, model path)}: the stabilised config as NPZ with its plot,
    the paper's as NPZ and as .mat (the .mat run printed as text: its stdout beside)."""
    from gimbal_jax.cli.main import main

    d = tmp_path_factory.mktemp("linearise")
    out = {}
    mp = pytest.MonkeyPatch()
    mp.setenv("GIMBAL_JAX_NO_CACHE", "1")
    mp.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))   # setup_jax may add to it
    import contextlib
    import io
    try:
        for key, cfg, name, extra in (("stab", STAB, "stab.npz", ["--json"]),
                                      ("paper", PAPER, "paper.npz", ["--json", "--no-plot"]),
                                      ("paper_mat", PAPER, "paper.mat", ["--no-plot"])):
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                rc = main(["linearise", "--config", str(cfg), "--out", str(d / name), *extra])
            assert rc == 0
            text = buf.getvalue()
            out[key] = (json.loads(text) if "--json" in extra else text, d / name)
    finally:
        mp.undo()
    return out


def _npz(path):
    with np.load(path) as z:       # no pickles: names are unicode arrays
        return {k: z[k] for k in z.files}


def _response(A, B, C, D, dt):
    """f (Hz) → C (zI − A)⁻¹ B + D at z = e^{j2πfΔt} by scipy.linalg, one frequency at a
    time (scipy.signal's dfreqresp goes through a transfer function: its polynomial
    coefficients are badly conditioned for these 9–15 states, ~2e-4 off in the bandwidth)."""
    n = A.shape[0]

    def h(f):
        z = np.exp(2j * np.pi * np.atleast_1d(np.asarray(f, float)) * dt)
        return np.array([(C @ linalg.solve(zk * np.eye(n) - A, B) + D)[0, 0] for zk in z])
    return h


def _loop(m, j):
    """L(f) = −(C (zI − A)⁻¹ B + D) from the saved open loop alone."""
    dt = float(np.asarray(m["dt"]).reshape(()))
    h = _response(m[f"{j}_A"], m[f"{j}_B"], m[f"{j}_C_open"], m[f"{j}_D_open"], dt)
    return (lambda f: -h(f)), dt


def _refine(fun, lo, hi):
    for _ in range(60):
        mid = math.sqrt(lo * hi)
        if (fun(mid) > 0) == (fun(lo) > 0):
            lo = mid
        else:
            hi = mid
    return math.sqrt(lo * hi)


def _margins(L, dt, f_min=1.0, n=4000):
    """This file's own reading of docs/conventions.md#loop-margins: the first gain
    crossover from above (|L| from > 1 to < 1), PM = ∠(−L) there; the first crossing of
    the negative real axis above it, GM = −20 log10 |L|; and every gain crossover."""
    f = np.geomspace(f_min, 0.49 / dt, n)
    h = L(f)
    lm = np.log(np.abs(h))
    cross = [_refine(lambda x: math.log(abs(L(x)[0])), f[i], f[i + 1])
             for i in np.nonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]]
    first = next(_refine(lambda x: math.log(abs(L(x)[0])), f[i], f[i + 1])
                 for i in range(n - 1) if lm[i] >= 0 > lm[i + 1])
    pm = math.degrees(np.angle(-L(first)[0]))
    above = [i for i in range(n - 1) if f[i] > first and np.sign(h[i].imag) != np.sign(
        h[i + 1].imag) and min(h[i].real, h[i + 1].real) < 0]
    fp = _refine(lambda x: L(x)[0].imag, f[above[0]], f[above[0] + 1])
    return dict(fc=first, pm=pm, fp=fp, gm=-20 * math.log10(abs(L(fp)[0])),
                crossovers=[(x, math.degrees(np.angle(-L(x)[0]))) for x in cross])


def _bandwidth(m, j, dt):
    """−3 dB of q_r → q from the saved closed loop (own search)."""
    i_r = list(m[f"{j}_inputs"]).index("q_r")
    i_q = list(m[f"{j}_outputs"]).index("q")
    h = _response(m[f"{j}_Phi"], m[f"{j}_Gamma"][:, [i_r]], m[f"{j}_C"][[i_q]],
                  m[f"{j}_D"][[i_q]][:, [i_r]], dt)
    T = lambda f: np.abs(h(f))
    dc = T(0.0)[0]
    f = np.geomspace(1e-3, 0.5 / dt, 1000)
    i = int(np.argmax(T(f) < dc / math.sqrt(2)))
    return _refine(lambda x: T(x)[0] - dc / math.sqrt(2), f[i - 1], f[i])


@pytest.mark.parametrize("key", ["stab", "paper"])
def test_saved_open_loop_gives_the_printed_margins_and_closes_to_phi(written, key):
    """From the file alone: L by scipy.linalg, margins by this file's crossing search =
    the JSON's; A + B C_open = Phi (D_open = 0); the bandwidth of Phi's q_r → q."""
    doc, path = written[key]
    m = _npz(path)
    assert list(m["joints"]) == list(JOINTS)
    for j in JOINTS:
        r = doc["joints"][j]
        L, dt = _loop(m, j)
        mine = _margins(L, dt)
        # the CLI interpolates between grid points (margins_from_response), this bisects:
        # measured 1.5e-7 in f, 2e-5 deg, 6e-6 dB apart
        assert mine["fc"] == pytest.approx(r["gain_crossover_hz"], rel=1e-6)
        assert mine["pm"] == pytest.approx(r["phase_margin_deg"], abs=2e-4)
        assert mine["fp"] == pytest.approx(r["phase_crossover_hz"], rel=3e-6)
        assert mine["gm"] == pytest.approx(r["gain_margin_db"], abs=1e-4)
        assert r["delay_margin_s"] == pytest.approx(mine["pm"] / (360 * mine["fc"]), rel=1e-5)
        assert np.array(r["gain_crossovers"]) == pytest.approx(np.array(mine["crossovers"]),
                                                               rel=1e-9, abs=1e-9)
        assert float(m[f"{j}_D_open"][0, 0]) == 0.0
        closed = m[f"{j}_A"] + m[f"{j}_B"] @ m[f"{j}_C_open"]
        np.testing.assert_allclose(closed, m[f"{j}_Phi"], rtol=0, atol=1e-12 * np.max(
            np.abs(m[f"{j}_Phi"])))
        assert _bandwidth(m, j, dt) == pytest.approx(r["bandwidth_hz"], rel=1e-8)
        n = m[f"{j}_Phi"].shape[0]
        assert len(m[f"{j}_states"]) == len(m[f"{j}_state_units"]) == n == r["n_states"]
        assert m[f"{j}_Gamma"].shape == (n, len(m[f"{j}_inputs"]))
        assert list(m[f"{j}_outputs"]) == ["q", "e_los", "v"]
        assert r["stable"] and r["spectral_radius"] < 1
    if key == "stab":   # a stabilised model: the gyro's states and inputs
        assert "y_gyro" in m["azimuth_states"] and "n_gyro" in m["azimuth_inputs"]
        assert doc["bode"] and path.with_name("stab_bode.png").stat().st_size > 10_000


def test_paper_model_is_stability_py_loop(written):
    """The cascaded PI's model is analysis/stability.py's coupled loop: Phi its closed loop
    exactly, and its margins (own crossover rule: every gain crossover, the PM closest to
    0, the GM closest to 0 dB) the JSON's; the encoder-noise column is wired as the
    encoder (Phi's plant columns = the plant's plus Gamma_n times the encoder row)."""
    from gimbal_jax.analysis import stability as st
    from gimbal_jax.config import load_config
    from gimbal_jax.model.plant import plant_model_from_config, plant_model_to_numpy
    from gimbal_jax.sim.controller import controller_from_config

    doc, path = written["paper"]
    m = _npz(path)
    cfg = load_config(PAPER)
    plant = plant_model_from_config(cfg)
    params = plant_model_to_numpy(plant)
    dt = 1.0 / cfg.hardware.control_rate_hz
    J = st.load_inertia_at(params, np.zeros(2))
    gains = controller_from_config(cfg, plant, dt).gains
    np.testing.assert_allclose(m["load_inertia_kg_m2"], J, rtol=1e-6)
    rows = st.loop_modes(params, gains, dt, J, modes=("coupled",))
    for j, row in zip(JOINTS, rows):
        r = doc["joints"][j]
        ours = np.array(r["gain_crossovers"])
        theirs = np.array(row["full_gain_crossovers"]) / [2 * math.pi, 1.0]
        assert ours == pytest.approx(theirs, rel=1e-6, abs=1e-6)
        assert r["min_phase_margin_deg"] == pytest.approx(row["full_phase_margin_deg"],
                                                          abs=1e-6)
        assert r["gain_margin_db"] == pytest.approx(row["full_gain_margin_db"], abs=2e-4)
        assert r["phase_crossover_hz"] * 2 * math.pi == pytest.approx(
            row["full_phase_crossover_rad_s"], rel=2e-5)
        k = JOINTS.index(j)
        A, B, C = st.joint_plant(params, k, J[k], "coupled")
        ad, bd = st.discretise(A, B, dt)
        cl = st.closed_loop(ad, bd, C, st._gains_of(gains, k), dt,
                            st._joint(params, "gear_ratio", k), st._joint(params, "back_emf", k))
        np.testing.assert_array_equal(m[f"{j}_Phi"], cl["phi"])
        g_n = m[f"{j}_Gamma"][:, list(m[f"{j}_inputs"]).index("n_enc")]
        plant_cols = m[f"{j}_Phi"][:, :5].copy()
        plant_cols[:5] -= ad
        np.testing.assert_allclose(plant_cols, np.outer(g_n, C), rtol=1e-12, atol=1e-9)
    # the paper loop has three gain crossovers: the first one's PM is not its worst
    assert len(doc["joints"]["azimuth"]["gain_crossovers"]) == 3
    assert doc["joints"]["azimuth"]["min_phase_margin_deg"] < doc["joints"]["azimuth"][
        "phase_margin_deg"]


def test_mat_loads_back_like_the_npz_and_text_shows_the_figures(written):
    """The .mat (scipy.io.loadmat) holds the NPZ's matrices and names; the text output
    prints each joint's figures."""
    text, path = written["paper_mat"]
    doc, npz_path = written["paper"]
    z = _npz(npz_path)
    m = sio.loadmat(path)
    assert float(m["dt"][0, 0]) == float(z["dt"])
    for j in JOINTS:
        for k in MATRICES:
            np.testing.assert_array_equal(m[f"{j}_{k}"], np.atleast_2d(z[f"{j}_{k}"]))
        for k in ("states", "inputs", "outputs", "state_units"):
            assert [str(np.ravel(s)[0]) for s in np.ravel(m[f"{j}_{k}"])] == list(z[f"{j}_{k}"])
        r = doc["joints"][j]
        line = next(ln for ln in text.splitlines() if ln.startswith(j))
        for v, fmt in ((r["gain_crossover_hz"], ".2f"), (r["phase_margin_deg"], ".1f"),
                       (r["gain_margin_db"], ".2f"), (r["delay_margin_s"] * 1e3, ".3f"),
                       (r["disk_margin"], ".3f"), (r["bandwidth_hz"], ".2f")):
            assert format(v, fmt) in line.split(), (fmt, v, line)
    assert "paper.mat" in text and "teeth in contact" in text


def test_help_shows_the_defaults(run_cli):
    rc, out, _ = run_cli(["linearise", "--help"])
    assert rc == 0
    flat = " ".join(out.split())
    for frag in ("(default: 4000)", "(default: 1.0)", "--out FILE", ".mat", "_bode.png"):
        assert frag in flat, frag


def test_bad_input_is_one_line(run_cli, tmp_path, monkeypatch):
    good = tmp_path / "m.npz"
    bad_cfg = tmp_path / "bad.yaml"
    folder = tmp_path / "dir.npz"
    folder.mkdir()
    bad_cfg.write_text(PAPER.read_text().replace("kp_pos: [50.0, 50.0]", "kp_pos: [50.0]"))
    for args, frags in (
            (["--config", tmp_path / "none.yaml", "--out", good], ("none.yaml", "not found")),
            (["--config", bad_cfg, "--out", good], ("bad.yaml",)),
            (["--config", PAPER, "--out", tmp_path / "m.csv"], ("m.csv", ".npz", ".mat")),
            (["--config", PAPER, "--out", tmp_path / "no" / "m.npz"], ("does not exist",)),
            (["--config", PAPER, "--out", folder], ("dir.npz", "folder")),
            (["--config", PAPER, "--out", good, "--pose", "0"], ("--pose", "2 angles")),
            (["--config", PAPER, "--out", good, "--pose", "0,120"], ("elevation", "limits")),
            (["--config", PAPER, "--out", good, "--f-min", "600"], ("--f-min",))):
        rc, _, err = run_cli(["linearise", *args])
        assert_one_line_error(rc, err, *frags)
    monkeypatch.setitem(sys.modules, "scipy.io", None)    # scipy not installed
    rc, _, err = run_cli(["linearise", "--config", PAPER, "--out", tmp_path / "m.mat"])
    assert_one_line_error(rc, err, "m.mat", "scipy", "pip install scipy")
    assert not (tmp_path / "m.mat").exists() and not good.exists()


def test_python_control_reads_the_stabilised_model_and_finds_the_same_margins(written):
    """The model as python-control users load it: ``control.ss`` of the saved open loop
    with the loop sign (L = −(C (zI − A)⁻¹ B + D)); its ``stability_margins`` equal the
    printed ones (single gain crossover on the stabilised loop, so both pick the same)."""
    import warnings

    import control   # python-control: the test extra (pyproject.toml)
    doc, path = written["stab"]
    m = _npz(path)
    dt = float(np.asarray(m["dt"]).reshape(()))
    for j in JOINTS:
        A = m[f"{j}_A"]
        B = np.asarray(m[f"{j}_B"]).reshape(-1, 1)
        C = np.asarray(m[f"{j}_C_open"]).reshape(1, -1)
        D = np.asarray(m[f"{j}_D_open"]).reshape(1, 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")   # its 'poly' method falls back to 'frd' here
            gm, pm, _, wpc, wgc, _ = control.stability_margins(control.ss(A, B, -C, -D, dt))
        r = doc["joints"][j]
        assert 20 * math.log10(gm) == pytest.approx(r["gain_margin_db"], abs=1e-3)
        assert pm == pytest.approx(r["phase_margin_deg"], abs=1e-3)
        assert wgc / (2 * math.pi) == pytest.approx(r["gain_crossover_hz"], rel=1e-5)
        assert wpc / (2 * math.pi) == pytest.approx(r["phase_crossover_hz"], rel=1e-5)
