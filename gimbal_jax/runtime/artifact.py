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

Loading trusts nothing in the file: the zip structure, every member's ``.npy``
header (version, dtype, shape) and its size are checked against the maxima of
``gimbal_jax/limits.py`` (``MAX_ARTIFACT_*``) before any data is read, and any
corruption (a flipped byte anywhere, truncation, a foreign member) is one
:class:`ArtifactError` naming the file.  The solver parameters are checked
against their bounds by :class:`gimbal_jax.runtime.solver.RuntimeSolver`.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import stat
import struct
import tempfile
import zipfile
from typing import Mapping, NamedTuple

import numpy as np

from .. import GimbalJaxError, limits

__all__ = ["Artifact", "ArtifactError", "CHAIN_KEYS", "FORMAT_NAME", "FORMAT_VERSION",
           "canonical_bytes", "check_geometry", "checksum", "read_artifact", "write_artifact"]

FORMAT_NAME = "gimbal_jax.solver"
FORMAT_VERSION = 1
CHAIN_KEYS = ("origins", "axes", "limits", "cam_origin", "cam_los", "cam_up")
GEOMETRY_ATOL = 1e-9


class ArtifactError(GimbalJaxError, ValueError):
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


_NAME = re.compile(r"[a-z][a-z0-9_]{0,63}")
#: dtypes an artifact may hold (what write_artifact stores): no objects, strings or records
_KINDS = "fiub"


def _fail(path: str, what: str) -> ArtifactError:
    return ArtifactError(f"{path}: {' '.join(str(what).split())[:300]}")


_LOCAL = struct.Struct("<4sHHHHHIIIHH")


def _check_local_header(fh, info: zipfile.ZipInfo, path: str) -> None:
    """The member's local header must repeat its central-directory entry (zipfile reads
    sizes, CRC and flags from the directory only, so a flipped byte there would pass)."""
    fh.seek(info.header_offset)
    raw = fh.read(_LOCAL.size)
    if len(raw) != _LOCAL.size:
        raise _fail(path, f"member {info.filename}: truncated local header")
    sig, version, flags, method, t, d, crc, csize, usize, nlen, xlen = _LOCAL.unpack(raw)
    extra = fh.read(nlen + xlen)[nlen:]
    big = [v for v in (usize, csize) if v == 0xFFFFFFFF]   # zip64: sizes in the extra field
    while big and len(extra) >= 4:
        tag, size = struct.unpack("<HH", extra[:4])
        if tag == 1:
            fields = struct.unpack(f"<{min(size // 8, 3)}Q", extra[4:4 + 8 * min(size // 8, 3)])
            if usize == 0xFFFFFFFF:
                usize, fields = (fields[0], fields[1:]) if fields else (None, fields)
            if csize == 0xFFFFFFFF:
                csize = fields[0] if fields else None
            break
        extra = extra[4 + size:]
    y, mo, day, h, mi, sec = info.date_time
    want = (b"PK\x03\x04", info.extract_version, info.flag_bits, info.compress_type,
            (h << 11) | (mi << 5) | (sec // 2), ((y - 1980) << 9) | (mo << 5) | day)
    got = (sig, version, flags, method, t, d)
    sizes_ok = csize == info.compress_size and usize == info.file_size
    if got != want or crc != info.CRC or not sizes_ok:
        raise _fail(path, f"member {info.filename}: local header disagrees with the zip "
                          f"directory (corrupted file)")


def _check_end_record(fh, n_members: int, path: str) -> tuple[int, int]:
    """The end-of-directory record closes the file (no comment, as np.savez writes it) and
    counts the members the directory holds."""
    fh.seek(0, os.SEEK_END)
    size = fh.tell()
    fh.seek(max(size - 22, 0))
    end = fh.read(22)
    if len(end) != 22 or end[:4] != b"PK\x05\x06":
        raise _fail(path, "no end-of-directory record at the end of the file (a zip comment "
                          "or trailing bytes: corrupted file)")
    disk, cd_disk, here, total, cd_size, cd_start, comment = struct.unpack("<HHHHIIH",
                                                                           end[4:22])
    if comment or disk or cd_disk or any(c not in (n_members, 0xFFFF) for c in (here, total)):
        raise _fail(path, f"end-of-directory record counts {here}/{total} members (comment "
                          f"{comment} bytes), the directory holds {n_members} (corrupted file)")
    return cd_start, cd_size


def _check_directory(fh, infos, cd_start: int, cd_size: int, path: str) -> None:
    """Each directory entry's name/extra/comment lengths must match what zipfile took
    from it, entry after entry, to the directory's end (zipfile clips a length that
    runs past the directory instead of refusing it)."""
    if cd_start == 0xFFFFFFFF:
        return
    fh.seek(cd_start)
    pos = 0
    for info in infos:
        head = fh.read(46)
        if len(head) != 46 or head[:4] != b"PK\x01\x02":
            raise _fail(path, "zip directory entry damaged (corrupted file)")
        nlen, xlen, clen = struct.unpack("<HHH", head[28:34])
        name = info.orig_filename.encode("utf-8" if info.flag_bits & 0x800 else "cp437")
        if (nlen, xlen, clen) != (len(name), len(info.extra), len(info.comment)):
            raise _fail(path, f"zip directory entry of {info.filename} damaged (corrupted "
                              f"file)")
        fh.seek(nlen + xlen + clen, os.SEEK_CUR)
        pos += 46 + nlen + xlen + clen
    if pos != cd_size:
        raise _fail(path, f"zip directory holds {cd_size} bytes, its entries {pos} "
                          f"(corrupted file)")


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, path: str) -> np.ndarray:
    """One ``.npy`` member, its header checked (version, dtype, shape, size against
    ``limits.MAX_ARTIFACT_MEMBER_BYTES`` and the member's stored size) before the data
    is read; the zip CRC is checked by reading to the end."""
    name = info.filename
    with zf.open(info) as fh:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise _fail(path, f"member {name}: .npy format version {version} not supported")
        if dtype.kind not in _KINDS or dtype.fields is not None or dtype.subdtype is not None \
                or dtype.itemsize > 8:
            raise _fail(path, f"member {name}: dtype {dtype.str} is not a plain number type")
        if len(shape) > 4 or not all(isinstance(d, int) and d >= 0 for d in shape):
            raise _fail(path, f"member {name}: invalid shape {shape!r}")
        count = math.prod(shape)
        nbytes = count * dtype.itemsize
        if nbytes > limits.MAX_ARTIFACT_MEMBER_BYTES:
            raise _fail(path, f"member {name}: header claims shape {shape!r} "
                              f"({nbytes} bytes), more than the maximum "
                              f"{limits.MAX_ARTIFACT_MEMBER_BYTES} bytes of one array")
        if info.file_size != fh.tell() + nbytes:
            raise _fail(path, f"member {name}: header claims {nbytes} data bytes, the member "
                              f"holds {info.file_size - fh.tell()}")
        data = fh.read(nbytes)
        if len(data) != nbytes or fh.read(1):   # reading to the end checks the CRC
            raise _fail(path, f"member {name}: size differs from its header")
    a = np.frombuffer(data, dtype=dtype, count=count)
    return a.reshape(shape, order="F" if fortran else "C").copy()


def _read_npz(path: str) -> dict:
    """Every member of the artifact as an array.  Any corruption of the zip structure or
    of a member (flipped bytes, truncation, foreign or oversized members) is one
    :class:`ArtifactError`; sizes are checked against ``gimbal_jax/limits.py`` before
    anything is read."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ArtifactError(f"{path}: file not found") from None
    except OSError as e:
        raise _fail(path, f"cannot read it ({e.strerror or e})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ArtifactError(f"{path}: expected a solver artifact (.npz), found a folder")
    if not stat.S_ISREG(st.st_mode):
        raise ArtifactError(f"{path}: expected a solver artifact (.npz), not a regular file")
    if st.st_size > limits.MAX_ARTIFACT_BYTES:
        raise _fail(path, f"{st.st_size} bytes, more than the maximum "
                          f"{limits.MAX_ARTIFACT_BYTES} bytes of a solver artifact")
    out: dict = {}
    try:
        with open(path, "rb") as raw, zipfile.ZipFile(raw) as zf:
            infos = zf.infolist()
            _check_directory(raw, infos, *_check_end_record(raw, len(infos), path), path)
            if len(infos) > limits.MAX_ARTIFACT_MEMBERS:
                raise _fail(path, f"{len(infos)} members, more than the maximum "
                                  f"{limits.MAX_ARTIFACT_MEMBERS} of a solver artifact")
            for info in infos:
                name = info.filename
                key = name[:-4] if name.endswith(".npy") else None
                if key is None or not _NAME.fullmatch(key):
                    raise _fail(path, f"member {name!r} is not an array of a solver "
                                      f"artifact (expected NAME.npy)")
                if key in out:
                    raise _fail(path, f"member {name} appears twice")
                if info.volume or info.reserved or info.internal_attr > 1:
                    raise _fail(path, f"member {name}: invalid zip directory entry "
                                      f"(corrupted file)")
                if info.flag_bits & 0x1:
                    raise _fail(path, f"member {name} is marked encrypted (corrupted file)")
                if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                    raise _fail(path, f"member {name}: unknown compression method "
                                      f"{info.compress_type} (corrupted file)")
                if info.file_size > limits.MAX_ARTIFACT_MEMBER_BYTES + 4096:
                    raise _fail(path, f"member {name}: {info.file_size} bytes, more than "
                                      f"the maximum {limits.MAX_ARTIFACT_MEMBER_BYTES} "
                                      f"bytes of one array")
                _check_local_header(raw, info, path)
                try:
                    out[key] = _read_member(zf, info, path)
                except ArtifactError:
                    raise
                except Exception as e:  # noqa: BLE001 — see below
                    raise _fail(path, f"member {name}: not a readable .npy array (truncated "
                                      f"or corrupted file: {type(e).__name__}: {e})") from None
    except ArtifactError:
        raise
    except Exception as e:  # noqa: BLE001 — whatever zipfile/zlib/numpy raise on bad bytes
        raise _fail(path, f"not a readable solver artifact (truncated or corrupted file: "
                          f"{type(e).__name__}: {e})") from None
    return out


def _reject_constant(name):
    raise ValueError(f"non-finite number {name} in the metadata")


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
    m, c = raw.pop("metadata"), raw.pop("checksum")
    if m.dtype != np.uint8 or m.ndim != 1 or m.size > limits.MAX_ARTIFACT_METADATA_BYTES:
        raise _fail(path, f"corrupted metadata (expected at most "
                          f"{limits.MAX_ARTIFACT_METADATA_BYTES} bytes of JSON, found "
                          f"{m.dtype.str} {m.shape})")
    if c.dtype != np.uint8 or c.shape != (64,):
        raise _fail(path, f"corrupted checksum entry ({c.dtype.str} {c.shape})")
    try:
        meta = json.loads(m.tobytes().decode("utf-8"), parse_constant=_reject_constant)
        stored = c.tobytes().decode("ascii")
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise _fail(path, f"corrupted metadata ({type(e).__name__}: {e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise ArtifactError(f"{path}: not a gimbal_jax solver artifact "
                            f"(format {meta.get('format') if isinstance(meta, dict) else None!r})")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        raise ArtifactError(f"{path}: format version {version!r} is not supported by this "
                            f"runtime (it reads version {FORMAT_VERSION}); re-export the solver "
                            f"with a matching gimbal-jax")
    try:
        actual = checksum(raw, meta)
    except (TypeError, ValueError, RecursionError) as e:
        raise _fail(path, f"corrupted metadata ({type(e).__name__}: {e})") from None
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
    if n > limits.MAX_ARTIFACT_JOINTS:
        raise ArtifactError(f"{path}: invalid chain: {n} joints, more than the maximum "
                            f"{limits.MAX_ARTIFACT_JOINTS}")
    for k, shape in want.items():
        if n < 1 or chain[k].shape != shape or not np.all(np.isfinite(chain[k])):
            raise ArtifactError(f"{path}: invalid chain {k} (shape {chain[k].shape})")
    lim = chain["limits"]
    if not np.all(lim[:, 0] <= lim[:, 1]):
        raise ArtifactError(f"{path}: invalid chain limits (expected lo ≤ hi)")
    for k in ("axes", "cam_los", "cam_up"):
        if not np.all(np.linalg.norm(chain[k].reshape(-1, 3), axis=1) > 0.5):
            raise ArtifactError(f"{path}: invalid chain {k} (expected unit vectors)")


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
