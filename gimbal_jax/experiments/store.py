"""The sweep result store: chunk files written atomically, a manifest, a final table.

Layout of an output folder::

    manifest.json          spec, fingerprint, package/JAX versions, devices, groups
    chunks/gGGG-cCCCCC.npz one finished chunk: case ids + every per-run metric + traces
    results.csv            one row per case: parameters and scalar metrics (spreadsheets)
    results.json           the same rows as JSON (strict: NaN → null)
    traces.npz             per case (rows in case-id order): ``trace_deg`` (C, T) LOS error and
                           ``los_azel_deg`` (C, T, 2) LOS azimuth/elevation, deg, sampled
                           every ``trace_every`` control steps (10 ms by default)

A chunk file appears only complete (written to a temporary name, fsynced,
then ``os.replace``d), so a sweep killed at any moment leaves finished chunks
intact and no partial one; rerunning the same command skips them.  A resume
must be the same sweep (fingerprint: spec, base config, precision) run by the
same gimbal_jax and JAX versions (:func:`open_store`).
"""
from __future__ import annotations

import csv
import json
import os
import time

import numpy as np

from ..base import VERSION_KEYS, GimbalJaxError, versions_text

MANIFEST = "manifest.json"


class StoreError(GimbalJaxError, ValueError):
    """The output folder cannot hold this sweep (e.g. it holds a different one)."""


class ForeignStore(StoreError):
    """The folder holds results this run must not resume: another sweep (spec, base config
    or precision), or results computed by another gimbal_jax or JAX version."""



def _atomic_write_bytes(path: str, data: bytes) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def atomic_write_json(path: str, obj) -> None:
    from ..base import json_safe

    _atomic_write_bytes(path, json.dumps(json_safe(obj), indent=2, allow_nan=False).encode())


def open_store(out_dir: str, manifest: dict) -> dict:
    """Create ``out_dir`` (or reopen it for a resume: the fingerprint and the gimbal_jax
    and JAX versions must match, else :class:`ForeignStore`: a resume must not mix results
    of two versions).  Returns the folder's manifest (the old one on a resume)."""
    os.makedirs(os.path.join(out_dir, "chunks"), exist_ok=True)
    path = os.path.join(out_dir, MANIFEST)
    if os.path.exists(path):
        try:
            with open(path) as fh:
                old = json.load(fh)
        except (OSError, ValueError) as e:
            raise StoreError(f"{path}: unreadable manifest ({e}); use a new --out folder") from None
        if not isinstance(old, dict) or old.get("fingerprint") != manifest["fingerprint"]:
            raise ForeignStore(f"{out_dir} holds a different sweep (spec, base config or "
                               f"precision changed); use a new --out folder or delete it")
        was = {k: old.get(k) for k in VERSION_KEYS}
        now = {k: manifest.get(k) for k in VERSION_KEYS}
        if was != now:
            raise ForeignStore(f"{out_dir} holds results of {versions_text(was)}, this is "
                               f"{versions_text(now)}: a resume would mix the two; use a new "
                               f"--out folder or delete it")
        return old
    atomic_write_json(path, manifest)
    return manifest


def chunk_path(out_dir: str, group: int, chunk: int) -> str:
    return os.path.join(out_dir, "chunks", f"g{group:03d}-c{chunk:05d}.npz")


def write_chunk(out_dir: str, group: int, chunk: int, case_ids, metrics) -> None:
    import io

    buf = io.BytesIO()
    arrays = {k: np.asarray(v) for k, v in metrics._asdict().items()}
    np.savez(buf, case_id=np.asarray(case_ids, np.int64), **arrays)
    _atomic_write_bytes(chunk_path(out_dir, group, chunk), buf.getvalue())


def read_chunk(path: str) -> dict:
    """A chunk's arrays; a truncated or corrupt file raises :class:`StoreError` naming it."""
    import zipfile
    try:
        with np.load(path, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as e:
        raise StoreError(f"{path}: corrupt or truncated chunk ({type(e).__name__}: {e}); rerun "
                         f"the sweep command on this folder to recompute it") from None


def chunk_problem(path: str, case_ids, metric_names) -> str | None:
    """Why the chunk at ``path`` cannot be used for the cases ``case_ids`` (None if it can):
    unreadable, other cases (a resume with another --chunk), or metrics missing."""
    try:
        ch = read_chunk(path)
    except StoreError as e:
        return str(e).split(";")[0]
    if "case_id" not in ch or [int(c) for c in ch["case_id"]] != [int(c) for c in case_ids]:
        return f"{path}: holds other cases than this chunk"
    n = len(case_ids)
    bad = [m for m in metric_names if m not in ch or len(ch[m]) != n]
    return f"{path}: lacks {bad[0]}" if bad else None


def remove_stale_temps(out_dir: str) -> int:
    """Delete temporary files a killed writer left (``*.tmp-PID``); returns how many."""
    import glob
    n = 0
    for p in glob.glob(os.path.join(out_dir, "**", "*.tmp-*"), recursive=True):
        try:
            os.remove(p)
            n += 1
        except OSError:
            pass
    return n


def assemble(out_dir: str, rows: list[dict], metric_names: list[str]) -> list[dict]:
    """Merge every chunk into results.csv / results.json / traces.npz; returns the table."""
    import glob

    got = {}
    traces = {}
    for path in sorted(glob.glob(os.path.join(out_dir, "chunks", "g*-c*.npz"))):
        ch = read_chunk(path)
        for j, cid in enumerate(ch["case_id"]):
            got[int(cid)] = {m: ch[m][j].item() for m in metric_names}
            traces[int(cid)] = (ch["trace_deg"][j], ch["los_azel_deg"][j])
    missing = [r["case"] for r in rows if r["case"] not in got]
    if missing:
        raise StoreError(f"{len(missing)} cases have no results yet (first: {missing[0]})")
    table = [{**r, **got[r["case"]]} for r in rows]
    cols = list(dict.fromkeys(k for r in table for k in r))
    tmp = os.path.join(out_dir, f"results.csv.tmp-{os.getpid()}")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in table:
            w.writerow({k: ("" if isinstance(v, float) and not np.isfinite(v) else v)
                        for k, v in r.items()})
    os.replace(tmp, os.path.join(out_dir, "results.csv"))
    atomic_write_json(os.path.join(out_dir, "results.json"), table)
    import io
    buf = io.BytesIO()
    ids = np.array(sorted(traces), np.int64)
    np.savez_compressed(buf, case_id=ids, trace_deg=np.stack([traces[i][0] for i in ids]),
                        los_azel_deg=np.stack([traces[i][1] for i in ids]))
    _atomic_write_bytes(os.path.join(out_dir, "traces.npz"), buf.getvalue())
    return table


def load_results(out_dir: str) -> list[dict]:
    path = os.path.join(out_dir, "results.json")
    if not os.path.exists(path):
        raise StoreError(f"{out_dir}: no results.json (run `gimbal-jax sweep SPEC --out "
                         f"{out_dir}` to finish the sweep first)")
    try:
        with open(path) as fh:
            rows = json.load(fh)
    except (OSError, ValueError) as e:
        raise StoreError(f"{path}: unreadable ({type(e).__name__}); rerun the sweep command on "
                         f"this folder to rebuild it from its chunks") from None
    if not isinstance(rows, list) or not all(isinstance(r, dict) for r in rows):
        raise StoreError(f"{path}: expected a list of result rows; rerun the sweep command on "
                         f"this folder to rebuild it")
    return rows


def now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
