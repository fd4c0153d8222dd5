"""Sweep axes written as config keys, the per-axis report and its figures (issue 27, items
4-6): one tiny sweep (hardware.gearhead.backlash_deg x controller.predictor, analytic IK,
0.1 s, one seed: two compiled groups) run once for the module; the rest is planning,
tables and NumPy."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import CONFIGS

BASE = str(CONFIGS / "two_axis.yaml")

#: the issue's Must-show sweep, in the config's keys and units
CONFIG_KEYED = f"""\
base_config: {BASE}
solvers: [analytic]
scenarios: [S1]
trajectories: [circular]
seeds: 1
simulation: {{duration_s: 0.1}}
axes:
  - {{param: hardware.gearhead.backlash_deg, values: [0.5, 1.0]}}
  - {{param: controller.predictor, values: [hold, constant_velocity]}}
chunk_size: 2
"""
#: the same sweep in the old names (SI: rad; sim.prediction)
OLD_NAMES = CONFIG_KEYED.replace(
    "hardware.gearhead.backlash_deg, values: [0.5, 1.0]",
    f"plant.backlash_width, values: [{math.radians(0.5)!r}, {math.radians(1.0)!r}]").replace(
    "controller.predictor", "sim.prediction")


def _plan(tmp_path, text, name):
    from gimbal_jax.experiments.run import plan

    p = tmp_path / name
    p.write_text(text)
    return plan(str(p))


# ------------------------------------------------------------------ the table, planning

def test_every_plant_key_of_the_table_sets_exactly_its_fields():
    """spec.CONFIG_AXES against the config → plant builder: changing the key in the
    config changes exactly the internal fields the table names."""
    from gimbal_jax.components.plant_arrays import plant_arrays_from_config
    from gimbal_jax.config.loader import read_yaml
    from gimbal_jax.experiments.expand import _config_with
    from gimbal_jax.experiments.spec import CONFIG_AXES

    data = read_yaml(BASE)
    _config_with(data, [])   # the base config itself loads
    checked = 0
    # keys whose value is not a number to halve, and keys that act only with another set
    values = {"plant.base_motion.kind": "multirotor", "plant.structural_mode.present": True}
    context = {"plant.structural_mode.frequency_hz": [("plant.structural_mode.present", True)],
               "plant.structural_mode.damping_ratio": [("plant.structural_mode.present", True)]}
    for key, target in CONFIG_AXES.items():
        if target.kind != "plant":
            continue
        ctx = context.get(key, [])
        node = _config_with(data, ctx)
        for part in key.split("."):
            node = getattr(node, part)
        new = values.get(key, {"motor": "load", "load": "motor"}.get(node)
                         if isinstance(node, str) else (
            2 if key.endswith("quadrature") else
            int(node) // 2 if isinstance(node, int) else node * 0.5 if node else 0.3))
        base = plant_arrays_from_config(_config_with(data, ctx))
        arrays = plant_arrays_from_config(_config_with(data, ctx + [(key, new)]))
        changed = {f for f in arrays if not np.array_equal(np.asarray(arrays[f]),
                                                           np.asarray(base[f]))}
        assert changed == set(target.fields), (key, changed, target.fields)
        checked += 1
    assert checked >= 25


def test_old_names_build_the_same_cases_and_say_so_once(tmp_path, capsys):
    """plant.backlash_width (rad) × sim.prediction and hardware.gearhead.backlash_deg (deg)
    × controller.predictor plan the same groups and bit-identical cases; the old names
    print one deprecation line each on stderr, the new ones none."""
    import jax

    from gimbal_jax.experiments.expand import build_cases
    from gimbal_jax.model.plant import plant_model_from_config
    from gimbal_jax.sim.controller import controller_from_config

    built = {}
    for name, text in (("new.yaml", CONFIG_KEYED), ("old.yaml", OLD_NAMES)):
        capsys.readouterr()
        sp, base, cfg, groups = _plan(tmp_path, text, name)
        err = capsys.readouterr().err
        notes = [ln for ln in err.splitlines() if "deprecated" in ln]
        if name == "new.yaml":
            assert notes == [], err
        else:
            assert len(notes) == 2, err
            assert all(ln.startswith("gimbal-jax: note: ") for ln in notes)
            assert "'plant.backlash_width'" in notes[0]
            assert "'hardware.gearhead.backlash_deg'" in notes[0] and "deg" in notes[0]
            assert "'controller.predictor'" in notes[1]
        plant = plant_model_from_config(cfg)
        ctl = controller_from_config(cfg, plant, 1.0 / cfg.hardware.control_rate_hz)
        built[name] = [(g.sim, build_cases(g, g.rows, plant, controller=ctl)) for g in groups]
    _plan(tmp_path, OLD_NAMES, "old.yaml")            # once per process and file
    assert "deprecated" not in capsys.readouterr().err
    assert len(built["new.yaml"]) == len(built["old.yaml"]) == 2
    for (sim_a, a), (sim_b, b) in zip(built["new.yaml"], built["old.yaml"]):
        assert sim_a == sim_b
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
            assert np.array_equal(np.asarray(x), np.asarray(y))
    widths = np.asarray(built["new.yaml"][0][1].plant.backlash_width)[:, 0]
    assert np.allclose(widths, np.radians([0.5, 1.0]), rtol=1e-6)


def test_shipped_specs_with_old_names_print_no_note(capsys):
    """The shipped error budgets keep the old names (committed report folders hash their
    text): planning them prints no deprecation note."""
    from gimbal_jax.base import shipped_path
    from gimbal_jax.experiments.run import plan

    plan(shipped_path("sweeps", "error_budget.yaml"))
    assert "deprecated" not in capsys.readouterr().err


def test_a_torque_constant_key_also_sets_the_motor_friction(tmp_path):
    """A config key means what it means in the config: k_t also sets k_t·I₀."""
    from gimbal_jax.experiments.expand import plant_key

    text = CONFIG_KEYED.replace("hardware.gearhead.backlash_deg, values: [0.5, 1.0]",
                                "hardware.motor.torque_constant_Nm_per_A, values: [0.016, 0.02]")
    sp, base, cfg, groups = _plan(tmp_path, text, "kt.yaml")
    values = groups[0].plant_values
    got = {dict(k)["hardware.motor.torque_constant_Nm_per_A"]: v for k, v in values.items()}
    i0 = cfg.hardware.motor.no_load_current_A
    for kt, fields in got.items():
        assert np.allclose(fields["torque_constant"], kt)
        assert np.allclose(fields["motor_coulomb"], kt * i0)
    assert plant_key(groups[0].rows[0]) in values


# ------------------------------------------------------------- duration, undefined figures

def test_duration_warnings_and_undefined_window():
    from gimbal_jax.experiments.report import duration_warnings, undefined_metrics

    w = duration_warnings(0.1, ["S1", "S3"])
    assert len(w) == 1 and "end at 0.1 s, before the disturbance window [1, 5] s" in w[0]
    assert "window_error_deg is undefined (n/a)" in w[0]
    w = duration_warnings(2.05, ["S3"])
    assert "inside the disturbance window" in w[0] and "S3's torque step [2, 2.1] s is cut short" in w[1]
    assert duration_warnings(1.5, ["S3"])[1].endswith("not reached")
    assert duration_warnings(8.0, ["S1", "S2", "S3"]) == []
    assert duration_warnings(0.1, ["none"]) == []
    assert undefined_metrics(0.1) == undefined_metrics(1.0) == {"window_error_deg"}
    assert undefined_metrics(1.02) == set() and undefined_metrics(None) == set()


# ------------------------------------------------------------------- the sweep, end to end

@pytest.fixture(scope="module")
def keyed_sweep(tmp_path_factory):
    """The config-keyed sweep run once (two compiled groups of two lanes), reported
    without the latency measurement."""
    from gimbal_jax.experiments.report import write_report
    from gimbal_jax.experiments.run import run_sweep

    root = tmp_path_factory.mktemp("keyed")
    spec = root / "spec.yaml"
    spec.write_text(CONFIG_KEYED)
    out = root / "out"
    table = run_sweep(str(spec), str(out), progress=False)
    report = open(write_report(str(out), measure=False)).read()
    return out, table, report


def test_config_keyed_sweep_runs_in_the_configs_units(keyed_sweep):
    out, table, _ = keyed_sweep
    assert len(table) == 4
    assert sorted({r["hardware.gearhead.backlash_deg"] for r in table}) == [0.5, 1.0]
    assert [r["controller.predictor"] for r in table] == ["hold", "hold", "constant_velocity",
                                                          "constant_velocity"]
    rows = json.loads((out / "results.json").read_text())
    assert "plant.backlash_width" not in rows[0]
    for r in rows:   # one time base: the largest period RMS is at least the run's RMS
        assert r["current_peak_A"] >= r["current_rms_A"] > 0


def test_report_has_a_table_per_axis_with_units_and_a_heat_map(keyed_sweep):
    out, _, report = keyed_sweep
    assert "### `hardware.gearhead.backlash_deg` (deg) (pooled over `controller.predictor`)" \
        in report
    assert "### `controller.predictor` (pooled over `hardware.gearhead.backlash_deg`)" in report
    assert "| analytic | S1 | 0.5 deg | 2 |" in report and "| analytic | S1 | 1 deg | 2 |" in report
    assert "| analytic | S1 | constant_velocity | 2 |" in report
    assert "current peak mean (A)" in report and "LOS error mean (deg)" in report
    assert "current_peak_A = max over joints and control periods" in report
    assert "![heat map analytic](heatmap_analytic.png)" in report
    assert (out / "heatmap_analytic.png").stat().st_size > 1000
    grid = report.split("### Heat map: analytic")[1].split("![heat map")[0]
    assert "| hold |" in grid and "| constant_velocity |" in grid and "0.5 deg" in grid


def test_report_states_the_duration_and_shows_the_window_as_na(keyed_sweep):
    _, _, report = keyed_sweep
    assert "every run: 0.1 s at 1000 Hz (control), IK at 50 Hz" in report
    assert "every run: 8 s" not in report
    assert "**Warning:** the runs end at 0.1 s, before the disturbance window [1, 5] s" in report
    table = report.split("### `controller.predictor`")[1].split("###")[0]
    body = [ln for ln in table.splitlines() if ln.startswith("| analytic")]
    assert len(body) == 2
    for ln in body:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        assert cells[7] == "n/a"          # the window column: undefined, not 0


def test_tracking_figure_draws_each_runs_own_target_path(keyed_sweep):
    """The run's LOS path follows the target path of its own seed's phase (within its
    LOS error), not the phase-0 path the figure used to draw."""
    from gimbal_jax.experiments.report import target_path

    out, table, report = keyed_sweep
    with np.load(out / "traces.npz") as z:
        ids, azel = list(z["case_id"]), z["los_azel_deg"]
    duration = 0.1
    t = (np.arange(azel.shape[1]) + 1) * duration / azel.shape[1]
    own, phase = target_path("circular", 0, t)
    zero = target_path("circular", 0, t - phase)[0]     # the same path at phase 0
    for r in table:
        path = azel[ids.index(r["case"])]
        assert np.max(np.abs(path - own)) < 2.0
        assert np.max(np.abs(path - zero)) > 10.0
    assert f"seed 0: {phase:.3g} s" in report and "own target path" in report
    assert (out / "fig3_tracking_paths.png").stat().st_size > 1000


def test_simulate_help_states_the_current_definition(run_cli):
    from gimbal_jax.cli.simulate import CURRENT_HELP
    from gimbal_jax.sim.summary import CURRENT_DEFINITION

    assert CURRENT_HELP == CURRENT_DEFINITION
    rc, out, err = run_cli(["simulate", "--help"])
    assert rc == 0 and "current_peak_A" in out and "peak >= RMS" in " ".join(out.split())
