"""Every system of every registered env (and variant): kernels vs the symbolic model,
A^T G = 0, and the integrator vs scipy's solve_ivp."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import registered_variants, variant_id
from scipy.integrate import solve_ivp

VARIANTS = [v for v in registered_variants() if not v[1].get("clock")]


def _system(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    return env.unwrapped.system, env.unwrapped.task


def _random_q(system, task, rng, size):
    q = rng.uniform(task.start_low, task.start_high, size=(size, system.n))
    return q[~system.singular(q)]


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_fast_kernels_match_symbolic(variant):
    system, task = _system(variant)
    q = _random_q(system, task, np.random.default_rng(0), 64)
    assert np.allclose(system.G(q), system.G_reference(q), rtol=1e-12, atol=1e-12)
    assert np.allclose(system.A(q), system.A_reference(q), rtol=1e-12, atol=1e-12)
    assert np.allclose(system.f(q), system.f_reference(q), rtol=1e-12, atol=1e-12)
    # single and batched evaluation agree
    assert np.allclose(system.G(q[0]), system.G(q)[0], rtol=0, atol=1e-15)


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_pfaffian_annihilates_input_fields(variant):
    system, task = _system(variant)
    q = _random_q(system, task, np.random.default_rng(1), 64)
    AtG = np.einsum("...ik,...ij->...kj", system.A(q), system.G(q))
    assert np.max(np.abs(AtG), initial=0.0) < 1e-12
    # symbolic check too (independent of any numeric kernel)
    import sympy as sp

    sym = system.symbolic()
    if sym.A is not None:
        assert sp.simplify(sym.A.T * sym.G) == sp.zeros(sym.A.shape[1], sym.m)


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_integration_matches_solve_ivp(variant):
    system, task = _system(variant)
    rng = np.random.default_rng(2)
    dt = 0.05
    for q0 in _random_q(system, task, rng, 6):
        u = rng.uniform(-0.5, 0.5, size=system.m)
        ref = solve_ivp(lambda t, q: system.qdot(q, u), (0, dt), q0, rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1]
        got = system.flow(q0, u, dt)
        assert np.allclose(got, ref, rtol=0, atol=1e-8), (q0, u, got - ref)
