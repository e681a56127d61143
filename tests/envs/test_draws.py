"""`envs.draws.RowDraws` against the generators' own `random` (the vector env's autoreset draws)."""

import numpy as np
import pytest

from nonholonomic_envs.envs.draws import RowDraws

BIT_GENERATORS = [np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox, np.random.SFC64]


def _pair(seed, bit_generator):
    return np.random.Generator(bit_generator(seed)), np.random.Generator(bit_generator(seed))


@pytest.mark.parametrize("bit_generator", BIT_GENERATORS, ids=lambda b: b.__name__)
def test_row_draws_equal_random_and_advance_the_generators_alike(bit_generator):
    N = 50
    pairs = [_pair(100 + i, bit_generator) for i in range(N)]
    rngs, ref = [p[0] for p in pairs], [p[1] for p in pairs]
    draws = RowDraws(N)
    order = np.random.default_rng(0)
    for k in (3, 6, 1):
        idx = np.sort(order.choice(N, size=17, replace=False))
        got = draws.random(rngs, idx, k)
        want = np.stack([ref[i].random(k) for i in idx])
        assert got.shape == (17, k) and np.array_equal(got, want)
    # afterwards each generator continues exactly as its twin (also a 32-bit draw and a normal)
    for a, b in zip(rngs, ref):
        assert a.random() == b.random() and a.integers(0, 2**31) == b.integers(0, 2**31) and a.normal() == b.normal()


def test_row_draws_follow_a_replaced_generator_and_repeated_rows():
    N = 8
    rngs = [np.random.default_rng(i) for i in range(N)]
    draws = RowDraws(N)
    draws.random(rngs, np.arange(N), 3)
    rngs[2] = np.random.default_rng(1234)  # a seeded reset (or a user) replaces sub-env 2's generator
    ref = np.random.default_rng(1234)
    got = draws.random(rngs, np.array([2, 2, 5]), 2)
    assert np.array_equal(got[:2], np.stack([ref.random(2), ref.random(2)]))
    twin5 = np.random.default_rng(5)
    twin5.random(3)
    assert np.array_equal(got[2], twin5.random(2))
    assert draws.random(rngs, np.array([], dtype=int), 3).shape == (0, 3)


def test_row_draws_without_numba_are_the_random_calls(monkeypatch):
    import nonholonomic_envs.envs.draws as draws_mod

    monkeypatch.setattr(draws_mod, "numba_available", lambda: False)
    rngs = [np.random.default_rng(i) for i in range(6)]
    ref = [np.random.default_rng(i) for i in range(6)]
    draws = RowDraws(6)
    got = draws.random(rngs, np.array([4, 1]), 3)
    assert draws._kernel is None and np.array_equal(got, np.stack([ref[4].random(3), ref[1].random(3)]))
    assert draws.random(rngs, np.array([], dtype=int), 2).shape == (0, 2)
