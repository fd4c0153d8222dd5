"""Reversal transients (issue 28 item 7): the instants from the trajectory's definition,
the rule R1 of sim/metrics.py on synthetic error sequences, and the closed loop's
``reversal_peak_deg`` / ``reversal_duration_s`` on moving45, moving20 and circular."""
from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from conftest import CONFIGS
from gimbal_jax.components import trajectories as T
from gimbal_jax.names import TRAJECTORIES
from gimbal_jax.sim.metrics import (RECOVERY_DEG, REVERSAL_PRE_S, REVERSAL_WATCH_S,
                                    reversal_transients)

M45, M20, CIRC = (TRAJECTORIES.index(n) for n in ("moving45", "moving20", "circular"))
DT = 1e-3


# ------------------------------------------------------------------ the instants

@pytest.mark.parametrize("name", TRAJECTORIES)
@pytest.mark.parametrize("phase", [0.0, 1.234])
def test_reversal_times_are_where_the_target_turns(name, phase):
    """The listed instants are exactly where the azimuth's rate changes sign abruptly
    (central differences on either side have opposite signs and the slope's size), and
    no other instant of an 8 s run has such a jump; none for the smooth trajectories."""
    k = T.trajectory_index(name)
    t = np.arange(0.0, 8.0, 1e-4)
    a, _ = T.angles_deg(k, t + phase, np)
    rate = np.diff(a) / 1e-4
    jumps = t[1:-1][np.abs(np.diff(rate)) > 10.0]          # deg/s change in one 0.1 ms
    revs = T.reversal_times(name, 8.0, phase)
    if name in T.TRIANGLES:
        w = T.TRIANGLES[name][0]
        assert len(revs) >= 1 and all(0.0 <= r <= 8.0 for r in revs)
        for r in revs:
            before = (T.angles_deg(k, r + phase, np)[0] - T.angles_deg(k, r + phase - 1e-3,
                                                                      np)[0]) / 1e-3
            after = (T.angles_deg(k, r + phase + 1e-3, np)[0]
                     - T.angles_deg(k, r + phase, np)[0]) / 1e-3
            assert before * after < 0 and abs(before) == pytest.approx(w, rel=1e-6)
        # every velocity jump of the sampled trajectory is next to a listed reversal
        assert all(min(abs(j - r) for r in revs) < 3e-4 for j in jumps)
    else:
        assert revs == []
        if name != "step":   # the step jumps in position (its settling time), no reversal
            assert jumps.size == 0


def test_reversals_around_agrees_with_the_list():
    """The loop's elementwise form brackets every time by consecutive listed instants."""
    phase = 0.777
    revs = T.reversal_times("moving45", 8.0, phase)
    for t in np.linspace(0.05, 7.95, 97):
        last, nxt, has = T.reversals_around(np.int32(M45), np.float64(t), phase, np)
        assert has and last <= t < nxt
        assert nxt - last == pytest.approx(T.PERIODS_S[M45] / 2)
        done = [r for r in revs if r <= t]
        ahead = [r for r in revs if r > t]
        assert last == pytest.approx(done[-1]) if done else last < 0.0
        if ahead:
            assert nxt == pytest.approx(ahead[0])
    assert not T.reversals_around(np.int32(CIRC), np.float64(1.0), 0.0, np)[2]


# ------------------------------------------------------------ R1 on synthetic errors

def _synthetic(amps, tau=0.05, base=1e-4, duration=8.0, phase=0.0, spikes=()):
    """An error sequence (rad) at t = (i + 1) DT: base everywhere, plus a decaying
    transient A exp(−(t − t_r)/τ) after each moving45 reversal t_r (amps in order), plus
    single-step spikes (t, value)."""
    t = (np.arange(round(duration / DT)) + 1) * DT
    e = np.full_like(t, base)
    revs = T.reversal_times("moving45", duration, phase)
    for r, a in zip(revs, amps):
        x = t - r
        e += np.where(x >= 0, a * np.exp(-np.clip(x, 0, None) / tau), 0.0)
    for ts, v in spikes:
        e[int(round(ts / DT)) - 1] = v
    return t, e, revs


def _r1(e, phase=0.0, trajectory=M45):
    p, d, n = reversal_transients(jnp.asarray(e), DT, trajectory, phase)
    return float(p), float(d), int(n)


def test_duration_follows_its_rule_on_a_synthetic_sequence():
    """Three reversals (1.333, 4.0, 6.667 s) with transients of 1e-2, 3e-2, 2e-2 rad on a
    1e-4 rad floor, τ = 50 ms: the threshold is 2 × 1e-4 rad (the pre-reversal peak), so
    each transient is over it until x = τ ln(A / 1e-4); the run's figures are the largest
    (A = 3e-2): peak 3e-2 + 1e-4 rad (at the reversal's first step), duration τ ln 300 to
    within a step; every reversal counted."""
    tau, base = 0.05, 1e-4
    t, e, revs = _synthetic((1e-2, 3e-2, 2e-2), tau, base)
    assert len(revs) == 3
    p, d, n = _r1(e)
    assert n == 3
    r = revs[1]
    first = t[t >= r][0]
    assert p == pytest.approx(base + 3e-2 * math.exp(-(first - r) / tau), rel=1e-9)
    assert abs(d - tau * math.log(3e-2 / base)) <= DT
    # and the duration is the last step over 2 × the level, as a reader would check it
    over = t[(t >= r) & (t < r + REVERSAL_WATCH_S) & (e > 2 * base)]
    assert d == pytest.approx(over[-1] - r, abs=1e-9)


def test_rule_edges_threshold_floor_startup_and_run_end():
    """A spike in the pre-reversal window raises the threshold (shorter duration); a
    transient that never leaves twice the level gives 0; the 0.002° floor holds for a
    noise-free floor; a reversal whose pre-reversal window reaches into start-up or whose
    watch window outlasts the run is not counted (NaN when none is); circular: NaN."""
    tau, base = 0.05, 1e-4
    _, e, revs = _synthetic((1e-2, 1e-2, 1e-2), tau, base)
    _, d0, _ = _r1(e)
    # a 1e-3 rad spike 0.1 s before each reversal: threshold 2e-3 rad
    spikes = [(round((r - 0.1) / DT) * DT, 1e-3) for r in revs]
    _, es, _ = _synthetic((1e-2, 1e-2, 1e-2), tau, base, spikes=spikes)
    _, ds, _ = _r1(es)
    assert abs(ds - tau * math.log(1e-2 / (2e-3 - base))) <= DT < d0 - ds
    # a transient under twice the level: duration 0, peak still reported
    _, el, _ = _synthetic((5e-5, 5e-5, 5e-5), tau, base)
    p, d, n = _r1(el)
    assert d == 0.0 and n == 3 and p == pytest.approx(1.5e-4, rel=2e-2)
    # a zero floor: the threshold is RECOVERY_DEG, not 0
    _, ez, _ = _synthetic((1e-2,) * 3, tau, 0.0)
    _, dz, _ = _r1(ez)
    assert abs(dz - tau * math.log(1e-2 / math.radians(RECOVERY_DEG))) <= DT
    # start-up: a phase putting the first reversal at 0.6 s (its pre-reversal window
    # starts inside the first 0.5 s): only the second (3.27 s) is counted
    phase = T.REVERSAL_FIRST_S[M45] - 0.6
    _, e2, revs2 = _synthetic((5e-2, 1e-2), tau, base, duration=4.4, phase=phase)
    assert revs2[0] == pytest.approx(0.6) and revs2[1] + REVERSAL_WATCH_S < 4.4 - DT
    p2, _, n2 = _r1(e2, phase)
    assert n2 == 1 and p2 < 2e-2            # the 5e-2 transient at 0.6 s is left out
    # the run's end: a run ending inside the only reversal's watch window
    _, e3, revs3 = _synthetic((1e-2,), tau, base, duration=1.6, phase=0.0)
    assert revs3[0] - REVERSAL_PRE_S >= 0.5 and revs3[0] + REVERSAL_WATCH_S > 1.6
    p3, d3, n3 = _r1(e3)
    assert n3 == 0 and math.isnan(p3) and math.isnan(d3)
    pc, dc, nc = _r1(e, trajectory=CIRC)
    assert nc == 0 and math.isnan(pc) and math.isnan(dc)


# ------------------------------------------------------------------- the closed loop

def test_closed_loop_reversal_metrics():
    """The paper's design (two_axis.yaml, analytic IK, no disturbance, the target at phase
    0: moving45 reverses at 1.33 s, moving20 at 3 s), 4.02 s: on moving45 both metrics
    are finite, the peak is above the error's steady level before the reversal and above
    the run's mean; moving20's gentler reversal (40 deg/s of rate change, not 90) gives
    a smaller peak; circular gives NaN; and the loop's figures are R1 applied to its own
    per-step error trace."""
    from gimbal_jax.config import load_config
    from gimbal_jax.model.plant import plant_model_from_config
    from gimbal_jax.sim import SimSpec, make_cases, run_batch
    from gimbal_jax.solvers import get_solver

    plant = plant_model_from_config(load_config(CONFIGS / "two_axis.yaml"), dtype=jnp.float32)
    spec = SimSpec(solver="analytic", duration_s=4.02, trace_every=1, random_phase=False)
    cases = make_cases(plant, get_solver("analytic").default_params(), scenarios=("none",),
                       trajectories=("moving45", "moving20", "circular"), seeds=(0,))
    m = run_batch(spec, cases)
    peak, dur = np.asarray(m.reversal_peak_deg), np.asarray(m.reversal_duration_s)
    trace = np.asarray(m.trace_deg)
    t = (np.arange(trace.shape[1]) + 1) * spec.dt
    r45 = T.reversal_times("moving45", 4.02)[0]
    steady = trace[0][(t >= r45 - REVERSAL_PRE_S) & (t < r45)]
    assert np.isfinite(peak[:2]).all() and np.isfinite(dur[:2]).all()
    assert peak[0] > 2 * steady.max() and peak[0] > float(m.los_error_deg[0])
    assert 0.0 < dur[0] < REVERSAL_WATCH_S
    assert peak[1] < peak[0]
    assert np.isnan(peak[2]) and np.isnan(dur[2])
    for i, k in enumerate((M45, M20, CIRC)):
        p, d, _ = reversal_transients(jnp.deg2rad(jnp.asarray(trace[i])), spec.dt, k, 0.0)
        np.testing.assert_allclose([float(jnp.rad2deg(p)), float(d)], [peak[i], dur[i]],
                                   rtol=1e-5, atol=1.5 * spec.dt)


def test_shown_with_units_in_simulate_and_the_sweep_report():
    """simulate's table and --json list every scalar metric with its unit (the new two
    among them); the sweep report has a reversal table, with the rule and units, when
    some run has a counted reversal, and none otherwise."""
    from gimbal_jax.experiments.report import reversal_table
    from gimbal_jax.sim.summary import SCALAR_METRICS, UNITS

    assert {"reversal_peak_deg", "reversal_duration_s"} <= set(SCALAR_METRICS)
    assert UNITS["reversal_peak_deg"] == "deg" and UNITS["reversal_duration_s"] == "s"
    assert set(SCALAR_METRICS) <= set(UNITS)
    rows = [dict(solver="hybrid", scenario="none", trajectory=tr, seed=i, case=f"{tr}{i}",
                 reversal_peak_deg=(1.8 + 0.1 * i) if tr == "moving45" else float("nan"),
                 reversal_duration_s=(0.1 + 0.01 * i) if tr == "moving45" else None)
            for tr in ("moving45", "circular") for i in range(3)]
    md = "\n".join(reversal_table(rows, ["hybrid"], ["none"]))
    assert "| hybrid | none | moving45 | 3 | 1.9 |" in md and "circular" not in md.split("|---")[-1]
    assert "peak mean (deg)" in md and "duration mean (s)" in md
    assert f"{REVERSAL_PRE_S:g} s before the reversal" in md and "2 × the pre-reversal" in md
    assert reversal_table([r for r in rows if r["trajectory"] == "circular"],
                          ["hybrid"], ["none"]) == []
