"""Config files: validation at the edge (one-line errors, exit 2) and round trips."""
from __future__ import annotations

import dataclasses
import textwrap

import pytest
import yaml

from conftest import CONFIGS, EXAMPLE_GIMBAL, EXAMPLE_YAML, assert_one_line_error
from gimbal_jax.config import (Config, ConfigError, Gimbal, Hardware, load_config, parse,
                               to_dict)

JOINT0 = "{name: azimuth, axis: [0, 0, 1], origin: [0, 0, 0], limits_deg: [-170, 170]}"
JOINT1 = "{name: elevation, axis: [0, 1, 0], origin: [0.03, 0, 0.05], limits_deg: [-45, 90]}"
CAMERA = "{origin: [0.02, 0, 0.01], los: [1, 0, 0]}"


def gimbal_yaml(joint0=JOINT0, joint1=JOINT1, camera=CAMERA, extra=""):
    return (f"gimbal:\n  joints:\n    - {joint0}\n    - {joint1}\n"
            f"  camera: {camera}\n{extra}")


def with_hardware(section: str) -> str:
    return gimbal_yaml() + "hardware:\n" + textwrap.indent(textwrap.dedent(section), "  ")


# (id, file text, fragments the one-line message must contain besides the file name)
MALFORMED = [
    ("unknown-key-did-you-mean",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], limts_deg: [-45, 90]}"),
     ["gimbal.joints[1].limts_deg", "unknown key", "did you mean 'limits_deg'"]),
    ("unknown-section",
     gimbal_yaml(extra="hardwre:\n  serial_baud: 9600\n"),
     ["hardwre", "unknown key", "did you mean 'hardware'"]),
    ("unknown-camera-key",
     gimbal_yaml(camera="{origin: [0, 0, 0], line_of_sight: [1, 0, 0]}"),
     ["gimbal.camera.line_of_sight", "unknown key"]),
    ("axis-wrong-type",
     gimbal_yaml(joint0="{name: azimuth, axis: z}"),
     ["gimbal.joints[0].axis", "expected a list", "string 'z'"]),
    ("origin-item-wrong-type",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], origin: [0.03, zero, 0.05]}"),
     ["gimbal.joints[1].origin[1]", "expected a number", "string 'zero'"]),
    ("limits-scalar",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], limits_deg: 90}"),
     ["gimbal.joints[1].limits_deg", "expected a list", "number 90"]),
    ("name-not-string",
     gimbal_yaml(joint0="{name: 7, axis: [0, 0, 1]}"),
     ["gimbal.joints[0].name", "expected a string", "number 7"]),
    ("axis-wrong-length",
     gimbal_yaml(joint0="{name: azimuth, axis: [0, 1]}"),
     ["gimbal.joints[0].axis", "expected a list of 3 items, found 2"]),
    ("limits-wrong-length",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], limits_deg: [-45, 0, 90]}"),
     ["gimbal.joints[1].limits_deg", "expected a list of 2 items, found 3"]),
    ("zero-axis",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 0, 0]}"),
     ["gimbal.joints[1].axis", "zero vector"]),
    ("non-unit-axis",
     gimbal_yaml(joint0="{name: azimuth, axis: [0, 0, 2]}"),
     ["gimbal.joints[0].axis", "expected a unit vector", "norm 2"]),
    ("non-unit-los",
     gimbal_yaml(camera="{los: [1, 1, 0]}"),
     ["gimbal.camera.los", "expected a unit vector"]),
    ("limits-reversed",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], limits_deg: [90, -45]}"),
     ["gimbal.joints[1].limits_deg", "lo < hi", "[90.0, -45.0]"]),
    ("limits-equal",
     gimbal_yaml(joint0="{name: azimuth, axis: [0, 0, 1], limits_deg: [10, 10]}"),
     ["gimbal.joints[0].limits_deg", "lo < hi"]),
    ("limits-beyond-360",
     gimbal_yaml(joint0="{name: azimuth, axis: [0, 0, 1], limits_deg: [-400, 170]}"),
     ["gimbal.joints[0].limits_deg[0]", ">= -360"]),
    ("nan-origin",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], origin: [.nan, 0, 0.05]}"),
     ["gimbal.joints[1].origin[0]", "finite", "nan"]),
    ("inf-limit",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], limits_deg: [-.inf, 90]}"),
     ["gimbal.joints[1].limits_deg[0]", "finite", "inf"]),
    ("nan-axis",
     gimbal_yaml(joint0="{name: azimuth, axis: [0, 0, .NaN]}"),
     ["gimbal.joints[0].axis[2]", "finite"]),
    ("integer-too-large-for-float",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], origin: [1" + "0" * 400
                        + ", 0, 0]}"),
     ["gimbal.joints[1].origin[0]", "finite"]),
    ("negative-resistance",
     with_hardware("motor:\n  resistance_ohm: -4.09\n"),
     ["hardware.motor.resistance_ohm", "> 0", "-4.09"]),
    ("negative-inertia",
     with_hardware("motor:\n  rotor_inertia_kg_m2: -3.8e-8\n"),
     ["hardware.motor.rotor_inertia_kg_m2", "> 0"]),
    ("zero-gear-ratio",
     with_hardware("gearhead: {ratio: 0}\n"),
     ["hardware.gearhead.ratio", "> 0"]),
    ("efficiency-above-one",
     with_hardware("gearhead: {efficiency: 1.2}\n"),
     ["hardware.gearhead.efficiency", "<= 1.0"]),
    ("bool-where-number",
     gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], origin: [true, 0, 0.05]}"),
     ["gimbal.joints[1].origin[0]", "expected a number", "boolean True"]),
    ("yaml11-yes-is-bool",
     with_hardware("control_rate_hz: yes\n"),
     ["hardware.control_rate_hz", "expected a number", "boolean True"]),
    ("encoder-quadrature-3",
     with_hardware("encoder: {quadrature: 3}\n"),
     ["hardware.encoder.quadrature", "expected 1, 2 or 4", "found 3"]),
    ("encoder-cpr-fraction",
     with_hardware("encoder: {cpr: 4096.5}\n"),
     ["hardware.encoder.cpr", "expected an integer"]),
    ("encoder-side-choice",
     with_hardware("encoder: {side: motr}\n"),
     ["hardware.encoder.side", "did you mean 'motor'"]),
    ("missing-joints",
     "gimbal:\n  camera: " + CAMERA + "\n",
     ["gimbal.joints", "missing required key"]),
    ("missing-axis",
     gimbal_yaml(joint1="{name: elevation, origin: [0.03, 0, 0.05]}"),
     ["gimbal.joints[1].axis", "missing required key"]),
    ("missing-name",
     gimbal_yaml(joint0="{axis: [0, 0, 1]}"),
     ["gimbal.joints[0].name", "missing required key"]),
    ("missing-gimbal-section",
     "hardware:\n  serial_baud: 9600\n",
     ["gimbal", "missing required key"]),
    ("empty-joint-list",
     "gimbal:\n  joints: []\n",
     ["gimbal.joints", "at least 1"]),
    ("joints-a-mapping",
     "gimbal:\n  joints: {name: azimuth, axis: [0, 0, 1]}\n",
     ["gimbal.joints", "expected a list", "mapping"]),
    ("joint-a-list",
     gimbal_yaml(joint1="[0, 1, 0]"),
     ["gimbal.joints[1]", "expected a mapping"]),
    ("camera-up-not-perpendicular",
     gimbal_yaml(camera="{los: [1, 0, 0], up: [1, 0, 0]}"),
     ["gimbal.camera.up", "perpendicular"]),
    ("duplicate-joint-names",
     gimbal_yaml(joint1="{name: azimuth, axis: [0, 1, 0]}"),
     ["gimbal.joints[1].name", "unique", "'azimuth'"]),
    ("duplicate-yaml-key",
     gimbal_yaml(joint1="{name: elevation, name: pitch, axis: [0, 1, 0]}"),
     ["duplicate key 'name'", "line 4"]),
    ("duplicate-yaml-section",
     gimbal_yaml() + "gimbal:\n  joints: []\n",
     ["duplicate key 'gimbal'", "line 6"]),
    ("invalid-yaml-syntax",
     "gimbal:\n  joints: [ {name: azimuth, axis: [0, 0, 1]}\n",
     ["invalid YAML", "line"]),
    ("invalid-yaml-tab",
     "gimbal:\n\tjoints: []\n",
     ["invalid YAML", "line 2"]),
    ("unhashable-yaml-key",
     "gimbal:\n  ? [1, 2]\n  : 3\n",
     ["invalid YAML", "line 2", "unhashable"]),
    ("python-tag",
     "gimbal: !!python/object/apply:os.system [echo hi]\n",
     ["invalid YAML", "constructor"]),
    ("empty-file", "", ["gimbal", "missing required key"]),
    ("comments-only", "# nothing here\n", ["gimbal", "missing required key"]),
    ("list-at-top-level", "- gimbal\n- hardware\n", ["expected a mapping", "list of 2 items"]),
    ("scalar-at-top-level", "gimbal\n", ["expected a mapping", "string 'gimbal'"]),
    ("non-string-top-key", gimbal_yaml(extra="3: x\n"), ["unknown key"]),
]


@pytest.mark.parametrize("text, fragments", [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
def test_malformed_config_exits_2_with_one_line(tmp_path, run_cli, text, fragments):
    path = tmp_path / "bad.yaml"
    path.write_text(text, encoding="utf-8")
    rc, out, err = run_cli(["solve", "--config", path])
    assert_one_line_error(rc, err, str(path), *fragments)
    assert out == ""


def test_at_least_twenty_distinct_malformed_configs():
    texts = {m[1] for m in MALFORMED}
    assert len(texts) == len(MALFORMED) >= 20


@pytest.mark.parametrize("case", ["missing", "directory", "under-a-file", "not-utf8"])
def test_unreadable_config_file(tmp_path, run_cli, case):
    if case == "missing":
        path, frag = tmp_path / "nope.yaml", "file not found"
    elif case == "directory":
        path, frag = tmp_path, "directory"
    elif case == "under-a-file":
        (tmp_path / "plain").write_text("x")
        path, frag = tmp_path / "plain" / "c.yaml", "cannot read"
    else:
        path, frag = tmp_path / "latin1.yaml", "not UTF-8"
        path.write_bytes(b"gimbal:\n  joints: [\xff\xfe]\n")
    rc, out, err = run_cli(["solve", "--config", path])
    assert_one_line_error(rc, err, str(path), frag)


def test_config_error_carries_path_and_file(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(gimbal_yaml(joint1="{name: elevation, axis: [0, 1, 0], "
                                       "limits_deg: [90, -45]}"))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    e = info.value
    assert e.path == "gimbal.joints[1].limits_deg"
    assert e.file == str(path)
    assert isinstance(e, ValueError)
    assert "\n" not in str(e)


@pytest.mark.parametrize("name", ["two_axis.yaml", "three_axis.yaml", "example_minimal.yaml"])
def test_shipped_configs_load(name):
    cfg = load_config(CONFIGS / name)
    assert isinstance(cfg, Config)
    assert cfg.gimbal.n_joints == (3 if name.startswith("three") else 2)
    for j in cfg.gimbal.joints:
        lo, hi = j.limits_deg
        assert lo < hi


def test_two_axis_config_is_the_example_geometry_and_table1_hardware():
    cfg = load_config(CONFIGS / "two_axis.yaml")
    example = parse(Gimbal, EXAMPLE_GIMBAL)
    assert cfg.gimbal == example
    hw = cfg.hardware
    assert hw.gearhead.ratio == 14.0
    assert hw.encoder.cpr == 4096
    assert hw.control_rate_hz == 1000.0
    assert "2232" in hw.motor.model and "E8P" in hw.encoder.model


def test_gimbal_only_file_is_a_complete_config(tmp_path):
    path = tmp_path / "only_gimbal.yaml"
    path.write_text(EXAMPLE_YAML)
    cfg = load_config(path)
    assert cfg.gimbal == parse(Gimbal, EXAMPLE_GIMBAL)
    assert cfg.hardware == Hardware()
    # every other section takes its defaults
    defaults = {f.name: f.default for f in dataclasses.fields(Config) if f.name != "gimbal"}
    for name, default in defaults.items():
        assert getattr(cfg, name) == default, name


def test_gimbal_only_file_runs_solve(tmp_path, run_cli):
    path = tmp_path / "only_gimbal.yaml"
    path.write_text(EXAMPLE_YAML)
    targets = tmp_path / "t.csv"
    targets.write_text("\n".join(f"{x}, {y}, 0.3" for x, y in
                                 [(1, 0), (2, 1), (3, -1), (4, 2), (5, 0.5), (1, 1),
                                  (0.5, -0.5), (8, 3)]) + "\n")
    rc, out, err = run_cli(["solve", "--config", path, "--targets", targets])
    assert rc == 0, err
    assert out.startswith("8 targets, solver analytic")


@pytest.mark.parametrize("name", ["two_axis.yaml", "three_axis.yaml", "example_minimal.yaml"])
def test_to_dict_round_trips_through_parse(name):
    cfg = load_config(CONFIGS / name)
    plain = to_dict(cfg)
    # plain data: survives YAML (what a user would write back to a file)
    again = parse(Config, yaml.safe_load(yaml.safe_dump(plain)))
    assert again == cfg
    assert to_dict(again) == plain


def test_config_objects_are_frozen():
    cfg = load_config(CONFIGS / "two_axis.yaml")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gimbal = None
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.gimbal.joints[0].name = "x"
    assert isinstance(cfg.gimbal.joints, tuple)
    assert isinstance(cfg.gimbal.joints[0].axis, tuple)


def test_parse_accepts_near_unit_axis_and_integers_as_floats():
    g = parse(Gimbal, {"joints": [{"name": "a", "axis": [0, 0, 1.0000001]}]})
    assert g.joints[0].axis == (0.0, 0.0, 1.0)          # normalised
    assert all(isinstance(v, float) for v in g.joints[0].axis)
    assert g.camera.los == (1.0, 0.0, 0.0)


def test_geometry_input_is_tolerant_within_stated_bounds():
    """A measured axis of norm 1.00001 is normalised (as MuJoCo and URDF parsers do); a
    camera LOS tilted by 0.002 rad with ``up`` not written gets the z axis made
    perpendicular to it; a written ``up`` within 1° of perpendicular is orthogonalised,
    beyond it refused."""
    import math
    tilt = 0.002
    los = [math.cos(tilt), 0.0, math.sin(tilt)]
    g = parse(Gimbal, {"joints": [{"name": "a", "axis": [0, 0, 1.00001]}],
                       "camera": {"los": los}})
    assert math.isclose(sum(x * x for x in g.joints[0].axis), 1.0, rel_tol=1e-15)
    up = g.camera.up
    assert abs(sum(a * b for a, b in zip(up, g.camera.los))) < 1e-15
    assert up[2] > 0.999
    g2 = parse(Gimbal, {"joints": [{"name": "a", "axis": [0, 0, 1]}],
                        "camera": {"los": [1, 0, 0], "up": [0.01, 0, 1]}})
    assert abs(g2.camera.up[0]) < 1e-15 and math.isclose(g2.camera.up[2], 1.0)
    with pytest.raises(ConfigError, match="within 1 deg"):
        parse(Gimbal, {"joints": [{"name": "a", "axis": [0, 0, 1]}],
                       "camera": {"los": [1, 0, 0], "up": [0.1, 0, 1]}})
    with pytest.raises(ConfigError, match="norm 1.02"):
        parse(Gimbal, {"joints": [{"name": "a", "axis": [0, 0, 1.02]}]})
