"""The one compile cache: reuse by key, LRU eviction at its bound."""
from gimbal_jax import compiled


def test_reuses_by_key_and_evicts_least_recently_used(monkeypatch):
    monkeypatch.setattr(compiled, "MAX_PROGRAMS", 3)
    monkeypatch.setattr(compiled, "_PROGRAMS", type(compiled._PROGRAMS)())
    built = []

    def build(name):
        def b():
            built.append(name)
            return lambda: name
        return b

    for k in "abc":
        assert compiled.cached(("t", k), build(k))() == k
    assert compiled.cached(("t", "a"), build("a"))() == "a"     # hit: not rebuilt, now newest
    compiled.cached(("t", "d"), build("d"))                      # evicts b, the oldest
    assert compiled.size() == 3
    compiled.cached(("t", "a"), build("a"))
    compiled.cached(("t", "b"), build("b"))                      # rebuilt after eviction
    assert built == ["a", "b", "c", "d", "b"]


def test_batch_runner_and_solvers_share_it():
    import numpy as np

    from gimbal_jax.solvers import get_solver
    from gimbal_jax.solvers.batch import batched_solve

    s = get_solver("analytic")
    assert batched_solve(s) is batched_solve(s)
    assert any(k[0] == "solve_batch" for k in compiled._PROGRAMS)
    assert np.all([isinstance(k, tuple) for k in compiled._PROGRAMS])
