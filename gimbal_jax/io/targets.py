"""Reading target lists: (N, 3) metres in the base frame, from .npy, .npz or .csv."""
from __future__ import annotations

import os
import zipfile
import zlib

import numpy as np


class InputFileError(ValueError):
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
    try:
        if ext == ".npy":
            arr = np.load(path, allow_pickle=False)
        elif ext == ".npz":
            with np.load(path, allow_pickle=False) as z:
                if "targets" not in z.files:
                    raise InputFileError(f"{path}: expected an array named 'targets', "
                                         f"found {', '.join(z.files) or 'no arrays'}")
                arr = z["targets"]
        elif ext == ".csv":
            arr = _read_csv(path)
        else:
            raise InputFileError(f"{path}: unsupported extension {ext or '(none)'!r}; "
                                 f"expected .npy, .npz or .csv")
    except InputFileError:
        raise
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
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


def _read_csv(path: str) -> np.ndarray:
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
            if len(rows[-1]) != 3:
                raise InputFileError(f"{path}: line {lineno}: expected 3 columns "
                                     f"(x, y, z in metres), found {len(rows[-1])}")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 3)

