"""The exported-solver artifact: one ``.npz`` file, written and verified with NumPy only.

Contents (all plain arrays, no pickles):

* ``chain_<key>`` — the kinematic chain (``origins`` (n, 3) m, ``axes`` (n, 3),
  ``limits`` (n, 2) rad, ``cam_origin``, ``cam_los``, ``cam_up`` (3,));
* ``selftest_<name>`` — self-test vectors (see :mod:`gimbal_jax.runtime.selftest`);
* ``metadata`` — UTF-8 JSON as uint8: format name and version, the solver and
  every parameter, where they came from, exporter versions;
* ``checksum`` — ASCII hex sha256 of :func:`canonical_bytes` of all the above.

The checksum covers every array (name, dtype, shape, little-endian C-order
bytes, in name order) and the canonical JSON of the metadata (sorted keys, no
whitespace), so it does not depend on zip layout or compression.
"""
from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
import zlib
from typing import Mapping, NamedTuple

import numpy as np

__all__ = ["Artifact", "ArtifactError", "CHAIN_KEYS", "FORMAT_NAME", "FORMAT_VERSION",
           "canonical_bytes", "check_geometry", "checksum", "read_artifact", "write_artifact"]

FORMAT_NAME = "gimbal_jax.solver"
FORMAT_VERSION = 1
CHAIN_KEYS = ("origins", "axes", "limits", "cam_origin", "cam_los", "cam_up")
GEOMETRY_ATOL = 1e-9


class ArtifactError(ValueError):
    """An artifact that cannot be used: unreadable, corrupted, wrong version, mismatched."""


class Artifact(NamedTuple):
    """metadata: dict; chain: dict of float64 arrays (CHAIN_KEYS); arrays: all other arrays."""

    path: str
    metadata: dict
    chain: dict
    arrays: dict


def _canonical_json(metadata: Mapping) -> bytes:
    return json.dumps(metadata, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode("ascii")


def canonical_bytes(arrays: Mapping[str, np.ndarray], metadata: Mapping):
    """Yield the canonical serialisation (bytes chunks) that the checksum is taken over."""
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        a = a.astype(a.dtype.newbyteorder("<"), copy=False)
        yield f"{name}\0{a.dtype.str}\0{a.shape!r}\0".encode("ascii")
        yield a.tobytes()
    yield b"metadata\0" + _canonical_json(metadata)


def checksum(arrays: Mapping[str, np.ndarray], metadata: Mapping) -> str:
    """sha256 (hex) of :func:`canonical_bytes`."""
    h = hashlib.sha256()
    for chunk in canonical_bytes(arrays, metadata):
        h.update(chunk)
    return h.hexdigest()


def write_artifact(path: str, chain: Mapping[str, np.ndarray], arrays: Mapping[str, np.ndarray],
                   metadata: Mapping, *, format_version: int = FORMAT_VERSION) -> str:
    """Write an artifact atomically (temporary file in the same folder + ``os.replace``).

    chain: CHAIN_KEYS → arrays; arrays: extra named arrays (``selftest_*``);
    metadata: JSON-ready dict (format fields are added).  Returns the checksum.
    """
    meta = dict(metadata)
    meta["format"] = FORMAT_NAME
    meta["format_version"] = int(format_version)
    payload = {f"chain_{k}": np.asarray(chain[k], np.float64) for k in CHAIN_KEYS}
    for k, v in arrays.items():
        if k in ("metadata", "checksum") or k.startswith("chain_"):
            raise ValueError(f"reserved array name {k!r}")
        payload[k] = np.asarray(v)
    digest = checksum(payload, meta)
    payload["metadata"] = np.frombuffer(_canonical_json(meta), dtype=np.uint8)
    payload["checksum"] = np.frombuffer(digest.encode("ascii"), dtype=np.uint8)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".npz", dir=folder)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return digest


def _read_npz(path: str) -> dict:
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}  # reads every member: zip CRCs are checked
    except FileNotFoundError:
        raise ArtifactError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ArtifactError(f"{path}: expected a solver artifact (.npz), found a folder") from None
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError, KeyError, OSError) as e:
        raise ArtifactError(f"{path}: not a readable solver artifact (truncated or corrupted "
                            f"file: {type(e).__name__}: {e})") from None


def read_artifact(path: str | os.PathLike, expected_chain: Mapping | None = None) -> Artifact:
    """Load and verify an artifact: format, version, checksum, [geometry].

    expected_chain: optional chain dict (``chain_arrays_from_config``); a
    different geometry raises.  Every problem is one :class:`ArtifactError`.
    """
    path = os.fspath(path)
    raw = _read_npz(path)
    for key in ("metadata", "checksum"):
        if key not in raw:
            raise ArtifactError(f"{path}: not a solver artifact (no {key!r} entry)")
    try:
        meta = json.loads(raw.pop("metadata").tobytes().decode("utf-8"))
        stored = raw.pop("checksum").tobytes().decode("ascii")
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ArtifactError(f"{path}: corrupted metadata ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise ArtifactError(f"{path}: not a gimbal_jax solver artifact "
                            f"(format {meta.get('format') if isinstance(meta, dict) else None!r})")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise ArtifactError(f"{path}: format version {version!r} is not supported by this "
                            f"runtime (it reads version {FORMAT_VERSION}); re-export the solver "
                            f"with a matching gimbal-jax")
    actual = checksum(raw, meta)
    if actual != stored:
        raise ArtifactError(f"{path}: checksum mismatch (stored {stored[:12]}…, computed "
                            f"{actual[:12]}…): the file was modified or corrupted")
    missing = [k for k in CHAIN_KEYS if f"chain_{k}" not in raw]
    if missing:
        raise ArtifactError(f"{path}: incomplete artifact (missing chain {', '.join(missing)})")
    chain = {k: np.asarray(raw.pop(f"chain_{k}"), np.float64) for k in CHAIN_KEYS}
    _check_shapes(path, chain)
    if expected_chain is not None:
        check_geometry(chain, expected_chain, where=path)
    return Artifact(path, meta, chain, raw)


def _check_shapes(path, chain) -> None:
    n = chain["origins"].shape[0] if chain["origins"].ndim == 2 else -1
    want = {"origins": (n, 3), "axes": (n, 3), "limits": (n, 2), "cam_origin": (3,),
            "cam_los": (3,), "cam_up": (3,)}
    for k, shape in want.items():
        if n < 1 or chain[k].shape != shape or not np.all(np.isfinite(chain[k])):
            raise ArtifactError(f"{path}: invalid chain {k} (shape {chain[k].shape})")


def check_geometry(chain: Mapping, expected: Mapping, where: str = "artifact") -> None:
    """Raise :class:`ArtifactError` unless both chains agree within 1e-9 (m, rad)."""
    diffs = []
    for k in CHAIN_KEYS:
        if k not in expected:
            continue
        a = np.asarray(chain[k], np.float64)
        b = np.asarray(expected[k], np.float64)
        if a.shape != b.shape:
            diffs.append(f"{k} shape {a.shape} vs expected {b.shape}")
        elif not np.allclose(a, b, rtol=0.0, atol=GEOMETRY_ATOL):
            diffs.append(f"{k} differs by up to {np.max(np.abs(a - b)):.3g}")
    if diffs:
        raise ArtifactError(f"{where}: geometry mismatch with the expected gimbal: "
                            + "; ".join(diffs))
