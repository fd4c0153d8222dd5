"""The closed-loop tracking bandwidth (analysis/bandwidth.py, issue 28 item 6): the −3 dB
rule (B2) against the closed forms of first- and second-order systems; the lock-in
reading (B1) against a discrete first-order loop simulated here with the simulator's
sums (the e^{−jωΔt} of the one-step offset included); the linear prediction (B3) is
``gimbal-jax linearise``'s printed bandwidth; a short nonlinear sweep of the stabilised
design agrees with the linear model at low frequency; the reference probe's spec is
checked; the report section says what it shows."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from conftest import CONFIGS

from gimbal_jax.analysis import bandwidth as bw

PAPER = CONFIGS / "two_axis.yaml"
STAB = CONFIGS / "two_axis_stabilised.yaml"


def test_first_and_second_order_closed_forms():
    f = np.geomspace(0.1, 1000.0, 600)
    s = 2j * math.pi * f
    fc = 12.0                                                   # 1/(1 + s/ωc): −3 dB at fc
    r = bw.bandwidth_from_response(f, 1.0 / (1.0 + s / (2 * math.pi * fc)))
    assert math.isclose(r["bandwidth_hz"], fc, rel_tol=2e-3)
    assert r["peak_gain_db"] < 1e-3
    for zeta in (0.3, 0.7, 1.0):                                # ωn²/(s² + 2ζωn s + ωn²)
        fn = 40.0
        wn = 2 * math.pi * fn
        T = 3.0 * wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)   # DC gain 3: relative
        exact = fn * math.sqrt(1 - 2 * zeta ** 2 + math.sqrt(4 * zeta ** 4 - 4 * zeta ** 2 + 2))
        r = bw.bandwidth_from_response(f, T)
        assert math.isclose(r["bandwidth_hz"], exact, rel_tol=2e-3), zeta
        assert math.isclose(r["dc_gain"], 3.0, rel_tol=1e-4)
        peak = -10 * math.log10(4 * zeta ** 2 * (1 - zeta ** 2)) if zeta < 1 / math.sqrt(2) else 0
        assert math.isclose(r["peak_gain_db"], peak, abs_tol=0.05), zeta
    # never 3 dB down on the grid: NaN; a given DC gain is the reference
    assert math.isnan(bw.bandwidth_from_response(f[:10], 1.0 / (1.0 + s[:10] / 1e4))[
        "bandwidth_hz"])
    r = bw.bandwidth_from_response(f, 0.5 / (1.0 + s / (2 * math.pi * fc)), dc_gain=1.0)
    assert math.isnan(r["bandwidth_hz"])   # −6 dB from the grid's start: below the grid


def _first_order_sums(a, amp, freq, dt, duration, settle, offset, noise):
    """The simulator's lock-in sums (sim/loop.py, probe_signal reference) of the loop
    q_{k+1} = a q_k + (1 − a)(r_k + n_k), r_k = offset + d_k: Σ d cos, Σ d sin against
    the phasor at t_k, Σ q cos, Σ q sin of q_{k+1} (the angle after the step)."""
    n = round(duration / dt)
    t = np.arange(n) * dt
    d = amp * np.sin(2 * math.pi * freq * t)
    q = np.empty(n + 1)
    q[0] = offset
    for k in range(n):
        q[k + 1] = a * q[k] + (1 - a) * (offset + d[k] + noise[k])
    on = t >= settle
    c, s_ = np.cos(2 * math.pi * freq * t), np.sin(2 * math.pi * freq * t)
    return np.array([np.sum(on * d * c), np.sum(on * d * s_), np.sum(on * q[1:] * c),
                     np.sum(on * q[1:] * s_)])


def test_lockin_reads_a_discrete_first_order_loop():
    dt, a = 1e-3, 0.9
    freqs = [1.0, 5.0, 20.0, 50.0, 100.0, 200.0]
    rng = np.random.default_rng(3)
    noise = 0.05 * rng.standard_normal(2000)      # the same draws with and without the sine
    probe = np.array([_first_order_sums(a, 1e-3, f, dt, 2.0, 1.0, 0.3, noise) for f in freqs])
    rest = np.array([_first_order_sums(a, 0.0, f, dt, 2.0, 1.0, 0.3, noise) for f in freqs])
    T = bw.response_from_sums(probe, rest, freqs, dt)
    z = np.exp(2j * math.pi * np.asarray(freqs) * dt)
    exact = (1 - a) / (z - a)                      # q_k against r_k
    np.testing.assert_allclose(T, exact, rtol=1e-6, atol=1e-9)
    # a seed axis (F, seeds, 4), as measure_tracking reads it: the same T per seed
    both = bw.response_from_sums(np.stack([probe, probe], 1), np.stack([rest, rest], 1),
                                 np.asarray(freqs)[:, None], dt)
    np.testing.assert_allclose(both, np.stack([exact, exact], 1), rtol=1e-6, atol=1e-9)
    # without the e^{−jωΔt}, the phase would lead by ωΔt (72° at 200 Hz): checked above
    # B2 on a fine grid of the exact response against the discrete closed form
    th = math.acos((1 + a * a - 2 * (1 - a) ** 2) / (2 * a))
    f = np.geomspace(1.0, 400.0, 800)
    zf = np.exp(2j * math.pi * f * dt)
    r = bw.bandwidth_from_response(f, (1 - a) / (zf - a), dc_gain=1.0)
    assert math.isclose(r["bandwidth_hz"], th / (2 * math.pi * dt), rel_tol=1e-3)


def test_linear_prediction_is_linearise_bandwidth(run_cli, tmp_path):
    from gimbal_jax.config import load_config

    cfg = load_config(PAPER)
    pose = bw.step_pose(cfg)
    assert np.allclose(np.degrees(pose), [10.0, -4.67], atol=0.01)   # az 10°, el ≈ −ε
    rc, out, err = run_cli(["linearise", "--config", PAPER, "--out", tmp_path / "m.npz",
                            "--no-plot", "--json",
                            "--pose", ",".join(f"{x:.12f}" for x in np.degrees(pose))])
    assert rc == 0, err
    printed = json.loads(out)["joints"]
    fine = np.geomspace(1.0, 480.0, 3000)
    lin = bw.linear_tracking(cfg, fine, pose)
    for name in ("azimuth", "elevation"):
        b = printed[name]["bandwidth_hz"]
        assert math.isclose(lin[name]["bandwidth_hz"], b, rel_tol=1e-12)   # linearise's
        assert math.isclose(lin[name]["grid_bandwidth_hz"], b, rel_tol=1e-3)   # B2, B3
        at = bw.linear_tracking(cfg, [b], pose)[name]
        assert math.isclose(at["gain_db"][0] - 20 * math.log10(at["dc_gain"]),
                            bw.DB3, abs_tol=1e-6)
    sens = bw.linear_sensitivity(lin)
    T = np.asarray(lin["azimuth"]["T_re"]) + 1j * np.asarray(lin["azimuth"]["T_im"])
    np.testing.assert_allclose(sens["azimuth"], 20 * np.log10(np.abs(1 - T)))
    assert sens["azimuth"][0] < -10.0       # integral action: |1 − T| small at 1 Hz


def test_bad_sweeps_and_probe_specs():
    from gimbal_jax.config import load_config
    from gimbal_jax.sim import SimSpec

    cfg = load_config(PAPER)
    with pytest.raises(ValueError, match="whole number of periods"):
        bw.measure_tracking(cfg, [1.3])
    with pytest.raises(ValueError, match="ascend"):
        bw.measure_tracking(cfg, [5.0, 2.0])
    with pytest.raises(ValueError, match="probe_signal"):
        SimSpec(duration_s=1.0, probe_joint=0, probe_signal="current")
    with pytest.raises(ValueError, match="probe_settle_s"):
        SimSpec(duration_s=1.0, probe_joint=0, probe_settle_s=1.0)
    # no probe: the settle time does not constrain a short run (reproduce --duration 0.2)
    assert SimSpec(duration_s=0.2).n_steps == 200
    with pytest.raises(ValueError, match="probe_settle_s"):
        SimSpec(duration_s=0.2, probe_joint=0)


@pytest.mark.slow
def test_nonlinear_sweep_agrees_with_linear_at_low_frequency():
    """The stabilised design (a direct drive: no free play), azimuth, 2 and 10 Hz, a
    0.05° sine, 1.5 s runs with a 0.5 s window: measured within 0.3 dB and 2° of the
    linear model (measured here: 0.02 dB / 0.1° at 5 Hz, 0.4 dB / 0.1° at 20 Hz)."""
    from gimbal_jax.config import load_config

    cfg = load_config(STAB)
    freqs = [2.0, 10.0]
    m = bw.measure_tracking(cfg, freqs, amplitude_deg=0.05, solver="analytic",
                            duration_s=1.5, settle_s=1.0, joints=[0], seeds=(0, 1))
    lin = bw.linear_tracking(cfg, freqs)
    assert list(bw._joints(m)) == ["azimuth"]
    mg, lg = np.asarray(m["azimuth"]["gain_db"]), np.asarray(lin["azimuth"]["gain_db"])
    mp, lp = np.asarray(m["azimuth"]["phase_deg"]), np.asarray(lin["azimuth"]["phase_deg"])
    np.testing.assert_allclose(mg, lg, atol=0.3)
    np.testing.assert_allclose(mp, lp, atol=2.0)
    assert lp[1] < -10.0          # 10 Hz is well inside the loop: a phase lag to match
    assert m["azimuth"]["saturated_runs"] == 0
    assert len(m["azimuth"]["bandwidth_hz_seeds"]) == 2 and m["_meta"]["seeds"] == [0, 1]


def _synthetic(label_bw):
    f = [1.0, 10.0, 100.0]
    out = {}
    for label, (b_meas, b_lin) in label_bw.items():
        row = dict(freq_hz=f, gain_db=[0.0, -1.0, -10.0], phase_deg=[-1.0, -30.0, -150.0],
                   bandwidth_hz=b_meas, peak_gain_db=0.0, saturated_runs=0)
        lin = dict(row, bandwidth_hz=b_lin, grid_bandwidth_hz=b_lin)
        out[label] = {"measured": {"azimuth": row, "_meta": dict(
            amplitude_deg=0.05, duration_s=2.0, settle_s=1.0, seeds=[0, 1], solver="hybrid",
            ik_rate_hz=50.0, control_rate_hz=4000)}, "linear": {"azimuth": lin}}
    return out


def test_section_tables_and_figure(tmp_path):
    res = _synthetic({"paper design": (10.0, 12.0), "stabilised design": (math.nan, 45.0)})
    res["paper design"]["measured"]["azimuth"]["bandwidth_ci"] = dict(n=2, mean=10.0,
                                                                      ci_low=9.0, ci_high=11.0)
    iso = {lab: dict(freq_hz=[1.0, 10.0], iso_db=[-30.0, -5.0], bound=[True, False])
           for lab in res}
    beside = {lab: {"freq_hz": [1.0, 10.0], "sensitivity_db": {"azimuth": [-40.0, -8.0]}}
              for lab in res}
    name = bw.bandwidth_figure(res, str(tmp_path / "bw.png"), iso, beside)
    assert (tmp_path / name).stat().st_size > 1000
    md = bw.bandwidth_section(res, name, iso, beside)
    text = "\n".join(md)
    assert "| paper design | azimuth | 10.0 [9.00, 11.0] (n 2) | 12 | 12 | 0.83 |" in text
    assert "averaged over 2 seed(s)" in text
    assert "| stabilised design | azimuth | — | 45 | 45 | — |" in text
    assert "no base-motion input" in text and "| 1 | ≤ -30.0 | -40.0 |" in text
    assert f"]({name})" in text


@pytest.mark.parametrize("freqs, fragment", [("1.5", "whole number of periods"),
                                             ("5,2", "ascending"), ("x", "comma list"),
                                             ("0,3", "(0, 1000]")])
def test_bench_loop_bad_tracking_freqs(run_cli, tmp_path, freqs, fragment):
    from conftest import assert_one_line_error

    rc, _, err = run_cli(["bench", "loop", "--tracking-freqs", freqs, "--out", tmp_path])
    assert_one_line_error(rc, err, "--tracking-freqs", fragment)
