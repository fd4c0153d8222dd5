"""Hostile artifacts (issue 14): any corruption of an exported solver is one ``ArtifactError``.

A real exported artifact is damaged in every way a disk, a transfer or a hand edit can:
single flipped bytes anywhere in the zip structure (a fixed-seed fuzz plus the header
fields that decide how zipfile reads a member), member headers claiming 10¹² elements,
raw (non-.npy) members, and parameters out of bounds in a file re-checksummed so that
only the bounds can catch them.  The library must raise ``ArtifactError`` (one line,
naming the file) and nothing else, quickly (an alarm catches a hang); the commands that
load artifacts must exit 2 with one line and no traceback.  Bounds: gimbal_jax/limits.py.
"""
from __future__ import annotations

import io
import json
import signal
import struct
import zipfile

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error, npy_bytes

from gimbal_jax import limits
from gimbal_jax.config.solver import SolverParams
from gimbal_jax.runtime import ArtifactError, load_solver, read_artifact
from gimbal_jax.runtime.artifact import write_artifact

HANG_S = 30


@pytest.fixture(autouse=True)
def no_hang():
    def fail(signum, frame):
        raise TimeoutError(f"hostile artifact: no answer within {HANG_S} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(HANG_S)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def refused(path, *fragments) -> str:
    """load_solver(path) raises ArtifactError: one line naming the file and ``fragments``."""
    with pytest.raises(ArtifactError) as info:
        load_solver(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path)), msg
    for f in fragments:
        assert str(f) in msg, f"{f!r} not in {msg!r}"
    return msg


# ------------------------------------------------------------------ flipped bytes

def _structural_offsets(data: bytes) -> list[int]:
    """Offsets of the zip fields that decide how a member is read: flags, method, CRC,
    sizes and name/extra lengths of the first and last local headers and of their
    central-directory entries, and the end-of-central-directory record."""
    z = zipfile.ZipFile(io.BytesIO(data))
    infos = z.infolist()
    offs = []
    for info in (infos[0], infos[-1]):
        offs += [info.header_offset + k for k in (4, 6, 8, 14, 18, 22, 26, 28)]
    cd = data.rindex(b"PK\x01\x02")        # the last central-directory entry
    offs += [cd + k for k in (6, 8, 10, 16, 20, 24, 28, 30, 42)]
    eocd = data.rindex(b"PK\x05\x06")
    offs += [eocd + k for k in (8, 10, 12, 16)]
    return offs


def _attribute_offsets(data: bytes) -> set[int]:
    """Bytes that hold no content and that nothing reads: each directory entry's
    "version made by" (2 bytes) and external file attributes (4 bytes)."""
    out, pos = set(), data.index(b"PK\x01\x02")
    while data[pos:pos + 4] == b"PK\x01\x02":
        out |= {pos + 4, pos + 5, pos + 38, pos + 39, pos + 40, pos + 41}
        nlen, xlen, clen = struct.unpack("<HHH", data[pos + 28:pos + 34])
        pos += 46 + nlen + xlen + clen
    return out


def test_flipped_bytes_anywhere_are_artifact_errors(artifact, tmp_path):
    """40 random offsets (seed 0) and the structural fields: each flip is one
    ArtifactError (never NotImplementedError, RuntimeError "encrypted", BadZipFile,
    zlib.error …), except in the directory's attribute bytes, which hold no content:
    the artifact then loads, its checksum intact."""
    data = artifact.read_bytes()
    rng = np.random.default_rng(0)
    offsets = sorted(set(rng.choice(len(data), 40, replace=False).tolist()
                         + _structural_offsets(data)))
    harmless = _attribute_offsets(data)
    bad = tmp_path / "flipped.npz"
    for i, off in enumerate(offsets):
        b = bytearray(data)
        b[off] ^= int(rng.integers(1, 256)) if i % 2 else 0xFF
        bad.write_bytes(bytes(b))
        if off in harmless:
            assert load_solver(bad).name == "hybrid"
            continue
        msg = refused(bad)
        assert "Traceback" not in msg, msg


@pytest.mark.parametrize("cut", [0, 1, 22, 100, 3000, -1, -22, -23])
def test_truncated_anywhere(artifact, tmp_path, cut):
    data = artifact.read_bytes()
    bad = tmp_path / "cut.npz"
    bad.write_bytes(data[:cut] if cut >= 0 else data[:len(data) + cut])
    refused(bad)


# ------------------------------------------------------------------ members

def _members(path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {i.filename: z.read(i) for i in z.infolist()}


def _write_zip(path, members: dict[str, bytes], compression=zipfile.ZIP_STORED):
    with zipfile.ZipFile(path, "w", compression) as z:
        for name, blob in members.items():
            z.writestr(name, blob)
    return path


MEMBER_CASES = {
    # name: (member replaced or added, its bytes, message fragments)
    "1e12-elements": ("selftest_targets.npy", npy_bytes((10 ** 12,)),
                      ("selftest_targets.npy", "(1000000000000,)",
                       f"maximum {limits.MAX_ARTIFACT_MEMBER_BYTES}")),
    "1e12-rows-v2": ("chain_origins.npy", npy_bytes((10 ** 12, 3), version=(2, 0)),
                     ("chain_origins.npy", "maximum")),
    "huge-metadata": ("metadata.npy", npy_bytes((1 << 40,), "|u1"), ("metadata.npy",)),
    "claims-more-than-held": ("selftest_q.npy", npy_bytes((1000, 2)),
                              ("selftest_q.npy", "16000 data bytes", "holds 96")),
    "object-dtype": ("selftest_q.npy", npy_bytes((2,), "|O"), ("selftest_q.npy",)),
    "record-dtype": ("selftest_q.npy", npy_bytes((2,), [("a", "<f8")], data=b"\0" * 16),
                     ("selftest_q.npy", "not a plain number type")),
    "string-dtype": ("selftest_q.npy", npy_bytes((2,), "<U8", data=b"\0" * 64),
                     ("selftest_q.npy", "not a plain number type")),
    "negative-shape": ("selftest_q.npy", npy_bytes((-1,)), ("selftest_q.npy",)),
    "raw-metadata": ("metadata.npy", b'{"format": "gimbal_jax.solver"}', ("metadata.npy",)),
    "raw-member-added": ("notes.txt", b"hello", ("'notes.txt'", "expected NAME.npy")),
    "raw-member-no-suffix": ("metadata", b"{}", ("'metadata'", "expected NAME.npy")),
    "pickled-array": ("selftest_q.npy", None, ("selftest_q.npy",)),
}


@pytest.mark.parametrize("case", sorted(MEMBER_CASES))
def test_member_headers_and_raw_members(artifact, tmp_path, case):
    name, blob, fragments = MEMBER_CASES[case]
    if blob is None:  # an object array saved with a pickle
        buf = io.BytesIO()
        np.save(buf, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        blob = buf.getvalue()
    members = _members(artifact)
    members[name] = blob
    refused(_write_zip(tmp_path / f"{case}.npz", members), *fragments)


def test_deflated_artifact_still_loads(artifact, tmp_path):
    """np.savez_compressed layout: the reader is not tied to one zip layout."""
    ok = _write_zip(tmp_path / "deflated.npz", _members(artifact), zipfile.ZIP_DEFLATED)
    assert load_solver(ok).name == "hybrid"


def test_too_many_members(artifact, tmp_path):
    members = _members(artifact)
    tiny = npy_bytes((1,), data=b"\0" * 8)
    members.update({f"selftest_pad{i}.npy": tiny for i in range(limits.MAX_ARTIFACT_MEMBERS)})
    refused(_write_zip(tmp_path / "many.npz", members), "members",
            f"maximum {limits.MAX_ARTIFACT_MEMBERS}")


def test_oversize_file_is_refused_before_reading(artifact, tmp_path, monkeypatch):
    monkeypatch.setattr(limits, "MAX_ARTIFACT_BYTES", artifact.stat().st_size - 1)
    refused(artifact, f"maximum {artifact.stat().st_size - 1} bytes")


def test_folder_and_missing_file(tmp_path):
    refused(tmp_path, "found a folder")
    refused(tmp_path / "nope.npz", "file not found")


# ------------------------------------------------------------------ re-checksummed parameters

def _edit(d: dict, dotted: str, value):
    *head, last = dotted.split(".")
    for k in head:
        d = d[k]
    if value is _DELETE:
        del d[last]
    else:
        d[last] = value


_DELETE = object()

PARAM_CASES = {
    # dotted key in metadata["solver"] → (value, message fragments)
    "de.generations": (10 ** 9, ("de.generations", "10000")),
    "fabrik.max_iterations": (10 ** 9, ("fabrik.max_iterations", "1000")),
    "de.pop_size": (10 ** 9, ("de.pop_size", "10000")),
    "hybrid.polish_steps": (10 ** 9, ("hybrid.polish_steps", "100")),
    "hybrid.n_spread": (10 ** 9, ("hybrid.n_spread",)),
    "de.F": ("fast", ("de.F", "finite number")),
    "de.CR": (1.5, ("de.CR", "1.0")),
    "de.tol": (-1.0, ("de.tol",)),
    "fabrik.tol": (True, ("fabrik.tol",)),
    "fabrik.joint_gain": ("abc", ("fabrik.joint_gain",)),
    "weights.inertia": ([1.0, 2.0, 3.0], ("weights.inertia",)),
    "weights.motion": (-1.0, ("weights.motion",)),
    "seed": (-5, ("seed",)),
    "name": ("simplex", ("unknown solver",)),
    "de": ([1, 2], ("de must be a mapping",)),
    "de.strategy": (["best1bin"], ("strategy",)),
    "hybrid.spread": (_DELETE, ("missing hybrid.spread",)),
}


def _recheck(artifact, dst, edit_meta=None, edit_arrays=None, edit_chain=None):
    """Rewrite ``artifact`` with edits and a valid checksum (write_artifact recomputes it)."""
    art = read_artifact(artifact)
    meta = json.loads(json.dumps(art.metadata))
    for k in ("format", "format_version"):
        meta.pop(k)
    arrays, chain = dict(art.arrays), dict(art.chain)
    if edit_meta:
        edit_meta(meta)
    if edit_arrays:
        edit_arrays(arrays)
    if edit_chain:
        edit_chain(chain)
    write_artifact(str(dst), chain, arrays, meta)
    return dst


@pytest.mark.parametrize("key", sorted(PARAM_CASES))
def test_rechecksummed_parameters_out_of_bounds(artifact, tmp_path, key):
    value, fragments = PARAM_CASES[key]
    bad = _recheck(artifact, tmp_path / "params.npz",
                   edit_meta=lambda m: _edit(m["solver"], key, value))
    read_artifact(bad)                     # the checksum holds: only the bounds catch it
    refused(bad, "artifact parameters", *fragments)


def test_evaluation_budget_is_bounded(artifact, tmp_path):
    """Each size within its own bound, their product over MAX_RUNTIME_EVALUATIONS."""
    def edit(m):
        m["solver"]["de"].update(pop_size=10_000, generations=10_000)
    refused(_recheck(artifact, tmp_path / "budget.npz", edit_meta=edit),
            "evaluations per solve", f"maximum {limits.MAX_RUNTIME_EVALUATIONS}")


def test_rechecksummed_sizes_of_arrays(artifact, tmp_path):
    many = limits.MAX_SELFTEST_VECTORS + 1

    def grow(a):
        a["selftest_targets"] = np.ones((many, 3))
        a["selftest_q_prev"] = np.zeros((many, 2))
    refused(_recheck(artifact, tmp_path / "vectors.npz", edit_arrays=grow),
            f"{many} self-test vectors", f"maximum {limits.MAX_SELFTEST_VECTORS}")

    def joints(c):
        n = limits.MAX_ARTIFACT_JOINTS + 1
        c.update(origins=np.zeros((n, 3)), axes=np.tile([0.0, 0.0, 1.0], (n, 1)),
                 limits=np.tile([-1.0, 1.0], (n, 1)))
    refused(_recheck(artifact, tmp_path / "joints.npz", edit_chain=joints),
            "joints", f"maximum {limits.MAX_ARTIFACT_JOINTS}")

    def swap_limits(c):
        c["limits"] = c["limits"][:, ::-1].copy()
    refused(_recheck(artifact, tmp_path / "limits.npz", edit_chain=swap_limits),
            "invalid chain limits")

    def malformed(a):
        a["selftest_de_u"] = np.zeros((1,))
    refused(_recheck(artifact, tmp_path / "malformed.npz", edit_arrays=malformed),
            "self-test")


def test_metadata_edits_without_a_checksum_fix(artifact, tmp_path):
    """Metadata that is not JSON, NaN in it, deep nesting: ArtifactError, not
    JSONDecodeError/RecursionError/ValueError from the canonical re-serialisation."""
    members = _members(artifact)
    for i, text in enumerate([b"\xff\xfe", b'{"format": NaN}', b"[" * 100_000 + b"]" * 100_000,
                              b'"just a string"']):
        buf = io.BytesIO()
        np.save(buf, np.frombuffer(text, np.uint8))
        members["metadata.npy"] = buf.getvalue()
        refused(_write_zip(tmp_path / f"meta{i}.npz", members))
    members = _members(artifact)
    buf = io.BytesIO()
    np.save(buf, np.zeros(3, np.uint8))
    members["checksum.npy"] = buf.getvalue()
    refused(_write_zip(tmp_path / "cks.npz", members), "checksum")


def test_a_valid_artifact_still_loads(artifact):
    s = load_solver(artifact)
    q, info = s.solve(np.array([4.0, -1.0, 0.8]))
    assert info.error <= 1e-6


# ------------------------------------------------------------------ the commands

def _damaged(artifact, tmp_path):
    data = bytearray(artifact.read_bytes())
    cd = data.rindex(b"PK\x01\x02")
    data[cd + 10] ^= 0x0F   # compression method of a central-directory entry
    flipped = tmp_path / "method.npz"
    flipped.write_bytes(bytes(data))
    enc = bytearray(artifact.read_bytes())
    enc[cd + 8] |= 0x01      # "encrypted" flag
    encrypted = tmp_path / "encrypted.npz"
    encrypted.write_bytes(bytes(enc))
    members = _members(artifact)
    members["selftest_q.npy"] = npy_bytes((10 ** 12,))
    huge = _write_zip(tmp_path / "huge.npz", members)
    steps = _recheck(artifact, tmp_path / "gens.npz",
                     edit_meta=lambda m: _edit(m["solver"], "de.generations", 10 ** 9))
    return {"method": (flipped, "compression method"), "encrypted": (encrypted, "encrypted"),
            "huge": (huge, "maximum"), "generations": (steps, "de.generations")}


def test_commands_that_load_artifacts_exit_2_with_one_line(artifact, tmp_path, run_cli):
    cfg = CONFIGS / "example_minimal.yaml"
    for what, (path, fragment) in _damaged(artifact, tmp_path).items():
        rc, _, err = run_cli(["export", "--verify", path])
        assert_one_line_error(rc, err, str(path), fragment)
        rc, _, err = run_cli(["hil", "--port", "socket://127.0.0.1:9", "--solver", path,
                              "--config", cfg, "--duration", "0.1"])
        assert_one_line_error(rc, err, str(path), fragment)
        rc, _, err = run_cli(["hil-bench", "--solver", path, "--config", cfg,
                              "--out", tmp_path / "bench.md", "--seconds", "0.1"])
        assert_one_line_error(rc, err, str(path), fragment)
        assert not (tmp_path / "bench.md").exists()


def test_the_fixture_is_a_stored_zip_of_npy_members(artifact):
    """The structural offsets above assume np.savez's layout: stored .npy members."""
    with zipfile.ZipFile(artifact) as z:
        assert all(i.filename.endswith(".npy") and i.compress_type == zipfile.ZIP_STORED
                   for i in z.infolist())


# ------------------------------------------------------------------ one set of bounds

@pytest.mark.parametrize("section, key, factory", [
    ("de", "pop_size", "pop_size"), ("de", "generations", "generations"),
    ("fabrik", "max_iterations", "max_iterations"), ("hybrid", "polish_steps", "polish_steps"),
])
def test_runtime_and_config_share_the_size_bounds(example_gimbal, section, key, factory):
    """A parameter file's maximum loads in the runtime; one more is refused by both."""
    from gimbal_jax.config import ConfigError, parse
    from gimbal_jax.deploy.export import resolved_params
    from gimbal_jax.runtime import RuntimeSolver
    from gimbal_jax.runtime.kinematics import chain_arrays_from_config

    top = limits.SOLVER_STATIC_MAX[factory]
    chain = chain_arrays_from_config(example_gimbal)
    small = {"de": {"pop_size": 4, "generations": 0}} if section == "de" else {}
    body = {"name": "hybrid", **small}
    body.setdefault(section, {})[key] = top
    RuntimeSolver(chain, resolved_params(parse(SolverParams, body), 2))
    body[section][key] = top + 1
    with pytest.raises(ConfigError):
        parse(SolverParams, body)
    p = resolved_params(parse(SolverParams, {**body, section: {**body[section], key: top}}), 2)
    p[section][key] = top + 1
    with pytest.raises(ArtifactError, match=f"{section}.{key}"):
        RuntimeSolver(chain, p)
