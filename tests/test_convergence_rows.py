"""The stabilised design's convergence rows (issue 28 item 8): ``gimbal-jax bench sim``
prints them (sim/convergence.stabilised_convergence_rows) and states their contract —
every figure of the row (mean, max and p99 LOS error, electrical energy) within
CONTRACT_REL (1 %) of 16× finer plant sub-steps, on the fixed base and on the
multirotor base profile.  This test runs the bench's own function on a reduced set: one
seed, 2.2 s (S3's torque step [2.0, 2.1) s and its release, whose error peaks 10 ms
later, at 2.11 s; the p99's window after 0.5 s; the disturbance window from 1 s)."""
from __future__ import annotations

import jax.numpy as jnp
import pytest

from gimbal_jax.base import shipped_path
from gimbal_jax.components.disturbances import S3_END_S
from gimbal_jax.config import load_config
from gimbal_jax.sim.convergence import CONTRACT_REL, METRICS, contract, stabilised_convergence_rows

#: s: S3's step and 0.1 s after its end (the bench itself runs DURATION_S = 2.4 s, 2 seeds)
DURATION_S = 2.2


@pytest.mark.slow
def test_stabilised_rows_meet_their_contract():
    """Both stabilised rows (fixed base, multirotor) within 1 % of 16× finer sub-steps in
    every metric the bench prints, p99 and max included; and the rows are what they
    say: the multirotor row's base moves (it draws more than the fixed base's energy)."""
    assert DURATION_S > S3_END_S
    base = load_config(shipped_path("configs", "gimbal", "two_axis_stabilised.yaml")).plant.substeps
    rows = stabilised_convergence_rows((base, 16 * base), duration_s=DURATION_S, seeds=(0,),
                                       chunk=6, dtype=jnp.float32)   # one chunk per count
    checks = contract(rows, base)
    assert [c[0] for c in checks] == ["stabilised", "stabilised, multirotor"]
    assert {"los_error_max_deg", "los_error_p99_deg"} <= set(METRICS)
    for variant, k, d, ok in checks:
        assert k == base and set(d) == set(METRICS)
        assert ok, (variant, {m: f"{100 * x:.3f} % (bound {100 * CONTRACT_REL:g} %)"
                              for m, x in d.items()})
    by = {(r["variant"], r["substeps"]): r for r in rows}
    # the base really moves: the multirotor row works the motors harder (0.326 J against
    # 0.275 J with the margin-tuned gains, measured; 0.94 against 0.41 J with the hand-cut
    # gains before), far beyond the 1 % the contract allows between sub-step counts
    assert (by[("stabilised, multirotor", base)]["electrical_energy_J"]
            > 1.1 * by[("stabilised", base)]["electrical_energy_J"])
