"""Reading target lists: (N, 3) metres in the base frame, from .npy, .npz or .csv."""
from __future__ import annotations

import os
import zipfile
import zlib

import numpy as np

from .. import GimbalJaxError, limits


class InputFileError(GimbalJaxError, ValueError):
    """A user-supplied data file is missing, unreadable or has the wrong shape."""


def load_targets(path: str | os.PathLike) -> np.ndarray:
    """Load targets as a float64 (N, 3) array.

    ``.npy``: the array itself; ``.npz``: key ``targets``; ``.csv``: three
    numeric columns (x, y, z in metres), an optional header line, ``#`` comments.
    Non-finite entries are kept (the solvers give them an INVALID status).
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if not os.path.exists(path):
        raise InputFileError(f"{path}: file not found")
    if os.path.isdir(path):
        raise InputFileError(f"{path}: cannot read (a folder, not a file; expected a .npy, "
                             f".npz or .csv file)")
    try:
        if ext == ".npy":
            with open(path, "rb") as fh:
                check_npy_header(fh, os.fstat(fh.fileno()).st_size, path)
            arr = np.load(path, allow_pickle=False)
        elif ext == ".npz":
            with zipfile.ZipFile(path) as zf:
                names = [n[:-4] if n.endswith(".npy") else n for n in zf.namelist()]
                if "targets" not in names:
                    raise InputFileError(f"{path}: expected an array named 'targets', "
                                         f"found {', '.join(names) or 'no arrays'}")
                member = zf.namelist()[names.index("targets")]
                info = zf.getinfo(member)
                with zf.open(info) as fh:
                    check_npy_header(fh, info.file_size, f"{path}: member {member}")
            with np.load(path, allow_pickle=False) as z:
                arr = z["targets"]
        elif ext == ".csv":
            arr = _read_csv(path)
        else:
            raise InputFileError(f"{path}: unsupported extension {ext or '(none)'!r}; "
                                 f"expected .npy, .npz or .csv")
    except InputFileError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error,
            NotImplementedError, RuntimeError, KeyError, MemoryError) as e:
        raise InputFileError(f"{path}: cannot read ({e})") from None
    if not np.issubdtype(arr.dtype, np.number) or np.iscomplexobj(arr):
        raise InputFileError(f"{path}: expected real numbers, found dtype {arr.dtype}")
    arr = np.asarray(arr, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == 3:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputFileError(f"{path}: expected an (N, 3) array of target points in "
                             f"metres, found shape {arr.shape}")
    if arr.shape[0] == 0:
        raise InputFileError(f"{path}: expected at least one target, found none")
    return arr


def check_npy_header(fh, size: int, where: str, max_rows: int | None = None,
                     max_bytes: int | None = None):
    """Read a ``.npy`` header from ``fh`` (at the start of the array) and check the sizes
    it claims before anything is allocated: rows ≤ ``max_rows``, rows × cols × item
    size ≤ ``max_bytes`` and ≤ the ``size`` bytes the file (or zip member) holds.
    Returns (shape, dtype)."""
    max_rows = limits.MAX_TARGET_ROWS if max_rows is None else max_rows
    max_bytes = limits.MAX_ARRAY_BYTES if max_bytes is None else max_bytes
    fmt = np.lib.format
    try:
        version = fmt.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = fmt.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, _, dtype = fmt.read_array_header_2_0(fh)
        elif version == (3, 0) and hasattr(fmt, "_read_array_header"):
            shape, _, dtype = fmt._read_array_header(fh, version)
        else:
            raise InputFileError(f"{where}: unsupported .npy format version {version}")
    except InputFileError:
        raise
    except (ValueError, OSError, EOFError, TypeError, SyntaxError, zipfile.BadZipFile,
            zlib.error) as e:
        raise InputFileError(f"{where}: cannot read (not a valid .npy array: "
                             f"{' '.join(str(e).split())})") from None
    if dtype.hasobject:
        raise InputFileError(f"{where}: cannot read (dtype {dtype}: Python objects are never "
                             f"loaded; expected real numbers)")
    count = 1
    for n in shape:
        count *= int(n)
    rows = int(shape[0]) if len(shape) else 1
    nbytes = count * dtype.itemsize
    if rows > max_rows:
        raise InputFileError(f"{where}: header claims {rows} rows (shape {tuple(shape)}); "
                             f"the maximum is {max_rows}")
    if nbytes > max_bytes:
        raise InputFileError(f"{where}: header claims {nbytes} bytes of data (shape "
                             f"{tuple(shape)}, {dtype}); the maximum is {max_bytes}")
    held = size - fh.tell()
    if nbytes > held:
        raise InputFileError(f"{where}: truncated: header claims {nbytes} bytes of data "
                             f"(shape {tuple(shape)}, {dtype}), the file holds {max(held, 0)}")
    return tuple(shape), dtype


def _read_csv(path: str) -> np.ndarray:
    size = os.path.getsize(path)
    if size > limits.MAX_ARRAY_BYTES:
        raise InputFileError(f"{path}: {size} bytes; the maximum for a .csv of targets is "
                             f"{limits.MAX_ARRAY_BYTES}")
    rows = []
    first = True  # only the first content line may be a header
    with open(path, encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            cells = [c.strip() for c in text.replace(";", ",").split(",")]
            is_first, first = first, False
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                if is_first:
                    continue  # header line
                raise InputFileError(f"{path}: line {lineno}: expected 3 numbers, "
                                     f"found {text!r}") from None
            if len(rows) > limits.MAX_TARGET_ROWS:
                raise InputFileError(f"{path}: line {lineno}: more than {limits.MAX_TARGET_ROWS} "
                                     f"rows; the maximum is {limits.MAX_TARGET_ROWS}")
            if len(rows[-1]) != 3:
                raise InputFileError(f"{path}: line {lineno}: expected 3 columns "
                                     f"(x, y, z in metres), found {len(rows[-1])}")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)

