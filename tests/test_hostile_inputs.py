"""Hostile input (issue 14): sizes taken on trust and output paths, for solve, simulate,
sweep, reproduce, export and bench; (issue 24) a sweep axis of nested lists and ``report``
on a damaged sweep folder.

Every case runs ``gimbal-jax`` in-process and asserts exit status 2, one stderr line
``gimbal-jax: error: …`` naming the flag (or file, or key) and the accepted range, no
traceback, no hang (an alarm) and nothing left behind in the output folder.  Each
refusal comes before any simulation or compilation, so the whole file runs in seconds,
but for the reports on damaged sweep folders: they copy the one tiny sweep of the
session (``conftest.tiny_sweep_folder``, the compiled program of the tiny-sweep files it
runs beside, ``conftest.SHARED_WORKER``).  The bounds are those of ``gimbal_jax/limits.py``.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import zipfile

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error, npy_bytes

from gimbal_jax import limits
from gimbal_jax.cli.common import UserError, atomic_write

CONFIG = CONFIGS / "two_axis.yaml"
HANG_S = 30  # any single case taking longer is a hang


@pytest.fixture(autouse=True)
def no_hang():
    def fail(signum, frame):
        raise TimeoutError(f"hostile input: no answer within {HANG_S} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(HANG_S)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def listing(folder) -> list[str]:
    return sorted(os.path.relpath(os.path.join(d, n), folder)
                  for d, dirs, files in os.walk(folder) for n in dirs + files)


def refused(run_cli, args, *fragments, folder=None):
    """Exit 2 with one line containing ``fragments``; ``folder`` unchanged."""
    before = listing(folder) if folder is not None else None
    rc, out, err = run_cli(args)
    line = assert_one_line_error(rc, err, *[str(f) for f in fragments])
    if folder is not None:
        assert listing(folder) == before, f"left behind: {set(listing(folder)) - set(before)}"
    return line


# ------------------------------------------------------------------ files claiming sizes

def npz_with(path, member: str, blob: bytes):
    with zipfile.ZipFile(path, "w") as z:
        z.writestr(member, blob)
    return path


TARGET_FILES = {
    # name: (file name, bytes or npz member bytes, fragments of the message)
    "npy-1e12-rows": ("t.npy", npy_bytes((10 ** 12, 3)),
                      ("1000000000000 rows", f"maximum is {limits.MAX_TARGET_ROWS}")),
    "npy-v2-1e12-rows": ("t.npy", npy_bytes((10 ** 12, 3), version=(2, 0)),
                         ("1000000000000 rows",)),
    "npy-1e12-columns": ("t.npy", npy_bytes((10, 10 ** 11)),
                         ("bytes of data", f"maximum is {limits.MAX_ARRAY_BYTES}")),
    "npy-huge-3d": ("t.npy", npy_bytes((1000, 10 ** 6, 3)), ("bytes of data",)),
    "npy-truncated": ("t.npy", npy_bytes((1000, 3)), ("truncated", "24000 bytes")),
    "npy-object-header": ("t.npy", npy_bytes((4, 3), descr="|O"), ("object",)),
    "npy-bad-magic": ("t.npy", b"\x93NUMPX\x01\x00" + b" " * 64, ("cannot read",)),
    "npy-header-only": ("t.npy", b"\x93NUMPY\x01\x00", ("cannot read",)),
}
NPZ_FILES = {
    "npz-1e12-rows": ("targets.npy", npy_bytes((10 ** 12, 3)), ("1000000000000 rows",)),
    "npz-truncated-member": ("targets.npy", npy_bytes((500, 3)), ("truncated",)),
    "npz-raw-member": ("targets", b"not an array", ("cannot read",)),
    "npz-object-member": ("targets.npy", npy_bytes((4, 3), descr="|O"), ("object",)),
}


@pytest.mark.parametrize("case", sorted(TARGET_FILES))
def test_npy_header_sizes_are_checked_before_reading(tmp_path, run_cli, case):
    name, blob, fragments = TARGET_FILES[case]
    path = tmp_path / name
    path.write_bytes(blob)
    refused(run_cli, ["solve", "--config", CONFIG, "--targets", path], path, *fragments,
            folder=tmp_path)


@pytest.mark.parametrize("case", sorted(NPZ_FILES))
def test_npz_member_sizes_are_checked_before_reading(tmp_path, run_cli, case):
    member, blob, fragments = NPZ_FILES[case]
    path = npz_with(tmp_path / "t.npz", member, blob)
    refused(run_cli, ["solve", "--config", CONFIG, "--targets", path], path, *fragments,
            folder=tmp_path)


def test_csv_rows_and_size_are_bounded(tmp_path, run_cli, monkeypatch):
    path = tmp_path / "t.csv"
    path.write_text("x, y, z\n" + "5, 0, 0.06\n" * 12)
    monkeypatch.setattr(limits, "MAX_TARGET_ROWS", 10)
    refused(run_cli, ["solve", "--config", CONFIG, "--targets", path], "t.csv", "line 12",
            "maximum is 10", folder=tmp_path)
    monkeypatch.setattr(limits, "MAX_ARRAY_BYTES", 64)
    refused(run_cli, ["solve", "--config", CONFIG, "--targets", path], "t.csv", "bytes",
            "maximum", folder=tmp_path)


def test_npy_within_a_lowered_limit_is_refused(tmp_path, run_cli, monkeypatch):
    """The limits are read at call time: one place to change them."""
    path = tmp_path / "t.npy"
    np.save(path, np.zeros((20, 3)))
    monkeypatch.setattr(limits, "MAX_TARGET_ROWS", 10)
    refused(run_cli, ["solve", "--config", CONFIG, "--targets", path], "20 rows",
            "maximum is 10", folder=tmp_path)


@pytest.mark.parametrize("seed", ["99999999999999999999", "-1", str(2 ** 32)])
def test_solve_seed_range(tmp_path, run_cli, seed):
    refused(run_cli, ["solve", "--config", CONFIG, "--seed", seed], f"--seed {seed}",
            f"0 to {limits.MAX_SEED}", folder=tmp_path)


def test_targets_folder_is_refused(tmp_path, run_cli):
    (tmp_path / "d.npz").mkdir()
    refused(run_cli, ["solve", "--config", CONFIG, "--targets", tmp_path / "d.npz"],
            "d.npz", "folder", folder=tmp_path)


# ------------------------------------------------------------------ flags claiming sizes

SIM_FLAGS = [
    (["--seeds", "1000000000"], ["--seeds 1000000000", f"1 to {limits.MAX_SEEDS}"]),
    (["--seeds", "0"], ["--seeds 0", f"1 to {limits.MAX_SEEDS}"]),
    (["--seeds", "-3"], ["--seeds -3"]),
    (["--seeds", str(limits.MAX_SEEDS)], ["simulated seconds", str(limits.MAX_CASE_SECONDS)]),
    (["--seeds", "400000", "--scenario", "none,S1,S2", "--duration", "0.02"],
     ["1200000 cases", str(limits.MAX_CASES)]),
    (["--duration", "inf"], ["--duration inf", "(0, 3600]"]),
    (["--duration", "nan"], ["--duration nan", "(0, 3600]"]),
    (["--duration=-inf"], ["--duration -inf"]),
    (["--duration", "1e9"], ["--duration 1000000000", "(0, 3600]"]),
    (["--duration", "3600.001"], ["--duration 3600.001", "(0, 3600]"]),
    (["--duration", "-1"], ["--duration -1", "(0, 3600]"]),
    (["--duration", "0"], ["--duration 0", "(0, 3600]"]),
    (["--duration", "1e-9"], ["--duration 1e-09", "IK period"]),
    (["--duration", "0.0005"], ["--duration 0.0005", "IK period"]),
    (["--duration", "0.03"], ["--duration 0.03", "IK period"]),
    (["--ik-rate", "nan"], ["--ik-rate nan", "(0, 1000]"]),
    (["--ik-rate", "0"], ["--ik-rate 0", "(0, 1000]"]),
    (["--ik-rate", "-5"], ["--ik-rate -5", "(0, 1000]"]),
    (["--ik-rate", "inf"], ["--ik-rate inf", "(0, 1000]"]),
    (["--ik-rate", "1e9"], ["--ik-rate 1000000000", "(0, 1000]"]),
    (["--ik-rate", "3"], ["--ik-rate 3", "divides the control rate"]),
    (["--chunk", "0"], ["--chunk 0", f"1 to {limits.MAX_CHUNK}"]),
    (["--chunk", "-5"], ["--chunk -5", f"1 to {limits.MAX_CHUNK}"]),
    (["--chunk", "1000000000"], ["--chunk 1000000000", f"1 to {limits.MAX_CHUNK}"]),
]


@pytest.mark.parametrize("flags, fragments", SIM_FLAGS, ids=[" ".join(f) for f, _ in SIM_FLAGS])
def test_simulate_sizes(tmp_path, run_cli, flags, fragments):
    refused(run_cli, ["simulate", "--config", CONFIG, "--solver", "analytic",
                      "--save", tmp_path / "runs", *flags], *fragments, folder=tmp_path)


@pytest.mark.parametrize("seeds, fragments", [
    ("1000000000", ["--seeds 1000000000", f"1 to {limits.MAX_SEEDS}"]),
    ("0", ["--seeds 0"]),
    ("-7", ["--seeds -7"]),
    ("200000", ["--seeds 200000", "cases", str(limits.MAX_CASES)]),
    ("3000", ["--seeds 3000", "simulated seconds", str(limits.MAX_CASE_SECONDS)]),
])
def test_reproduce_seeds(tmp_path, run_cli, seeds, fragments):
    refused(run_cli, ["reproduce", "--seeds", seeds, "--out", tmp_path / "rep"], *fragments,
            folder=tmp_path)


@pytest.mark.parametrize("duration, fragments", [
    ("0", ["--duration 0", "(0, 3600]"]), ("nan", ["--duration nan"]),
    ("inf", ["--duration inf"]), ("1e9", ["--duration 1000000000"]),
    ("0.013", ["--duration 0.013", "IK period"]),
])
def test_reproduce_duration(tmp_path, run_cli, duration, fragments):
    refused(run_cli, ["reproduce", "--seeds", "1", "--duration", duration, "--no-stabilised",
                      "--out", tmp_path / "rep"], *fragments, folder=tmp_path)


SPEC = """\
base_config: {base}
solvers: [analytic, hybrid]
scenarios: [S1]
trajectories: [circular]
seeds: {seeds}
simulation: {{duration_s: {duration}{sim_extra}}}
axes:
  - {{param: {axis_param}, {axis}}}
chunk_size: {chunk}
"""

SPEC_CASES = {
    "seeds-1e9": ({"seeds": 1000000000}, ["seeds", f"at most {limits.MAX_SEEDS}"]),
    "seeds-zero": ({"seeds": 0}, ["seeds"]),
    "seed-value-1e30": ({"seeds": "[1, 1000000000000000000000000000000]"},
                        ["seeds", f"0 to {limits.MAX_SEED}"]),
    "seed-value-negative": ({"seeds": "[1, -2]"}, ["seeds"]),
    "cases-over": ({"seeds": 400000}, ["1200000 cases", str(limits.MAX_CASES)]),
    "case-seconds-over": ({"seeds": 200, "duration": 3600}, ["simulated seconds"]),
    "duration-1e9": ({"duration": "1.0e+9"}, ["simulation.duration_s", "3600"]),
    "duration-inf": ({"duration": ".inf"}, ["simulation.duration_s", "finite"]),
    "duration-nan": ({"duration": ".nan"}, ["simulation.duration_s", "finite"]),
    "duration-negative": ({"duration": -1}, ["simulation.duration_s", "> 0"]),
    "duration-tiny": ({"duration": "1.0e-9"}, ["simulation.duration_s", "IK period"]),
    "duration-off-grid": ({"duration": 0.0005}, ["simulation.duration_s", "IK period"]),
    "ik-rate-nan": ({"sim_extra": ", ik_rate_hz: .nan"}, ["simulation.ik_rate_hz"]),
    "ik-rate-zero": ({"sim_extra": ", ik_rate_hz: 0"}, ["simulation.ik_rate_hz"]),
    "ik-rate-huge": ({"sim_extra": ", ik_rate_hz: 1.0e+9"}, ["simulation.ik_rate_hz"]),
    "range-1e9-points": ({"axis": "range: [0.1, 0.9, 1000000000]"},
                         ["axes[0].range", str(limits.MAX_CASES)]),
    "log-range-1e9-points": ({"axis": "log_range: [0.1, 0.9, 1000000000]"},
                             ["axes[0].log_range", str(limits.MAX_CASES)]),
    "random-1e9-draws": ({"axis": "random: {low: 0.1, high: 0.9, n: 1000000000}"},
                         ["axes[0].random.n", str(limits.MAX_CASES)]),
    "pop-size-1e9": ({"axis_param": "solver.pop_size", "axis": "values: [50, 1000000000]"},
                     ["axes[0].param", "pop_size from 0 to 10000"]),
    "generations-1e9": ({"axis_param": "solver.generations", "axis": "values: [1000000000]"},
                        ["generations from 0 to 10000"]),
    "polish-1e9": ({"axis_param": "solver.polish_steps", "axis": "values: [1000000000]"},
                   ["polish_steps from 0 to 100"]),
    "axis-nested-list": ({"axis": "values: [[0.5, 0.6], 0.8]"},
                         ["axes[0].values[0]", "expected a number for params.de.F",
                          "found [0.5, 0.6]"]),
    "axis-nested-list-sim": ({"axis_param": "sim.ik_rate_hz", "axis": "values: [50, [50, 100]]"},
                             ["axes[0].values[1]", "expected a number for sim.ik_rate_hz",
                              "found [50, 100]"]),
    "axis-nested-list-static": ({"axis_param": "sim.prediction", "axis": "values: [[hold]]"},
                                ["axes[0].values[0]", "single value", "not a list"]),
    "chunk-zero": ({"chunk": 0}, ["chunk_size"]),
    "chunk-1e9": ({"chunk": 1000000000}, ["chunk_size", str(limits.MAX_CHUNK)]),
}


def write_spec(folder, **over):
    fields = {"base": CONFIG, "seeds": 2, "duration": 0.2, "sim_extra": "",
              "axis": "values: [0.5, 0.8]", "axis_param": "params.de.F",
              "chunk": 4, **over}
    path = folder / "spec.yaml"
    path.write_text(SPEC.format(**fields))
    return path


@pytest.mark.parametrize("case", sorted(SPEC_CASES))
def test_sweep_dry_run_spec_sizes(tmp_path, run_cli, case):
    over, fragments = SPEC_CASES[case]
    spec = write_spec(tmp_path, **over)
    refused(run_cli, ["sweep", spec, "--dry-run"], "spec.yaml", *fragments, folder=tmp_path)


@pytest.mark.parametrize("chunk", ["0", "-5", "1000000000"])
def test_sweep_chunk_flag(tmp_path, run_cli, chunk):
    spec = write_spec(tmp_path)
    for extra in (["--dry-run"], ["--out", tmp_path / "out"]):
        refused(run_cli, ["sweep", spec, "--chunk", chunk, *extra], f"--chunk {chunk}",
                f"1 to {limits.MAX_CHUNK}", folder=tmp_path)


def test_sweep_run_of_a_nested_list_axis_is_refused_before_any_work(tmp_path, run_cli):
    """Not only the dry run: the run itself (the values reached expand.build_cases)."""
    spec = write_spec(tmp_path, axis="values: [[0.5, 0.6], 0.8]")
    refused(run_cli, ["sweep", spec, "--out", tmp_path / "out", "--quiet"], "spec.yaml",
            "axes[0].values[0]", "expected a number for params.de.F", folder=tmp_path)


def test_sweep_fabrik_iterations_bounded(tmp_path, run_cli):
    spec = write_spec(tmp_path, axis_param="solver.max_iterations", axis="values: [10**9]")
    spec.write_text(spec.read_text().replace("[analytic, hybrid]", "[fabrik]")
                    .replace("10**9", "1000000000"))
    refused(run_cli, ["sweep", spec, "--dry-run"], "max_iterations from 0 to 1000",
            folder=tmp_path)


def test_sweep_dry_run_within_limits_still_plans(tmp_path, run_cli):
    rc, out, err = run_cli(["sweep", write_spec(tmp_path), "--dry-run"])
    assert rc == 0, err
    assert "6 cases in 2 compiled groups" in out


@pytest.mark.parametrize("flags, fragments", [
    (["sim", "--duration", "inf"], ["--duration inf", "(0, 3600]"]),
    (["sim", "--duration", "nan"], ["--duration nan"]),
    (["sim", "--chunk", "0"], ["--chunk 0", f"1 to {limits.MAX_CHUNK}"]),
    (["sim", "--chunk", "-5"], ["--chunk -5"]),
    (["sim", "--sizes", "1,1000000000"], ["--sizes 1000000000", str(limits.MAX_CASES)]),
    (["sim", "--full-check", "-1"], ["--full-check -1"]),
    (["ik", "--targets", "1000000000"], ["--targets 1000000000"]),
    (["ik", "--repeats", "0"], ["--repeats 0"]),
    (["runtime", "--cold", "1000000000"], ["--cold 1000000000"]),
    (["sim", "--convergence", "10,1000000000"], ["--convergence 1000000000",
                                                 str(limits.MAX_SUBSTEPS)]),
    (["sim", "--convergence", "ten"], ["--convergence 'ten'"]),
])
def test_bench_sizes(tmp_path, run_cli, flags, fragments):
    refused(run_cli, ["bench", flags[0], "--out", tmp_path / "b", *flags[1:]], *fragments,
            folder=tmp_path)


# ------------------------------------------------------------------ output paths

@pytest.fixture
def paths(tmp_path):
    """An existing folder, an existing regular file, and a path below that file."""
    (tmp_path / "adir").mkdir()
    (tmp_path / "adir.npy").mkdir()
    (tmp_path / "adir.npz").mkdir()
    (tmp_path / "afile").write_text("keep me\n")
    return tmp_path


def _solve(paths, out):
    return ["solve", "--config", CONFIG, "--targets", paths / "missing-never-read.npy",
            "--out", out]


FILE_OUT = [  # command builder, --out value, fragments
    ("solve", "adir.npy", ["adir.npy", "existing folder"]),
    ("solve", "adir", ["adir", "existing folder"]),
    ("solve", "afile/q.npy", ["afile/q.npy", "is a file, not a folder"]),
    ("solve", "afile/sub/q.npy", ["afile/sub/q.npy", "is a file, not a folder"]),
    ("solve", "nowhere/q.npy", ["nowhere/q.npy", "does not exist"]),
    ("solve", "q.txt", ["q.txt", "ending in .npy"]),
    ("solve", "", ["--out", "empty path"]),
    ("solve", "adir/", ["adir/", "existing folder"]),
    ("export", "adir.npz", ["adir.npz", "existing folder"]),
    ("export", "afile/a.npz", ["afile/a.npz", "is a file, not a folder"]),
    ("export", "nowhere/a.npz", ["nowhere/a.npz", "does not exist"]),
    ("export", "a.npy", ["a.npy", "ending in .npz"]),
]


@pytest.mark.parametrize("cmd, out, fragments", FILE_OUT,
                         ids=[f"{c}-{o or 'empty'}" for c, o, _ in FILE_OUT])
def test_file_outputs(paths, run_cli, cmd, out, fragments):
    target = str(paths / out) if out else ""
    if out.endswith("/"):
        target += "/"
    args = _solve(paths, target) if cmd == "solve" else ["export", "--out", target]
    refused(run_cli, args, *fragments, folder=paths)
    assert (paths / "afile").read_text() == "keep me\n"


def _folder_cmd(cmd, out, paths):
    if cmd == "simulate":
        return ["simulate", "--config", CONFIG, "--solver", "analytic", "--seeds", "2",
                "--duration", "0.2", "--save", out]
    if cmd == "sweep":
        return ["sweep", write_spec(paths), "--out", out, "--quiet"]
    if cmd == "reproduce":
        return ["reproduce", "--seeds", "2", "--out", out]
    return ["bench", cmd.split("-", 1)[1], "--out", out]


FOLDER_CMDS = ["simulate", "sweep", "reproduce", "bench-sim", "bench-ik", "bench-runtime"]


@pytest.mark.parametrize("cmd", FOLDER_CMDS)
@pytest.mark.parametrize("out, fragments", [
    ("afile", ["afile", "is an existing file, not a folder"]),
    ("afile/run", ["afile/run", "is a file, not a folder"]),
    ("afile/a/b", ["afile/a/b", "is a file, not a folder"]),
])
def test_folder_outputs(paths, run_cli, cmd, out, fragments):
    flag = "--save" if cmd == "simulate" else "--out"
    args = _folder_cmd(cmd, paths / out, paths)
    refused(run_cli, args, flag, *fragments, folder=paths)
    assert (paths / "afile").read_text() == "keep me\n"


@pytest.mark.parametrize("cmd, inside, kind, fragments", [
    ("simulate", "runs.npz", "dir", ["runs.npz", "existing folder"]),
    ("simulate", "summary.json", "dir", ["summary.json", "existing folder"]),
    ("sweep", "chunks", "file", ["chunks", "is an existing file"]),
    ("sweep", "results.csv", "dir", ["results.csv", "existing folder"]),
    ("sweep", "manifest.json", "dir", ["manifest.json", "existing folder"]),
    ("reproduce", "run-seeds2", "file", ["run-seeds2", "is an existing file"]),
    ("reproduce", "budget", "file", ["budget", "is an existing file"]),
    ("reproduce", "paper-seeds2.yaml", "dir", ["paper-seeds2.yaml", "existing folder"]),
    ("reproduce", "run-seeds2/chunks", "file", ["chunks", "is an existing file"]),
])
def test_what_a_command_writes_inside_its_folder(tmp_path, run_cli, cmd, inside, kind,
                                                 fragments):
    out = tmp_path / "out"
    target = out / inside
    target.parent.mkdir(parents=True)
    if kind == "dir":
        target.mkdir()
    else:
        target.write_text("x")
    refused(run_cli, _folder_cmd(cmd, out, tmp_path), *fragments, folder=out)


# ------------------------------------------------------------------ atomic writes

def test_atomic_write_failure_leaves_nothing(tmp_path):
    path = tmp_path / "q.npy"
    path.write_bytes(b"old")

    def boom(fh):
        fh.write(b"partial")
        raise RuntimeError("disk full, say")

    with pytest.raises(RuntimeError):
        atomic_write(path, boom)
    assert path.read_bytes() == b"old"
    assert listing(tmp_path) == ["q.npy"]


def test_atomic_write_onto_a_folder_is_a_user_error(tmp_path):
    (tmp_path / "q.npy").mkdir()
    with pytest.raises(UserError, match="cannot write"):
        atomic_write(tmp_path / "q.npy", lambda fh: np.save(fh, np.zeros(3)))
    assert listing(tmp_path) == ["q.npy"]


def test_solve_overwrites_atomically(tmp_path, run_cli):
    """The one case that runs: a small solve replaces an existing --out, no temp left."""
    targets = tmp_path / "t.npy"
    np.save(targets, np.array([[5.0, 0.0, 0.06], [4.0, 1.0, 0.5]] * 4))
    out = tmp_path / "q.npy"
    out.write_bytes(b"old")
    rc, _, err = run_cli(["solve", "--config", CONFIG, "--targets", targets, "--out", out])
    assert rc == 0, err
    assert np.load(out).shape == (8, 2)
    assert listing(tmp_path) == ["q.npy", "q.status.npy", "t.npy"]   # statuses beside it
    assert oct(os.stat(out).st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ------------------------------------------------------------------ damaged sweep folders

def _drop_manifest(d):
    (d / "manifest.json").unlink()


def _drop_metrics(d):
    rows = json.loads((d / "results.json").read_text())
    for r in rows:
        del r["los_error_deg"], r["energy_pos_J"]
    del rows[0]["encoder_los_error_deg"]
    (d / "results.json").write_text(json.dumps(rows))


def _truncate_traces(d):
    blob = (d / "traces.npz").read_bytes()
    (d / "traces.npz").write_bytes(blob[: len(blob) // 2])


DAMAGED = {  # damage, fragments of the report's note, figures written, figures left out
    "no-manifest": (_drop_manifest,
                    ["manifest.json: missing", "run duration are unknown",
                     "Figure 1 and the tracking paths of Figure 3"],
                    ["fig3_histograms.png"],
                    ["fig1_error_over_time.png", "fig3_tracking_paths.png"]),
    "rows-lack-metrics": (_drop_metrics,
                          ["results.json: 2 of 2 rows lack los_error_deg (first: case 0)",
                           "2 of 2 rows lack energy_pos_J",
                           "1 of 2 rows lack encoder_los_error_deg", "rebuilds it"],
                          ["fig1_error_over_time.png", "fig3_histograms.png"], []),
    "truncated-traces": (_truncate_traces,
                         ["traces.npz: truncated or corrupt", "BadZipFile",
                          "figures of traces (1 and 3) are left out", "rebuilds it"],
                         [], ["fig1_error_over_time.png", "fig3_histograms.png"]),
}


@pytest.mark.parametrize("case", sorted(DAMAGED))
def test_report_on_a_damaged_sweep_folder_writes_what_it_can(tmp_path, run_cli,
                                                             tiny_sweep_folder, case):
    """A report, not a traceback: its top says what the folder lacks, the tables are
    there, the figures that need the missing part are not."""
    damage, fragments, written, left_out = DAMAGED[case]
    out = tmp_path / "sweep"
    shutil.copytree(tiny_sweep_folder, out)
    damage(out)
    rc, stdout, err = run_cli(["report", out, "--no-latency"])
    assert rc == 0, err
    assert "Traceback" not in err
    assert "the folder is incomplete" in stdout, stdout
    text = (out / "report.md").read_text()
    head = text.split("## LOS error")[0]
    assert "This folder is incomplete" in head, head
    for frag in fragments:
        assert frag in head, f"{frag!r} not in {head!r}"
    assert "| analytic | S1 | " in text   # the table of what is there
    for name in written:
        assert (out / name).exists() and f"({name})" in text, name
    for name in left_out:
        assert not (out / name).exists() and name not in text, name


def test_report_on_rows_naming_no_run_is_one_line(tmp_path, run_cli, tiny_sweep_folder):
    out = tmp_path / "sweep"
    shutil.copytree(tiny_sweep_folder, out)
    (out / "results.json").write_text(json.dumps([{"los_error_deg": 0.1}, {"solver": "x"}]))
    refused(run_cli, ["report", out, "--no-latency"], out / "results.json",
            "no result row names its run", folder=out)
