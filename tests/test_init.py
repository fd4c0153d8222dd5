"""``gimbal-jax init DIR``: the shipped configs and sweeps copied out for editing."""
from __future__ import annotations

import os

import pytest

from conftest import REPO, assert_one_line_error

from gimbal_jax.cli.init import shipped_files


def _listing(folder) -> list[str]:
    return sorted(os.path.relpath(os.path.join(d, n), folder)
                  for d, dirs, files in os.walk(folder) for n in dirs + files)


def test_copies_every_shipped_file_and_says_what_next(tmp_path, run_cli):
    files = shipped_files()
    assert "configs/gimbal/two_axis.yaml" in files and "sweeps/smoke.yaml" in files
    dest = tmp_path / "work"
    rc, out, err = run_cli(["init", dest])
    assert rc == 0, err
    for rel in files:
        assert (dest / rel).read_bytes() == (REPO / rel).read_bytes(), rel
        assert f"wrote {dest / rel}" in out
    assert {p for p in _listing(dest) if p.endswith(".yaml")} == set(files)
    last = out.strip().splitlines()[-1]
    assert "Next:" in last and "gimbal-jax sweep sweeps/smoke.yaml" in last


def test_existing_files_are_kept_unless_force(tmp_path, run_cli):
    dest = tmp_path / "work"
    assert run_cli(["init", dest])[0] == 0
    mine = dest / "configs" / "gimbal" / "two_axis.yaml"
    mine.write_text("# my edits\n")
    rc, out, err = run_cli(["init", dest])
    assert_one_line_error(rc, err, "exists", "--force")
    assert mine.read_text() == "# my edits\n" and out == ""
    rc, out, err = run_cli(["init", dest, "--force"])
    assert rc == 0, err
    assert mine.read_bytes() == (REPO / "configs" / "gimbal" / "two_axis.yaml").read_bytes()
    assert "(overwritten)" in out


@pytest.mark.parametrize("case", ["dir-is-a-file", "sweeps-is-a-file", "file-is-a-folder",
                                  "below-a-file"])
def test_bad_destinations_are_one_line_and_write_nothing(tmp_path, run_cli, case):
    dest = tmp_path / "work"
    fragments = ()
    if case == "dir-is-a-file":
        dest.write_text("x")
        fragments = ("is an existing file",)
    elif case == "sweeps-is-a-file":
        dest.mkdir()
        (dest / "sweeps").write_text("x")
        fragments = ("is a file where a folder goes",)
    elif case == "file-is-a-folder":
        (dest / "sweeps" / "smoke.yaml").mkdir(parents=True)
        fragments = ("is a folder where a file goes",)
    else:
        (tmp_path / "f").write_text("x")
        dest = tmp_path / "f" / "work"
    before = _listing(tmp_path)
    for extra in ([], ["--force"]):
        rc, out, err = run_cli(["init", dest, *extra])
        assert_one_line_error(rc, err, *fragments)
        assert _listing(tmp_path) == before


def test_copied_sweeps_resolve_their_base_config_beside_them(tmp_path, run_cli, monkeypatch):
    """Run from DIR, `sweep sweeps/smoke.yaml --dry-run` plans on DIR's own config copy."""
    dest = tmp_path / "work"
    assert run_cli(["init", dest])[0] == 0
    monkeypatch.chdir(dest)
    rc, out, err = run_cli(["sweep", "sweeps/smoke.yaml", "--dry-run"])
    assert rc == 0, err
    assert "chunks" in out
    (dest / "configs" / "gimbal" / "two_axis.yaml").unlink()   # now the copy is missing
    rc, out, err = run_cli(["sweep", "sweeps/smoke.yaml", "--dry-run"])
    assert_one_line_error(rc, err, "two_axis.yaml", "not found")
