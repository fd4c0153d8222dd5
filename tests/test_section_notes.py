"""Issue 27 item 3: ``hil``, ``export`` (and ``tune``, ``virtual-device``, ``hil-bench``,
``hil-conformance``) print the one-line section note ``simulate`` prints for a config
that leaves sections out — the sections each command reads, once its inputs are checked,
so a user error stays one line."""
from __future__ import annotations

from conftest import CONFIGS, EXAMPLE_YAML, assert_one_line_error

NOTE = "gimbal-jax: note: "
NO_CAMERA = EXAMPLE_YAML.replace("  camera: {origin: [0.02, 0.0, 0.01], los: [1, 0, 0]}\n", "")


def _notes(err):
    return [ln for ln in err.splitlines() if ln.startswith(NOTE)]


def test_hil_names_the_sections_it_took_from_the_defaults(artifact, tmp_path, run_cli):
    cfg = tmp_path / "gimbal_only.yaml"
    cfg.write_text(EXAMPLE_YAML)
    rc, out, err = run_cli(["hil", "--port", "socket://127.0.0.1:9", "--solver", artifact,
                            "--config", cfg, "--duration", "0.1", "--reconnect-timeout", "0"])
    assert rc == 2 and "Traceback" not in err       # no device on the port
    (note,) = _notes(err)
    assert note.startswith(f"{NOTE}{cfg}: not written, defaults taken: hardware (the paper's: ")
    assert "; controller (cascaded_pi, default gains" in note
    assert "plant (" not in note          # the host loop does not run the plant
    assert err.splitlines()[-1].startswith("gimbal-jax: error: cannot open port")


def test_a_user_error_stays_one_line(artifact, tmp_path, run_cli):
    """The note comes after the checks: a geometry mismatch is the only line."""
    cfg = tmp_path / "no_camera.yaml"
    cfg.write_text(NO_CAMERA)
    rc, _, err = run_cli(["export", "--verify", artifact, "--config", cfg])
    assert_one_line_error(rc, err, str(artifact), "geometry mismatch")
    rc, _, err = run_cli(["hil", "--port", "socket://127.0.0.1:9", "--solver", artifact,
                          "--config", cfg])
    assert_one_line_error(rc, err, str(artifact), "geometry mismatch")


def test_export_notes_the_gimbal_sections_only(artifact, tmp_path, run_cli):
    # a gimbal-only file is a complete config for an exported solver: no note
    rc, out, err = run_cli(["export", "--verify", artifact, "--config",
                            CONFIGS / "example_minimal.yaml"])
    assert rc == 0 and "OK" in out and err == ""
    # a left-out camera is what the artifact carries: named
    cfg = tmp_path / "no_camera.yaml"
    cfg.write_text(NO_CAMERA)
    out_npz = tmp_path / "no_camera.npz"
    rc, out, err = run_cli(["export", "--config", cfg, "--out", out_npz])
    assert rc == 0 and out_npz.exists(), err
    (note,) = _notes(err)
    assert note == (f"{NOTE}{cfg}: not written, defaults taken: gimbal.camera (at the last "
                    f"joint's origin, line of sight [1.0, 0.0, 0.0])")
    rc, out, err = run_cli(["export", "--verify", out_npz, "--config", cfg])
    assert rc == 0 and len(_notes(err)) == 1


def test_default_configs_take_no_defaults(artifact, run_cli):
    """two_axis.yaml writes its controller: section (issue 27 item 4), so the default
    config of every command prints no note."""
    from gimbal_jax.config import load_config
    from gimbal_jax.config.sections import defaults_taken

    for name in ("two_axis.yaml", "two_axis_stabilised.yaml"):
        assert defaults_taken(load_config(CONFIGS / name)) == (), name
    rc, _, err = run_cli(["hil", "--port", "socket://127.0.0.1:9", "--solver", artifact,
                          "--duration", "0.1", "--reconnect-timeout", "0"])
    assert rc == 2 and _notes(err) == []
