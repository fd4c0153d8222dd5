"""``gimbal-jax init DIR``: copy the shipped configs and sweeps out for editing.

DIR receives ``configs/gimbal/*.yaml``, ``configs/solver/*.yaml`` and ``sweeps/*.yaml``
in the layout of the checkout, so a sweep's ``base_config: ../configs/gimbal/…`` (a path
relative to the sweep file) resolves to the copy beside it.  Nothing is written until
every destination has been checked; an existing file is kept unless ``--force``.
"""
from __future__ import annotations

import os
import shlex

from .common import UserError, atomic_write, check_out_dir, shipped_path

#: what is copied: (folder below the shipped root, file suffix)
SHIPPED = (("configs", ".yaml"), ("sweeps", ".yaml"))


def add_parser(sub) -> None:
    p = sub.add_parser("init", help="copy the shipped configs and sweeps into a folder",
                       description="Copy the shipped gimbal configs (configs/gimbal/), solver "
                                   "parameters (configs/solver/) and sweep specs (sweeps/) "
                                   "into DIR for editing.  Existing files are kept unless "
                                   "--force.")
    p.add_argument("dir", metavar="DIR", help="folder to copy into (created if missing)")
    p.add_argument("--force", action="store_true", help="overwrite files that exist")
    p.set_defaults(func=run)


def shipped_files() -> list[str]:
    """Paths relative to the shipped root (``configs/gimbal/two_axis.yaml`` …), sorted."""
    out = []
    for top, suffix in SHIPPED:
        root = shipped_path(top)
        for folder, dirs, files in os.walk(root):
            dirs.sort()
            for name in sorted(files):
                if name.endswith(suffix) and not name.startswith("."):
                    rel = os.path.relpath(os.path.join(folder, name), os.path.dirname(root))
                    out.append(rel)
    return out


def _plan(dest: str, files: list[str], force: bool) -> list[str]:
    """Check every destination before anything is written; the files that exist."""
    existing = []
    for rel in files:
        target = os.path.join(dest, rel)
        parent = os.path.dirname(rel)
        while parent:   # each folder on the way must be a folder (or absent)
            p = os.path.join(dest, parent)
            if os.path.lexists(p) and not os.path.isdir(p):
                raise UserError(f"init {dest}: {p} is a file where a folder goes; move it "
                                f"away first")
            parent = os.path.dirname(parent)
        if os.path.isdir(target):
            raise UserError(f"init {dest}: {target} is a folder where a file goes; move it "
                            f"away first")
        if os.path.lexists(target):
            existing.append(target)
    if existing and not force:
        more = f" (and {len(existing) - 1} more)" if len(existing) > 1 else ""
        raise UserError(f"init {dest}: {existing[0]} exists{more}; pass --force to "
                        f"overwrite, or choose another folder")
    return existing


def run(args) -> int:
    dest = args.dir
    check_out_dir("init", dest)
    files = shipped_files()
    if not files:
        raise UserError(f"no shipped configs found under {shipped_path('configs')}")
    existing = _plan(dest, files, args.force)
    root = os.path.dirname(shipped_path("configs"))
    for rel in files:
        target = os.path.join(dest, rel)
        try:
            os.makedirs(os.path.dirname(target), exist_ok=True)
        except OSError as e:
            raise UserError(f"init {dest}: cannot create {os.path.dirname(target)} "
                            f"({e.strerror or e})") from None
        with open(os.path.join(root, rel), "rb") as fh:
            data = fh.read()
        atomic_write(target, lambda out: out.write(data))
        print(f"wrote {target}" + (" (overwritten)" if target in existing else ""))
    where = dest if os.path.isabs(dest) else os.path.join(".", dest)
    print(f"{len(files)} files in {dest}.  Next: cd {shlex.quote(where)} && gimbal-jax sweep "
          f"sweeps/smoke.yaml --out runs/smoke   (configs: --config "
          f"configs/gimbal/two_axis.yaml)")
    return 0
