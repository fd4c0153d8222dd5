"""The study's experimental protocol (issue 29 claim 8): the virtual device plays a
disturbance scenario on its plant twin by the simulator's law, the hardware-loop report's
simulator plays the same, and the protocol's claims rows follow the report's one rule."""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error, write_numpy_artifact
from gimbal_jax.components import disturbances as D
from gimbal_jax.config import load_config
from gimbal_jax.studies import protocol20 as P20
from gimbal_jax.experiments import verdicts
from gimbal_jax.hil import protocol as pr
from gimbal_jax.hil.device import Firmware
from gimbal_jax.twin import plant as TP
from gimbal_jax.twin.closed_loop import disturbance as twin_disturbance
from gimbal_jax.twin.gimbal import KinematicPlant, PlantTwin

CONFIG = CONFIGS / "two_axis.yaml"


@pytest.fixture(scope="module")
def cfg():
    return load_config(CONFIG)


@pytest.fixture(scope="module")
def artifact(tmp_path_factory, cfg):
    """The default hybrid in the export format, written with NumPy only (tests/test_hil.py's
    way: the JAX export's ~15 s of compilation is left to gimbal-jax export's own tests)."""
    path = write_numpy_artifact(tmp_path_factory.mktemp("protocol20") / "solver.npz", cfg.gimbal)
    return str(path)


def _holding(cfg, steps, **plant):
    """A firmware enabled and holding its start pose for ``steps`` periods (heartbeats
    every 20 ms); returns (per-step load angle (steps, n), per-step torque (steps, n))."""
    fw = Firmware(PlantTwin(cfg, seed=0, **plant), boot_seed=1)
    fw.receive(pr.command(pr.ENABLE, 1))
    q, tau = [], []
    for i in range(steps):
        if i % 20 == 0:
            fw.receive(pr.command(pr.HEARTBEAT, 2 + i))
        fw.tick()
        q.append(fw.plant.state.q.copy())
        tau.append(fw.plant.torque.copy())
    return np.array(q), np.array(tau)


@pytest.fixture(scope="module")
def held(cfg):
    """2.3 s of device time held under none and under S3 (the impulse at 2.0-2.1 s)."""
    return {sc: _holding(cfg, 2300, scenario=sc) for sc in ("none", "S3")}


def test_s3_reaches_the_device_plant_only_from_the_impulse_time(held):
    (q0, t0), (q3, t3) = held["none"], held["S3"]
    k = int(round(D.S3_START_S / 1e-3))            # step 2000: the impulse's first period
    assert np.array_equal(q0[:k], q3[:k])          # bit-identical before it
    assert not np.any(t0) and not np.any(t3[:k]) and np.all(t3[k:k + 100] == 0.10)
    assert not np.any(t3[k + 100:])
    dev = np.degrees(np.abs(q3[k:] - q0[k:])).max()
    assert dev > 1e-3, dev                         # the impulse moved the payload


def test_the_device_torque_is_the_simulators_law(cfg):
    """Each step's torque on the device plant equals components/disturbances.py's (and
    the NumPy closed-loop twin's) at the plant's clock, S2 drawn with the same seed and
    control step as a sweep's run of that seed."""
    dt = 1e-3
    for sc, seed in (("S1", 0), ("S2", 5), ("S3", 0)):
        plant = PlantTwin(cfg, scenario=sc, scenario_seed=seed)
        # around the S1/S2 window's opening at 1 s, S3's impulse at 2 s
        plant.steps = 1990 if sc == "S3" else 990
        for _ in range(30):
            k = plant.steps
            plant.step(np.zeros(2), dt)
            want = D.disturbance_torque(np.int32(D.scenario_index(sc)), np.float64(k * dt), k,
                                        np.uint32(seed), 2, dt, 1.0, np)
            np.testing.assert_array_equal(plant.torque, want)
            np.testing.assert_array_equal(
                plant.torque, twin_disturbance(D.scenario_index(sc), k * dt, k, seed, 2, dt))
        assert np.any(plant.torque)           # inside the window, not trivially zero
    a, b = PlantTwin(cfg, scenario="S2", scenario_seed=1), PlantTwin(cfg, scenario="S2")
    a.steps = b.steps = 1500
    assert not np.array_equal(a.disturbance(dt), b.disturbance(dt))


def test_none_is_the_plant_step_of_before(cfg):
    """scenario none adds nothing: the twin's state after each step is bit-identical to
    twin.plant.step_info with no external torque (the step before scenarios existed: the
    two-axis config has no cable or cogging torque)."""
    plant = PlantTwin(cfg, q0=np.array([0.2, -0.1]))
    st = plant.state
    for k in range(50):
        v = np.array([0.5 * math.sin(k / 7.0), -0.3])
        plant.step(v, 1e-3)
        st, _ = TP.step_info(plant.params, st, v, np.zeros(2), 1e-3)
        for a, b in zip(plant.state, st):
            assert np.array_equal(np.asarray(a), np.asarray(b))
    assert plant.steps == 50 and not np.any(plant.torque)


def test_bad_scenarios_are_refused(cfg, run_cli):
    with pytest.raises(ValueError, match="unknown scenario"):
        PlantTwin(cfg, scenario="S9")
    with pytest.raises(ValueError, match="platform"):
        PlantTwin(cfg, scenario="base")
    with pytest.raises(ValueError, match="kinematic"):
        KinematicPlant(cfg, scenario="S3")
    for args, frag in ((["virtual-device", "--scenario", "S9"], "--scenario 'S9': unknown"),
                       (["virtual-device", "--scenario", "base"], "moving platform"),
                       (["virtual-device", "--scenario", "S3", "--plant", "kinematic"],
                        "feels no torque"),
                       (["hil", "--port", "x", "--solver", "x.npz", "--scenario", "s3"],
                        "did you mean 'S3'")):
        rc, _, err = run_cli(args)
        assert_one_line_error(rc, err, frag)


def test_native_firmware_gets_the_disturbance_from_the_plant(cfg):
    """The native core only swaps the controller: the plant twin it steps plays S3."""
    from gimbal_jax.firmware.native import FirmwareBuildError

    try:
        from gimbal_jax.firmware.virtual import NativeFirmware, load_core
        core = load_core()
    except FirmwareBuildError as e:
        pytest.skip(f"native core not buildable here: {e}")
    plant = PlantTwin(cfg, scenario="S3")
    fw = NativeFirmware(plant, dt=1e-3, library=core.path)
    plant.steps = 1999
    for _ in range(3):
        fw.tick()
    assert plant.steps == 2002 and np.all(plant.torque == 0.10)


def test_reference_plays_the_same_torque_at_the_same_trajectory_time(cfg, artifact):
    """hil/reference.py with the device's tracking start t0: the reference's plant
    plays S3 at trajectory time 2.0 - t0 (its trace equals none's before, differs after)."""
    from gimbal_jax.hil.reference import simulate_reference
    from gimbal_jax.runtime import load_solver

    solver = load_solver(artifact)
    t0 = 1.7                                   # the impulse at trajectory time 0.3 s
    runs = {}
    for sc in ("none", "S3"):
        fw = Firmware(PlantTwin(cfg, scenario=sc))
        runs[sc] = simulate_reference(solver, fw, "moving20", 0.6, phase_s=1.0,
                                      disturbance_t0_s=t0 if sc != "none" else None)
    t = np.asarray(runs["none"]["t"])
    e0, e3 = (np.asarray(runs[s]["err_deg"]) for s in ("none", "S3"))
    before = t <= D.S3_START_S - t0 + 1e-9
    assert np.array_equal(e0[before], e3[before])
    assert np.abs(e3[~before] - e0[~before]).max() > 1e-3
    assert runs["S3"]["payload_los_error_deg"]["mean"] > runs["none"]["payload_los_error_deg"][
        "mean"]


def test_the_sd_interval_is_the_claims_one():
    """The protocol's SD rows use experiments/spread.sd_interval (Bonett), the claims
    table's one SD method; ``mean`` carries the SD for the table's formatter."""
    from gimbal_jax.experiments.spread import sd_interval as bonett
    x = [1.0, 2.0, 4.0, 3.0, 5.0, 2.5]
    d, ref = P20.sd_interval(x), bonett(x)
    assert d["mean"] == ref["sd"] == float(np.std(x, ddof=1))
    assert (d["ci_low"], d["ci_high"]) == (ref["ci_low"], ref["ci_high"])
    assert d["ci_low"] < d["mean"] < d["ci_high"]
    assert math.isnan(P20.sd_interval([1.0])["ci_low"])


def _rows(values, scenario="S3", **extra):
    return [{"solver": "hybrid", "scenario": scenario, "trajectory": "moving20", "seed": k,
             "encoder_los_error_deg": v, "los_error_deg": 2 * v,
             "encoder_los_error_sd_deg": 0.04, **extra} for k, v in enumerate(values)]


def test_claim_rows_follow_the_one_rule():
    spread = np.array([-1.4, -0.9, -0.5, -0.1, 0.2, 0.5, 0.9, 1.3])
    sim = _rows(0.05 + 0.005 * spread)
    hil = _rows(0.10 + 0.04 * spread[::-1])
    rows = P20.claim_rows(sim + _rows([1.0] * 8, scenario="none"), hil)
    by = {r["id"]: r for r in rows}
    assert set(by) == {"hardware_protocol_sim", "hardware_protocol_hil", "hardware_protocol_sd",
                       "hardware_protocol_sd_within", "hardware_protocol_hil_vs_sim"}
    from gimbal_jax.experiments import stats

    hv = np.array([r["encoder_los_error_deg"] for r in hil])
    sv = np.array([r["encoder_los_error_deg"] for r in sim])
    assert by["hardware_protocol_hil"]["verdict"] == verdicts.absolute(0.10, stats.describe(hv))
    assert by["hardware_protocol_sim"]["verdict"] == verdicts.absolute(0.10, stats.describe(sv))
    assert by["hardware_protocol_sim"]["verdict"].startswith("does not hold")
    assert by["hardware_protocol_sd"]["verdict"] == verdicts.absolute(0.04, P20.sd_interval(hv))
    # the paper's +100 % (0.10° against 0.05°), read against the paired interval
    assert by["hardware_protocol_hil_vs_sim"]["verdict"] == verdicts.relative(
        100.0, stats.relative_change_resolved(sv, hv))
    assert by["hardware_protocol_hil_vs_sim"]["verdict"] == "holds"
    assert by["hardware_protocol_hil"]["verdict"] == "holds"
    assert by["hardware_protocol_sd_within"]["verdict"] == "holds"   # all exactly 0.04
    for r in rows:
        assert set(r) == {"id", "claim", "setting", "paper", "ours", "verdict", "design"}
    # one run: no interval -> not testable, never "does not hold"
    one = P20.claim_rows(sim[:1], hil[:1])
    assert all(r["verdict"].startswith(("not testable", "not tested")) for r in one
               if r["id"] != "hardware_protocol_sd_within")
    none = P20.claim_rows([], [])
    assert {r["verdict"] for r in none} <= {verdicts.not_tested("no runs"),
                                            verdicts.not_tested("no paired runs")}
    md = "\n".join(P20.section(sim, hil, sim_wall_s=12.0, hil_wall_s=34.0))
    assert "not the paper's rig" in md and "16 simulator runs" not in md
    assert "8 simulator runs (12 s wall)" in md and "8 hardware-loop runs (34 s wall" in md


@pytest.mark.slow
def test_hil_protocol_end_to_end_over_the_loopback(tmp_path, artifact):
    """One short run of the protocol over the in-process link (2 s of device tracking,
    the impulse inside it): the row, its JSON, its log, and hil-report's simulator
    playing the same S3 at the same trajectory time."""
    from gimbal_jax.hil.report import build_report

    rows = P20.run_hil_protocol(str(tmp_path), seeds=[3], duration_s=2.0,
                                solver_path=artifact)
    (r,) = rows
    assert r["stopped"] == "completed" and r["seed"] == 3 and r["scenario"] == "S3"
    assert r["tracking_samples"] >= 1990
    assert 0.0 < r["encoder_los_error_deg"] < r["los_error_deg"] < 5.0
    assert r["impulse_t_traj_s"] == pytest.approx(D.S3_START_S - r["t0_dev_s"])
    assert 0.0 < r["impulse_t_traj_s"] < 2.0
    saved = json.loads((tmp_path / "results.json").read_text())
    assert saved["rows"] == json.loads(json.dumps(rows)) and saved["scenario"] == "S3"
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]
    rep, md = build_report(str(tmp_path / r["log"]))
    assert rep["simulation"]["scenario"] == "S3"
    assert "the device played S3" in md and "none on the hardware path" not in md
    # like with like: the same planner, firmware, twin and impulse time, ideal link
    hil_mean, sim_mean = rep["los_error_deg"]["mean"], rep["simulation"]["los_error_deg"]["mean"]
    assert hil_mean == pytest.approx(r["encoder_los_error_deg"], rel=1e-6)
    assert sim_mean == pytest.approx(hil_mean, rel=0.5)
    with pytest.raises(ValueError, match="unknown scenario"):
        P20.run_hil_protocol(str(tmp_path / "bad"), seeds=1, scenario="S7",
                             solver_path=artifact)
