"""`gimbal-jax export --target c`: the exported hybrid solver as C++ for the firmware core
(firmware/core/gjx_{rng,kinematics,fabrik,de,polish,hybrid}.cpp, float32) against the NumPy
runtime that loads the same artifact (gimbal_jax.runtime.load_solver).

The generated tree is built with the system g++ (warnings as errors, firmware/native.py's
build helper) into a shared library called through ctypes.  What is equal, and why:

* the random numbers, bit for bit: NumPy's PCG64 words, ``Generator.random()`` doubles
  and ``standard_normal()`` (its ziggurat tables), the state after each solve included;
* the integer decisions of DE (donors, j_rand, crossover), the stage counts (FABRIK sweeps,
  DE generations, polish steps) and every status;
* the numbers to float32 round-off.  Angles carry ~2.4e-7 rad of float32 spacing near π and
  the pointing error atan2(|l×d|, l·d) in float32 a floor of ~1e-7 rad, so where a target is
  solved (error ≤ tol) the angles and the error agree to ``TOL_SOLVED`` = 1e-6 rad (measured
  ≤ 1.5e-7).  Where the target is out of reach the error is flat to second order at the
  clamped optimum, e ≈ e₀ + ½k(q − q*)², so float32's 1e-7 in the error leaves the free
  joint defined to only ~√1e-7 ≈ 3e-4 rad: the error agrees to ``TOL_SOLVED`` (measured
  ≤ 1.3e-7), the angles to ``TOL_CLAMPED`` = 2e-3 rad (measured ≤ 2.4e-4).  A target on the
  first joint's axis leaves q₀ undetermined (the error does not depend on it): DE's greedy
  selection between members that differ only in q₀ is decided by round-off, so q₀ is not
  compared there; nor, on a three-joint chain, is the direction of q that the pointing
  error leaves free (angles there to ``TOL_CLAMPED``).  The DE populations themselves agree
  to round-off until the first such near-tie (measured: the first 10 generations of the two
  clamped, non-degenerate self-test targets to ≤ 3.6e-7 rad, every generation within
  4e-4 rad).
"""
from __future__ import annotations

import copy
import ctypes as C
import os
import subprocess

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error, need_tool
from gimbal_jax.firmware import HOST_DIR, native
from gimbal_jax.firmware import native_solver as ns
from gimbal_jax.firmware.solver_config import hybrid_config, solver_values
from gimbal_jax.status import Status

TOL_SOLVED = 1e-6     # rad: angles and error of a solved target; errors everywhere
TOL_CLAMPED = 2e-3    # rad: angles of a target out of reach (√ of float32's error floor)


_need = need_tool   # conftest: skips naming the package (waits for .ci/run's install)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """`gimbal-jax export --config two_axis.yaml --target c --out DIR`, in process."""
    from gimbal_jax.cli.main import main
    out = str(tmp_path_factory.mktemp("export-c") / "solver_c")
    assert main(["export", "--config", str(CONFIGS / "two_axis.yaml"), "--target", "c",
                 "--out", out]) == 0
    return out


@pytest.fixture(scope="module")
def artifact(tree):
    from gimbal_jax.runtime import read_artifact
    return read_artifact(os.path.join(tree, "solver.npz"))


@pytest.fixture(scope="module")
def runtime(tree):
    from gimbal_jax.runtime import load_solver
    return load_solver(os.path.join(tree, "solver.npz"))


@pytest.fixture(scope="module")
def core_lib():
    """The core's host build (its solver stages through host/gjx_solver_capi.cpp)."""
    if native.compiler() is None:
        pytest.skip("no g++ (Debian package g++) to build the solver")
    return ns.load(native.build_library())


@pytest.fixture(scope="module")
def tree_lib(tree):
    """The generated tree (its core/, gjx_solver.cpp with the baked header) + the C ABI."""
    if native.compiler() is None:
        pytest.skip("no g++ (Debian package g++) to build the solver")
    files = native.sources(os.path.join(tree, "core")) + [
        os.path.join(tree, "gjx_solver.cpp"), os.path.join(HOST_DIR, "gjx_solver_capi.cpp")]
    lib = ns.load(native.build_library(files=files, includes=(os.path.join(tree, "core"), tree),
                                       stem="gjx-solver"))
    lib.gjx_solver_get_config.restype = C.POINTER(ns.HybridConfig)
    lib.gjx_solver_solve.argtypes = [C.c_void_p] * 4
    lib.gjx_solver_check.restype = C.c_uint
    return lib


def _words(rng: np.random.Generator) -> tuple:
    st = rng.bit_generator.state["state"]
    m = (1 << 64) - 1
    return (st["state"] >> 64, st["state"] & m, st["inc"] >> 64, st["inc"] & m)


def _free_first(chain, t) -> bool:
    from gimbal_jax.firmware.solver_export import _free_first
    return _free_first(chain, t)


# --------------------------------------------------------------------------- the CLI

def test_cli_writes_the_solver_tree(tree, artifact):
    from gimbal_jax.firmware.solver_export import SOLVER_CORE, TREE_FILES
    for rel in TREE_FILES + tuple(os.path.join("core", f) for f in SOLVER_CORE):
        assert os.path.isfile(os.path.join(tree, rel)), rel
    with open(os.path.join(tree, "gjx_solver_config.hpp")) as f:
        header = f.read()
    assert "best1bin, reinit, 50 x 25" in header and "c.polish_steps = 3;" in header
    assert artifact.metadata["solver"]["name"] == "hybrid"
    with open(os.path.join(tree, "MANIFEST.txt")) as f:
        assert "gjx_solver_config.hpp sha256" in f.read()


def test_cli_from_an_artifact_needs_no_jax(tree, tmp_path, run_cli):
    """--artifact: the same tree from the exported file (the headers byte for byte)."""
    out = tmp_path / "again"
    rc, _, err = run_cli(["export", "--target", "c", "--artifact",
                          os.path.join(tree, "solver.npz"), "--out", str(out), "--config",
                          str(CONFIGS / "two_axis.yaml")])
    assert rc == 0, err
    for name in ("gjx_solver_config.hpp", "gjx_solver_selftest.hpp"):
        assert (out / name).read_bytes() == open(os.path.join(tree, name), "rb").read()


@pytest.mark.parametrize("args,fragment", [
    (["--target", "c"], "needs --out DIR"),
    (["--target", "c", "--out", "x.npz"], "writes a folder"),
    (["--target", "c", "--out", "{file}"], "is an existing file, not a folder"),
    (["--target", "c", "--artifact", "/no/such.npz", "--out", "{dir}"], "no such file"),
    (["--artifact", "{npz}", "--out", "a.npz"], "--artifact only applies with --target c"),
    (["--target", "c", "--verify", "{npz}"], "takes no --target c"),
    (["--target", "c", "--params", "{fabrik}", "--out", "{dir}"], "selects solver 'fabrik'"),
    (["--target", "c", "--artifact", "{npz}", "--out", "{dir}", "--config",
      str(CONFIGS / "three_axis.yaml")], "geometry mismatch"),
])
def test_cli_usage_errors_are_one_line(tree, tmp_path, run_cli, args, fragment):
    (tmp_path / "file").write_text("x")
    (tmp_path / "fabrik.yaml").write_text("solver:\n  name: fabrik\n")
    fill = {"file": str(tmp_path / "file"), "dir": str(tmp_path / "out"),
            "npz": os.path.join(tree, "solver.npz"), "fabrik": str(tmp_path / "fabrik.yaml")}
    rc, out, err = run_cli(["export", *(a.format(**fill) for a in args)])
    assert_one_line_error(rc, err, fragment)
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- random numbers

def test_ziggurat_tables_are_numpys():
    """core/gjx_ziggurat.cpp is what firmware/ziggurat.py finds in the installed NumPy."""
    from gimbal_jax.firmware import ziggurat
    try:
        text = ziggurat.source_text()
    except LookupError as e:
        pytest.skip(str(e))
    with open(ziggurat.TABLE_FILE) as f:
        assert f.read() == text


@pytest.mark.parametrize("seed", [0, 12345])
def test_generator_draws_numpys_stream_bit_for_bit(core_lib, seed):
    """PCG64 words, random() and standard_normal() (1e6 draws: ~250 from the tail beyond
    r = 3.654, ~1 % from the wedges) equal NumPy's, and so does the state after them."""
    from gimbal_jax.firmware.solver_config import pcg64_words
    w = pcg64_words(seed)
    raw, _ = ns.rng_draws(core_lib, w, "raw", 1000)
    assert np.array_equal(raw, np.random.PCG64(seed).random_raw(1000))
    g = np.random.default_rng(seed)
    u, w1 = ns.rng_draws(core_lib, w, "doubles", 100_000)
    assert np.array_equal(u, g.random(100_000)) and w1 == _words(g)
    z, w2 = ns.rng_draws(core_lib, w1, "normals", 1_000_000)
    want = g.standard_normal(1_000_000)
    assert np.array_equal(z, want) and w2 == _words(g)
    assert np.sum(np.abs(z) > 3.6541528853610088) > 150


# --------------------------------------------------------------------------- the tree

def test_baked_config_is_the_artifacts(tree_lib, artifact):
    """The generated header's HybridConfig, byte for byte, is the artifact's chain and
    parameters as the runtime reads them (float32 values, CR a double, the seed's PCG64)."""
    baked = tree_lib.gjx_solver_get_config().contents
    want = hybrid_config(solver_values(artifact.chain, artifact.metadata["solver"]))
    assert bytes(baked) == bytes(want)
    assert want.seed.state_lo == _words(np.random.default_rng(0))[1]


def test_on_board_selftest_passes_on_the_host(tree_lib):
    """gjx_solver::selftest (the vectors of gjx_solver_selftest.hpp) finds no failure."""
    assert tree_lib.gjx_solver_check() == 0


def test_stage_vectors_of_the_artifact(core_lib, artifact):
    """The artifact's stage vectors (computed by JAX in float64) to float32 round-off:
    forward kinematics, the FABRIK seeds, one DE generation on the stored uniforms (the same
    donors and crossover, so the same members change), the LM polish."""
    a = artifact.arrays
    c = ns.NativeSolver(core_lib, hybrid_config(solver_values(artifact.chain,
                                                              artifact.metadata["solver"])))
    for q, cam, los in zip(a["selftest_fk_q"], a["selftest_fk_camera"], a["selftest_fk_los"]):
        got = c.forward_ray(q)
        assert np.max(np.abs(got[0] - cam)) <= 1e-7 and np.max(np.abs(got[1] - los)) <= 1e-6
    for t, qp, want in zip(a["selftest_targets"], a["selftest_q_prev"], a["selftest_fabrik_q"]):
        if np.all(np.isfinite(t)):
            q, _, _ = c.fabrik(t, qp)
            assert np.max(np.abs(q - want)) <= TOL_SOLVED, (t, q, want)
    x1, f1, _, _ = c.de_generation(a["selftest_de_target"], a["selftest_de_q_prev"],
                                   a["selftest_de_x"], a["selftest_de_u"])
    assert np.max(np.abs(x1 - a["selftest_de_x1"])) <= 1e-6
    assert np.max(np.abs(f1 - a["selftest_de_f1"])) <= TOL_SOLVED
    steps = artifact.metadata["solver"]["hybrid"]["polish_steps"]
    for q0, t, want in zip(a["selftest_lm_q0"], a["selftest_lm_target"], a["selftest_lm_q"]):
        q, _, _ = c.polish(t, q0, steps)
        assert np.max(np.abs(q - want)) <= TOL_SOLVED


def _compare(chain, rt_results, c_results, targets, tol):
    """Per solve: status, stage counts, evaluations equal; error within TOL_SOLVED; angles
    within TOL_SOLVED (solved) or TOL_CLAMPED, q₀ skipped on the first joint's axis.
    Returns (max |Δq| solved, max |Δq| not solved, max |Δerror|)."""
    worst = [0.0, 0.0, 0.0]
    for (q, info), (qc, ic), t in zip(rt_results, c_results, targets):
        assert ic["status"] == info.status, (t, ic, info)
        assert (ic["fabrik_iterations"], ic["generations"], ic["polish_steps"]) == \
            info.stage_iterations and ic["evaluations"] == info.evaluations, (t, ic, info)
        de = abs(ic["error"] - info.error)
        assert de <= TOL_SOLVED, (t, ic["error"], info.error)
        solved = info.error <= tol
        first = 1 if _free_first(chain, t) else 0
        dq = float(np.max(np.abs(qc[first:] - q[first:])))
        # more joints than the pointing's two degrees of freedom: the error leaves a
        # direction of q free (a roll about the LOS), which round-off picks
        redundant = len(q) > 2
        assert dq <= (TOL_SOLVED if solved and not redundant else TOL_CLAMPED), (t, qc, q, info)
        worst[0 if solved else 1] = max(worst[0 if solved else 1], dq)
        worst[2] = max(worst[2], de)
    return worst


def test_solves_equal_the_numpy_runtime(tree_lib, core_lib, runtime, artifact):
    """The baked solver on the artifact's self-test targets, in order after reset(), as
    load_solver's: statuses (OK, CLAMPED, INVALID), stage counts, the generator's state
    after every solve (the same draws), and the numbers to float32 round-off."""
    a = artifact.arrays
    targets, q_prev = a["selftest_targets"], a["selftest_q_prev"]
    runtime.reset()
    c = ns.NativeSolver(core_lib, hybrid_config(solver_values(artifact.chain,
                                                              artifact.metadata["solver"])))
    rt, cs, baked = [], [], []
    tree_lib.gjx_solver_reset()
    for t, qp in zip(targets, q_prev):
        rt.append(runtime.solve(t, qp))
        cs.append(c.solve(t, qp))
        assert c.rng_words == _words(runtime.rng)
        qb, ib = np.zeros(2, np.float32), ns.SolveInfo()
        tree_lib.gjx_solver_solve(ns._ptr(np.float32(t)), ns._ptr(np.float32(qp)), ns._ptr(qb),
                                  C.byref(ib))
        baked.append((qb, ib))
    for (q, info), (qb, ib) in zip(cs, baked):       # the baked build is the same code
        assert np.array_equal(q, qb) and info["error"] == ib.error
    statuses = {Status(i.status).name for _, i in rt}
    assert statuses == {"OK", "CLAMPED", "INVALID"}, statuses
    assert any(i.generations == 25 for _, i in rt)   # the DE path ran its budget
    worst = _compare(artifact.chain, rt, cs, targets, runtime.tol)
    assert worst[0] <= TOL_SOLVED and worst[2] <= TOL_SOLVED


def test_populations_agree_until_round_off_decides(core_lib, runtime, artifact):
    """DE from the same state: the seeded population is the runtime's to float32 round-off
    (the same uniforms and normals), and so are the first generations of the clamped targets
    whose optimum is unique; after the first near-tie selection a few members differ, by
    less than TOL_CLAMPED."""
    from gimbal_jax.runtime.hybrid import seeded_population
    from gimbal_jax.runtime.protocol import Problem
    a = artifact.arrays
    c = ns.NativeSolver(core_lib, hybrid_config(solver_values(artifact.chain,
                                                              artifact.metadata["solver"])))
    hyb = artifact.metadata["solver"]["hybrid"]
    kinds = artifact.metadata["selftest"]["kinds"]
    checked = 0
    for i, (t, qp) in enumerate(zip(a["selftest_targets"], a["selftest_q_prev"])):
        if kinds[i] not in ("behind (outside the limits)", "huge 1e12 m"):
            continue
        tt, qq, _ = runtime.sanitize(t, qp)
        seed = np.float32(runtime.fabrik_stage(tt, qq)[0]).astype(np.float64)
        rng = np.random.default_rng(100 + i)
        c.rng_words = _words(rng)
        x_c = c.seeded_population(qq, seed)
        x_np = seeded_population(Problem(runtime.fc, tt, qq, rng), seed, c.pop,
                                 hyb["n_spread"], hyb["spread"])
        assert np.max(np.abs(x_c - x_np)) <= 1e-6 and c.rng_words == _words(rng)
        # the generations of one solve, both sides from the same state
        rng = np.random.default_rng(200 + i)
        c.rng_words = _words(rng)
        c.trace(30)
        _, info, pops = c.solve(t, qp)
        prob = Problem(runtime.fc, tt, qq, rng)
        state = runtime.solver.init(prob)
        for g, x in enumerate(pops):
            state = runtime.solver.step(prob, state)
            d = np.max(np.abs(x - state.de.x))
            assert d <= (1e-6 if g < 8 else TOL_CLAMPED), (kinds[i], g, d)
        assert len(pops) == info["generations"] == 25
        checked += 1
    assert checked == 2


def _sky(chain, rng, k=16):
    """Targets in every direction (some outside the limits), warm and cold starts."""
    lim = chain["limits"]
    out = []
    for i in range(k):
        az, el = rng.uniform(-np.pi, np.pi), rng.uniform(-1.2, 1.4)
        t = rng.uniform(0.5, 20.0) * np.array([np.cos(el) * np.cos(az),
                                               np.cos(el) * np.sin(az), np.sin(el)])
        out.append((t, rng.uniform(lim[:, 0], lim[:, 1]) if i % 2 else np.zeros(len(lim))))
    return out


def _three_axis():
    from gimbal_jax.config import load_config
    from gimbal_jax.runtime.kinematics import chain_arrays_from_config
    return chain_arrays_from_config(load_config(str(CONFIGS / "three_axis.yaml")).gimbal)


VARIANTS = {
    "rand1bin-reflect": {"de": {"strategy": "rand1bin", "bound_rule": "reflect"}},
    "current_to_best1bin-midpoint": {"de": {"strategy": "current_to_best1bin",
                                            "bound_rule": "midpoint"}},
    "best1bin-clip": {"de": {"bound_rule": "clip"}},
    "weighted-objective": {"weights": {"motion": 0.01, "smooth": 0.02, "limit": 0.5}},
    "three-axis": {"chain": "three_axis"},
    "three-axis-roll": {"chain": "three_axis", "weights": {"roll": 0.1}},
    # DE's stall rule (components/stall.py; the deployed hybrid_firmware.yaml's k = 3)
    "stall-rule": {"de": {"stall_generations": 3, "stall_tol": 1e-6}},
    "stall-rule-k1-weighted": {"de": {"stall_generations": 1, "stall_tol": 1e-4},
                               "weights": {"motion": 0.01}},
}


@pytest.mark.parametrize("name", list(VARIANTS))
def test_other_parameters_equal_the_numpy_runtime(core_lib, artifact, name):
    """Every DE strategy and bound rule, a weighted objective (DE always runs), a
    three-joint chain (Gaussian elimination in the polish) with the roll term: the C++
    solver (a HybridConfig from Python, the same ABI) against RuntimeSolver on the same
    parameters, targets all round the sky, a sequence after reset()."""
    from gimbal_jax.runtime.solver import RuntimeSolver
    v = VARIANTS[name]
    chain = _three_axis() if v.get("chain") == "three_axis" else artifact.chain
    n = chain["origins"].shape[0]
    params = copy.deepcopy(artifact.metadata["solver"])
    params["fabrik"]["joint_gain"], params["weights"]["inertia"] = [1.0] * n, [1.0] * n
    for sec in ("de", "weights"):
        params[sec].update(v.get(sec, {}))
    rt = RuntimeSolver(chain, params)
    c = ns.NativeSolver(core_lib, hybrid_config(solver_values(chain, params)))
    sky = _sky(chain, np.random.default_rng(3))
    res_rt, res_c = [], []
    for t, qp in sky:
        res_rt.append(rt.solve(t, qp))
        res_c.append(c.solve(t, qp))
        assert c.rng_words == _words(rt.rng)
    _compare(chain, res_rt, res_c, [t for t, _ in sky], rt.tol)
    assert {i.status for _, i in res_rt} >= {Status.OK, Status.CLAMPED}


@pytest.mark.parametrize("k,stall_tol", [(0, 0.0), (1, 1e-6), (3, 1e-6), (3, 0.05)])
def test_stall_rule_equals_the_numpy_loop(core_lib, k, stall_tol):
    """gjx_de.hpp stall_update (through gjx_stall_run) lets as many generations run as
    runtime.protocol.iterate does on the same best-error sequences (float32 on both
    sides), the tolerance and the budget aside."""
    from gimbal_jax.runtime.protocol import iterate
    from test_runtime import STALL_SEQUENCES, _scripted

    seqs = [[float(np.float32(e)) for e in seq] for seq in STALL_SEQUENCES[:4]]
    for seq in seqs:
        step, error = _scripted(seq)
        want = iterate(step, error, None, 0, -1.0, len(seq) - 1,
                       (k, stall_tol) if k else None).iterations
        errs = np.asarray(seq[1:], np.float32)
        got = core_lib.gjx_stall_run(ns._ptr(errs), len(errs), seq[0], k, stall_tol)
        assert got == want, (seq, k, stall_tol)


def test_solver_values_refuse_what_the_c_solver_cannot_run(artifact):
    from gimbal_jax import GimbalJaxError
    from gimbal_jax.runtime import ArtifactError
    p = copy.deepcopy(artifact.metadata["solver"])
    p["name"] = "de"
    with pytest.raises(GimbalJaxError, match="writes the hybrid solver"):
        solver_values(artifact.chain, p)
    p = copy.deepcopy(artifact.metadata["solver"])
    p["de"]["pop_size"] = 2
    with pytest.raises(ArtifactError, match="de.pop_size"):
        solver_values(artifact.chain, p)


def test_sanitizer_build_runs_the_selftest_and_hostile_inputs(tree, tmp_path):
    """The exported tree with ASan + UBSan (any report aborts it): its self-test, and
    non-finite, huge, zero and on-axis targets with hostile q_prev, angles finite and in
    the limits."""
    from gimbal_jax.firmware import HOST_FLAGS, TEST_DIR
    if native.compiler() is None:
        pytest.skip("no g++ (Debian package g++)")
    exe = str(tmp_path / "solver_asan")
    srcs = native.sources(os.path.join(tree, "core")) + [
        os.path.join(tree, "gjx_solver.cpp"), os.path.join(TEST_DIR, "gjx_solver_host_main.cpp")]
    r = subprocess.run([native.compiler(), *HOST_FLAGS, "-O1", "-fsanitize=address,undefined",
                        "-fno-sanitize-recover=all", "-fno-omit-frame-pointer", "-I", tree, "-I",
                        os.path.join(tree, "core"), *srcs, "-o", exe], capture_output=True,
                       text=True)
    assert r.returncode == 0 and not r.stderr, r.stderr[-3000:]
    run = subprocess.run([exe], capture_output=True, text=True, timeout=120)
    out = run.stdout + run.stderr
    assert run.returncode == 0 and "runtime error" not in out, out[-3000:]
    assert out.strip().splitlines()[-1] == "RESULT pass=2 fail=0", out


# --------------------------------------------------------------------------- Cortex-M7

@pytest.fixture(scope="module")
def m7_image(tree, tmp_path_factory):
    """The tree + test/gjx_solver_main.cpp for the M7 (firmware/solver_bench.py, the report's
    build), warnings as errors."""
    from gimbal_jax.firmware import solver_bench as sb
    _need("arm-none-eabi-g++", "gcc-arm-none-eabi")
    try:
        return sb.build_image(tree, str(tmp_path_factory.mktemp("m7")))
    except RuntimeError as e:
        if "libnewlib-arm-none-eabi" in str(e):
            pytest.skip(str(e))
        raise


def test_solver_cross_builds_for_cortex_m7(m7_image):
    """The exported tree compiles for the M7 (-mfpu=fpv5-d16, hard float) with no warning;
    the solver's code and data (the ziggurat tables are 6 KB of it)."""
    from gimbal_jax.firmware.solver_bench import _sizes
    rows = _sizes(m7_image[1])
    text = sum(r[0] for r in rows.values())
    assert 6144 < text < 48 * 1024 and sum(r[1] + r[2] for r in rows.values()) < 8192, rows


def test_solver_selftest_on_qemu_cortex_m7(m7_image):
    """The self-test image on QEMU mps2-an500: every self-test target passes against the
    NumPy runtime's result (newlib's sinf/cosf/atan2f in place of glibc's) with the host's
    statuses and stage counts; instructions per solve from QEMU's instruction count."""
    from gimbal_jax.firmware import solver_bench as sb
    _need("qemu-system-arm", "qemu-system-arm")
    run = sb.parse_run(sb.run_qemu(m7_image[0]))
    assert run["result"] == "RESULT pass=14 fail=0", run
    assert len(run["solves"]) == 14 and all(s["ok"] for s in run["solves"])
    assert {s["status"] for s in run["solves"]} == {0, 1, 5}
    insn = sorted(s["insn"] for s in run["solves"])
    assert 0 < insn[len(insn) // 2] < 0.001 * 600e6      # median solve < 1 ms at 600 MHz
    assert run["size"]["work"] > 0 and run["insn"]["pointing_error"] > 0


@pytest.fixture(scope="module")
def deployed_tree(tmp_path_factory):
    """`gimbal-jax export --params configs/solver/hybrid_firmware.yaml --target c`: the
    deployed hybrid (DE's stall rule on), the solver of the report."""
    from gimbal_jax.cli.main import main
    from gimbal_jax.firmware.solver_bench import DEPLOYED_PARAMS
    out = str(tmp_path_factory.mktemp("export-c-deployed") / "solver_c")
    assert main(["export", "--config", str(CONFIGS / "two_axis.yaml"), "--params",
                 os.path.join(CONFIGS.parent.parent, DEPLOYED_PARAMS), "--target", "c",
                 "--out", out]) == 0
    return out


def test_deployed_solver_meets_1ms_on_qemu_cortex_m7(deployed_tree, tmp_path):
    """Issue 26's goal on the emulated M7: with DE's stall rule every self-test solve, the
    targets out of reach included (they ran all 25 generations without it), takes at most
    600,000 instructions (1 ms at 600 MHz, one cycle per instruction), and the image's
    self-test passes against the NumPy runtime."""
    from gimbal_jax.firmware import solver_bench as sb
    _need("arm-none-eabi-g++", "gcc-arm-none-eabi")
    _need("qemu-system-arm", "qemu-system-arm")
    with open(os.path.join(deployed_tree, "gjx_solver_config.hpp")) as f:
        assert "c.de.stall_generations = 3;" in f.read()
    try:
        elf, _ = sb.build_image(deployed_tree, str(tmp_path))
    except RuntimeError as e:
        if "libnewlib-arm-none-eabi" in str(e):
            pytest.skip(str(e))
        raise
    run = sb.parse_run(sb.run_qemu(elf))
    assert run["result"] == "RESULT pass=14 fail=0", run
    clamped = [s for s in run["solves"] if s["status"] == 1]
    assert len(clamped) == 4 and all(s["stages"][1] == 3 for s in clamped), clamped
    assert max(s["insn"] for s in run["solves"]) <= 0.001 * 600e6, run["solves"]


def test_report_section_is_replaced_in_place(tmp_path):
    """solver_bench writes its section between its markers and leaves the rest alone."""
    from gimbal_jax.firmware import solver_bench as sb
    m = {"solves": [{"index": 0, "ok": True, "status": 0, "stages": (1, 0, 0), "insn": 900},
                    {"index": 1, "ok": True, "status": 1, "stages": (15, 25, 3),
                     "insn": 2_000_000}],
         "objects": {"gjx_de.cpp.m7.o": (100, 0, 0), "gjx_ziggurat.cpp.m7.o": (6144, 0, 0)},
         "image": (9000, 4, 8), "size": {"work": 2464, "config": 352, "solver": 88},
         "insn": {"pointing_error": 700, "next_double": 97, "standard_normal": 160},
         "versions": {"cxx": "g++ x", "qemu": "qemu y"}, "result": "RESULT pass=2 fail=0"}
    report = tmp_path / "firmware.md"
    report.write_text("# hand-written\n\nkept\n")
    text = sb.section_text(m, ["cold", "behind"], "a test")
    sb.write_section(str(report), text)
    sb.write_section(str(report), text.replace("a test", "again"))
    out = report.read_text()
    assert out.startswith("# hand-written\n\nkept\n") and out.count(sb.BEGIN) == 1
    assert "again" in out and "a test" not in out and "| 1: behind | CLAMPED |" in out
    assert "max 2000000 (3.33 ms" in out and "misses it even at one cycle" in out
    m["solves"][1]["insn"] = 400_000           # 0.67 ms / 2.0 ms
    out = sb.section_text(m, ["cold", "behind"], "a test")
    assert "the max meets it at one cycle per instruction, not at three" in out
    m["solves"][1]["insn"] = 1_500
    out = sb.section_text(m, ["cold", "behind"], "a test")
    assert "the max meets it at one and at three cycles per instruction." in out
    p = {"de": {"strategy": "best1bin", "bound_rule": "reinit", "pop_size": 50,
                "generations": 25, "stall_generations": 3, "stall_tol": 1e-6},
         "hybrid": {"polish_steps": 3}}
    assert "stall rule on (3 generations without an improvement > 1e-06 rad)" in \
        sb.about_text(p, "x")
