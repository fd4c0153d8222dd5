"""YAML inputs (configs, sweep and tune specs): size and depth limits (limits.py)."""
from __future__ import annotations

import pytest

from gimbal_jax import limits
from gimbal_jax.config import ConfigError, read_yaml


def test_deep_nesting_is_refused_before_parsing(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("a: " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match="nested deeper than 64 levels"):
        read_yaml(p)
    ok = tmp_path / "ok.yaml"
    ok.write_text("a: " + "[" * (limits.MAX_YAML_DEPTH - 1) + "1" + "]" * (limits.MAX_YAML_DEPTH - 1))
    assert read_yaml(ok)["a"]


def test_oversized_file_is_refused(tmp_path):
    p = tmp_path / "big.yaml"
    p.write_text("a: 1\n#" + "x" * limits.MAX_YAML_BYTES + "\n")
    with pytest.raises(ConfigError, match="larger than the maximum"):
        read_yaml(p)


def test_cli_gives_one_line(tmp_path, capsys):
    from gimbal_jax.cli.main import main
    p = tmp_path / "deep.yaml"
    p.write_text("gimbal: " + "{a: " * 1000 + "1" + "}" * 1000 + "\n")
    rc = main(["simulate", "--config", str(p), "--seeds", "2", "--duration", "0.02"])
    err = capsys.readouterr().err
    assert rc == 2 and "nested deeper" in err and err.count("\n") == 1


def test_usage_mistakes_are_one_line(capsys):
    from gimbal_jax.cli.main import main
    for argv, frag in ((["simulate", "--seeds", "abc"], "--seeds"),
                       (["tune"], "required"), (["no-such-command"], "invalid choice")):
        with pytest.raises(SystemExit) as e:
            main(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and frag in err and err.count("\n") == 1, (argv, err)
