"""Units and plausibility (issue 27, items 2 and 3): the unit slips a new user makes give
an error or a warning naming the key; sections left out are named; the run-health line.

Config loading only (no JAX compilation): the CLI cases stop before any simulation, or
replace the simulator by canned metrics.
"""
from __future__ import annotations

import glob
import re
import warnings

import numpy as np
import pytest

from conftest import CONFIGS, EXAMPLE_YAML, REPO, assert_one_line_error
from gimbal_jax.config import ConfigError, load_config
from gimbal_jax.config.plausibility import (PlausibilityWarning, RULES, check_sweep_axes,
                                            findings, known_keys)
from gimbal_jax.config.sections import check_sound_defaults, defaults_note, defaults_taken

TWO_AXIS = (CONFIGS / "two_axis.yaml").read_text()


def write(tmp_path, text, name="cfg.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def edited(**subs) -> str:
    """two_axis.yaml with ``old=new`` line fragments replaced (each must occur once)."""
    text = TWO_AXIS
    for old, new in subs.values():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    return text


def load_warnings(path) -> list[str]:
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        load_config(path)
    return [str(x.message) for x in w if issubclass(x.category, PlausibilityWarning)]


# ------------------------------------------------------------------ the slips of issue 27 (3)

def test_rotor_inertia_in_g_cm2_is_a_warning_naming_the_key(tmp_path):
    p = write(tmp_path, edited(j=("rotor_inertia_kg_m2: 3.8e-7", "rotor_inertia_kg_m2: 3.8")))
    (msg,) = load_warnings(p)
    assert "cfg.yaml: hardware.motor.rotor_inertia_kg_m2: 3.8 kg·m²" in msg
    assert "g·cm²" in msg and "3.8e-07 kg·m²" in msg


def test_torque_constant_1000x_back_emf_is_an_error_naming_the_key(tmp_path, run_cli):
    p = write(tmp_path, edited(kt=("torque_constant_Nm_per_A: 0.016", "torque_constant_Nm_per_A: 20"),
                               ke=("back_emf_V_s_per_rad: 0.016", "back_emf_V_s_per_rad: 0.020")))
    with pytest.raises(ConfigError) as e:
        load_config(p)
    assert e.value.path == "hardware.motor.torque_constant_Nm_per_A"
    assert "1000×" in str(e.value) and "mN·m/A" in str(e.value)
    rc, out, err = run_cli(["simulate", "--config", p, "--seeds", "1", "--duration", "0.02"])
    assert_one_line_error(rc, err, "cfg.yaml", "hardware.motor.torque_constant_Nm_per_A",
                          "1000×", "k_t [N·m/A] = k_e [V·s/rad]")


def test_joint_limits_in_radians_are_a_warning_naming_the_key(tmp_path):
    p = write(tmp_path, edited(a=("limits_deg: [-170, 170]", "limits_deg: [-2.967, 2.967]"),
                               e=("limits_deg: [-45, 90]", "limits_deg: [-0.785, 1.571]")))
    (msg,) = load_warnings(p)
    assert "gimbal.joints[*].limits_deg" in msg and "radians" in msg
    assert "[-170, 170]°" in msg


def test_sweep_backlash_width_of_one_radian_is_a_warning_naming_the_axis(tmp_path, run_cli):
    spec = write(tmp_path, f"""\
base_config: {CONFIGS / "two_axis.yaml"}
solvers: [analytic]
seeds: 1
simulation: {{duration_s: 0.1}}
axes:
  - {{param: plant.backlash_width, values: [0.017453, 1.0]}}
""", "spec.yaml")
    rc, out, err = run_cli(["sweep", spec, "--dry-run"])
    assert rc == 0, err
    lines = [ln for ln in err.splitlines() if ln.startswith("gimbal-jax: warning:")]
    assert len(lines) == 1, err
    assert "spec.yaml: axes[0].values[1]: plant.backlash_width = 1 rad" in lines[0]
    assert "hardware.gearhead.backlash_deg" in lines[0] and "57.3" in lines[0]
    assert "0.01745 rad" in lines[0]   # what 1° would have been


def test_cli_prints_a_warning_as_one_line_and_runs_on(tmp_path, run_cli):
    p = write(tmp_path, edited(j=("rotor_inertia_kg_m2: 3.8e-7", "rotor_inertia_kg_m2: 3.8")))
    rc, out, err = run_cli(["solve", "--config", p, "--solver", "no-such-solver"])
    lines = err.strip().splitlines()
    assert lines[0].startswith("gimbal-jax: warning: ") and "rotor_inertia_kg_m2" in lines[0]
    assert lines[1].startswith("gimbal-jax: error: unknown solver")   # the run went on


# ------------------------------------------------------------------ silencing

@pytest.mark.parametrize("entry", ["hardware.motor.rotor_inertia_kg_m2", "hardware.motor",
                                   "hardware"])
def test_checks_ignore_silences_a_key_or_its_section(tmp_path, entry):
    p = write(tmp_path, edited(j=("rotor_inertia_kg_m2: 3.8e-7", "rotor_inertia_kg_m2: 3.8"))
              + f"checks: {{ignore: [{entry}]}}\n")
    assert load_warnings(p) == []


def test_checks_ignore_by_index_or_any_index(tmp_path):
    text = edited(a=("limits_deg: [-170, 170]", "limits_deg: [-2.967, 2.967]"),
                  e=("limits_deg: [-45, 90]", "limits_deg: [-0.785, 1.571]"))
    for entry in ("gimbal.joints[*].limits_deg", "gimbal.joints[0].limits_deg", "gimbal"):
        assert load_warnings(write(tmp_path, text + f"checks: {{ignore: ['{entry}']}}\n")) == []


def test_checks_ignore_of_an_unknown_key_is_an_error_with_did_you_mean(tmp_path, run_cli):
    p = write(tmp_path, TWO_AXIS + "checks: {ignore: [hardware.motor.rotor_inertia]}\n")
    rc, out, err = run_cli(["simulate", "--config", p, "--seeds", "1"])
    assert_one_line_error(rc, err, "checks.ignore[0]", "names no checked key",
                          "did you mean 'hardware.motor.rotor_inertia_kg_m2'")


def test_errors_are_not_silenced(tmp_path):
    p = write(tmp_path, edited(kt=("torque_constant_Nm_per_A: 0.016", "torque_constant_Nm_per_A: 16"))
              + "checks: {ignore: [hardware.motor]}\n")
    with pytest.raises(ConfigError, match="torque_constant_Nm_per_A"):
        load_config(p)


def test_every_rule_key_can_be_listed_in_checks_ignore():
    keys = known_keys()
    for r in RULES:
        assert r.__doc__ and "Basis" in r.__doc__, r.__name__   # each cites its basis
        for k in r.keys:
            assert k in keys


# ------------------------------------------------------------------ the other rules

RULE_CASES = [
    # (id, {old: new}, key named, level)
    ("back-emf-in-V-per-krpm", {"ke": ("back_emf_V_s_per_rad: 0.016", "back_emf_V_s_per_rad: 1.68")},
     "hardware.motor.back_emf_V_s_per_rad", "error"),
    ("kt-ke-sqrt3", {"kt": ("torque_constant_Nm_per_A: 0.016", "torque_constant_Nm_per_A: 0.0277")},
     "hardware.motor.torque_constant_Nm_per_A", "warning"),
    ("tau-m-stated-contradicts", {"t": ("no_load_current_A: 0.018", "no_load_current_A: 0.018\n"
                                        "    mechanical_time_constant_s: 0.0006")},
     "hardware.motor.mechanical_time_constant_s", "error"),
    ("tau-m-stated-agrees", {"t": ("no_load_current_A: 0.018", "no_load_current_A: 0.018\n"
                                   "    mechanical_time_constant_s: 0.006")}, None, None),
    ("rated-current-in-mA", {"i": ("rated_current_A: 0.64", "rated_current_A: 640")},
     "hardware.motor.rated_current_A", "error"),
    ("rated-current-over-thermal", {"i": ("rated_current_A: 0.64", "rated_current_A: 1.5")},
     "hardware.motor.rated_current_A", "warning"),
    ("no-load-current-in-mA", {"i": ("no_load_current_A: 0.018", "no_load_current_A: 18")},
     "hardware.motor.no_load_current_A", "warning"),
    ("inductance-in-uH", {"l": ("inductance_H: 1.78e-4", "inductance_H: 178")},
     "hardware.motor.inductance_H", "warning"),
    ("thermal-time-constants-swapped", {"w": ("thermal_time_constant_winding_s: 9.0",
                                              "thermal_time_constant_winding_s: 900.0")},
     "hardware.motor.thermal_time_constant_winding_s", "warning"),
    ("gear-ratio-inverted", {"n": ("ratio: 14.0", "ratio: 0.0714")},
     "hardware.gearhead.ratio", "warning"),
    ("backlash-in-arcmin", {"b": ("backlash_deg: 1.0", "backlash_deg: 60")},
     "hardware.gearhead.backlash_deg", "warning"),
    ("friction-in-mNm", {"f": ("coulomb_Nm: 4.0e-3", "coulomb_Nm: 4.0")},
     "plant.friction.coulomb_Nm", "warning"),
    ("body-inertia-in-g-cm2", {"b": ("[6.0e-4, 5.0e-4, 4.0e-4, 0.0, 0.0, 0.0]",
                                     "[6000, 5000, 4000, 0.0, 0.0, 0.0]")},
     "plant.bodies[0].inertia_kg_m2", "warning"),
    ("body-mass-in-grams", {"m": ("mass_kg: 0.25 ", "mass_kg: 250 ")},
     "plant.bodies[1].mass_kg", "warning"),
    ("camera-origin-in-mm", {"c": ("camera: {origin: [0.02, 0.0, 0.01]",
                                   "camera: {origin: [20, 0.0, 10]")},
     "gimbal.camera.origin", "warning"),
    ("gravity-in-g", {"g": ("gravity_m_s2: [0.0, 0.0, -9.81]     # standard",
                            "gravity_m_s2: [0.0, 0.0, -1.0]     # standard")},
     "plant.gravity_m_s2", "warning"),
]


@pytest.mark.parametrize("subs, key, level", [c[1:] for c in RULE_CASES],
                         ids=[c[0] for c in RULE_CASES])
def test_rule(tmp_path, subs, key, level):
    p = write(tmp_path, edited(**subs))
    if level == "error":
        with pytest.raises(ConfigError) as e:
            load_config(p)
        assert e.value.path == key and e.value.file == str(p)
        return
    got = load_warnings(p)
    if key is None:
        assert got == []
    else:
        assert len(got) == 1 and f"cfg.yaml: {key}: " in got[0], got


@pytest.mark.parametrize("path", sorted(glob.glob(str(CONFIGS / "*.yaml"))))
def test_shipped_configs_pass_with_no_warning(path):
    assert load_warnings(path) == []
    assert findings(load_config(path)) == []


@pytest.mark.parametrize("path", sorted(glob.glob(str(REPO / "sweeps" / "*.yaml"))))
def test_shipped_sweeps_pass_with_no_warning(path):
    from gimbal_jax.experiments.spec import load_spec
    try:
        sp, base = load_spec(path)
    except ConfigError:
        pytest.skip("not a sweep spec (a tune spec)")
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        assert check_sweep_axes(sp.axes, sp.mode, load_config(base), path) == []


class _Axis:
    def __init__(self, param, values):
        self.param, self.values = param, values

    def points(self):
        return list(self.values)


def test_sweep_torque_constant_against_the_base_back_emf_is_an_error():
    cfg = load_config(CONFIGS / "two_axis.yaml")
    with pytest.raises(ConfigError) as e:
        check_sweep_axes([_Axis("params.de.F", [0.5]), _Axis("plant.torque_constant",
                                                             [0.016, 16.0])],
                         "grid", cfg, "spec.yaml")
    assert e.value.path == "axes[1].values[1]" and "torque_constant_Nm_per_A" in str(e.value)
    # zipped with the back-EMF constant, the pair is consistent: nothing to say
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        assert check_sweep_axes([_Axis("plant.torque_constant", [0.016, 0.03]),
                                 _Axis("plant.back_emf", [0.016, 0.03])], "zip", cfg) == []


def test_sweep_warning_silenced_by_the_base_config(tmp_path):
    base = write(tmp_path, TWO_AXIS + "checks: {ignore: [plant.backlash_width]}\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        assert check_sweep_axes([_Axis("plant.backlash_width", [1.0])], "grid",
                                load_config(base)) == []


# ------------------------------------------------------------------ sections left out

def test_gimbal_only_file_names_the_defaults_it_took(tmp_path):
    cfg = load_config(write(tmp_path, EXAMPLE_YAML))
    assert defaults_taken(cfg) == ("hardware", "plant", "controller")
    note = defaults_note(cfg, "cfg.yaml")
    assert note.startswith("cfg.yaml: not written, defaults taken: hardware (the paper's: "
                           "Faulhaber 2232U012S")
    assert "plant (the two-axis example's yoke and camera" in note and "controller (" in note
    assert "\n" not in note
    assert defaults_note(cfg, "cfg.yaml", uses=("gimbal",)) is None   # what solve reads


def test_a_left_out_motor_and_camera_are_named(tmp_path, run_cli):
    text = re.sub(r"  motor:.*?\n  gearhead:", "  gearhead:", TWO_AXIS, flags=re.S)
    text = text.replace("  camera: {origin: [0.02, 0.0, 0.01], los: [1, 0, 0], up: [0, 0, 1]}\n",
                        "")
    p = write(tmp_path, text)
    cfg = load_config(p)
    assert defaults_taken(cfg) == ("gimbal.camera", "hardware.motor")   # controller: written
    spec = write(tmp_path, f"base_config: {p}\nsolvers: [analytic]\nseeds: 1\n"
                           f"simulation: {{duration_s: 0.1}}\n", "spec.yaml")
    rc, out, err = run_cli(["sweep", spec, "--dry-run"])
    assert rc == 0, err
    (note,) = [ln for ln in err.splitlines() if ln.startswith("gimbal-jax: note:")]
    assert "cfg.yaml: not written, defaults taken: gimbal.camera (" in note
    assert "hardware.motor (Faulhaber 2232U012S data sheet)" in note


def test_full_config_takes_no_defaults():
    cfg = load_config(CONFIGS / "two_axis_stabilised.yaml")
    assert defaults_taken(cfg) == () and defaults_note(cfg) is None


def test_default_bodies_refused_for_another_gimbal(tmp_path, run_cli):
    p = write(tmp_path, EXAMPLE_YAML.replace("axis: [0, 1, 0]", "axis: [1, 0, 0]"))
    with pytest.raises(ConfigError, match="plant.bodies: missing"):
        check_sound_defaults(load_config(p), str(p))
    rc, out, err = run_cli(["simulate", "--config", p, "--seeds", "1", "--duration", "0.02"])
    assert_one_line_error(rc, err, "cfg.yaml", "plant.bodies", "write plant.bodies")
    # the example's own build (misaligned.yaml: 2° and 1 cm off) keeps the defaults
    check_sound_defaults(load_config(CONFIGS / "misaligned.yaml"))
    check_sound_defaults(load_config(write(tmp_path, EXAMPLE_YAML, "ex.yaml")))


# ------------------------------------------------------------------ the run-health line

def _metrics(n, **over):
    m = {"saturated_steps": np.zeros(n), "current_peak_A": np.full(n, 0.3),
         "current_rms_over_rated": np.full(n, 0.2), "winding_over_limit": np.zeros(n),
         "winding_rise_max_K": np.full(n, 1.5)}
    m.update({k: np.asarray(v, float) for k, v in over.items()})
    return m


def test_run_health_ok_and_flags():
    from gimbal_jax.cli.common import run_health

    ok = run_health(_metrics(4), steps_per_run=8000, duration_s=8.0, scenarios="S1",
                    rated_current_A=0.64)
    assert ok.startswith("run health (4 runs): ok | saturated 0 of 32000 control steps")
    assert "disturbance window [1, 5] s covered" in ok
    bad = run_health(_metrics(2, saturated_steps=[0, 12], current_rms_over_rated=[0.5, 1.3],
                              winding_over_limit=[0, 1], current_peak_A=[0.3, 2.0]),
                     steps_per_run=200, duration_s=0.2, scenarios=["S1", "none"],
                     rated_current_A=0.64)
    assert "CHECK: voltage saturation, RMS current over rated, winding over its limit, " \
           "disturbance window not reached" in bad
    assert "saturated 12 of 400 control steps (in 1 run)" in bad
    assert "peak current over the rated 0.64 A in 1 run (max 2 A)" in bad
    assert "NOT reached: runs end at 0.2 s" in bad
    short = run_health(_metrics(1), steps_per_run=3000, duration_s=3.0, scenarios=["S2"],
                       rated_current_A=0.64)
    assert "CHECK: disturbance window cut short" in short and "only to 3 s" in short
    calm = run_health(_metrics(1), steps_per_run=200, duration_s=0.2, scenarios=["none"],
                      rated_current_A=0.64)
    assert "ok |" in calm and "window" not in calm
    missing = run_health({"current_peak_A": np.ones(1)}, steps_per_run=1, duration_s=8.0,
                         scenarios="S1", rated_current_A=0.64)
    assert "saturated steps n/a" in missing and "thermal limit n/a" in missing


def test_simulate_prints_the_run_health_line(run_cli, monkeypatch):
    """The CLI path, with canned metrics in place of the simulator (no compilation)."""
    import gimbal_jax.sim as sim
    from gimbal_jax.sim.loop import TRACES, RunMetrics

    def fake_run_batch(spec, cases, chunk_size=None, **kw):
        n = int(np.asarray(cases.seed).shape[0])
        vals = {f: np.zeros((n, 3)) if f in TRACES else np.zeros(n) for f in RunMetrics._fields}
        vals["saturated_steps"] = np.arange(n, dtype=float)
        return RunMetrics(**vals)

    monkeypatch.setattr(sim, "run_batch", fake_run_batch)
    rc, out, err = run_cli(["simulate", "--solver", "analytic", "--scenario", "s1,NONE",
                            "--seeds", "2", "--duration", "0.2"])
    assert rc == 0, err
    last = out.strip().splitlines()[-1]
    assert last.startswith("run health (4 runs): CHECK: voltage saturation, disturbance "
                           "window not reached | saturated 6 of 800 control steps"), last
    assert "analytic · S1/circular" in out and "analytic · none/circular" in out
    rc, out, err = run_cli(["simulate", "--solver", "analytic", "--seeds", "2",
                            "--duration", "0.2", "--json"])
    assert rc == 0 and out.lstrip().startswith("{")
    assert "run health (2 runs)" in err


def test_sweep_health_over_result_rows():
    from gimbal_jax.cli.sweep import sweep_health
    from gimbal_jax.experiments.spec import load_spec

    sp, base = load_spec(REPO / "sweeps" / "smoke.yaml")
    cfg = load_config(base)
    rows = [{"scenario": "S1", "saturated_steps": 0.0, "current_peak_A": 0.2,
             "current_rms_over_rated": 0.1, "winding_over_limit": 0.0,
             "winding_rise_max_K": 0.5, "plant.rated_current": 0.1}] * 3
    line = sweep_health(rows, sp, cfg)
    assert line.startswith("run health (3 runs):")
    assert "peak current over the rated 0.1 A in 3 runs" in line   # the row's own rating


def test_sweep_axis_written_as_a_config_key_is_checked_in_its_units():
    cfg = load_config(CONFIGS / "two_axis.yaml")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        out = check_sweep_axes([_Axis("hardware.gearhead.backlash_deg", [1.0, 57.3])], "grid",
                               cfg, "spec.yaml")
    assert len(out) == 1 and "axes[0].values[1]" in out[0] and "over 10°" in out[0]
    assert len(w) == 1
