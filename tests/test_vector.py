"""The native vector env and the single env's scalar fast path, against the batched kernels.

Every registered env and documented variant is covered. The reference is always the batched
numpy path (`NonholonomicEnv.transition` / `observe`), which the system tests check against
the sympy model and `solve_ivp`.
"""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

from conftest import registered_variants, variant_id
from nonholonomic_envs.scalar import np_sum
from nonholonomic_envs.systems.base import System

VARIANTS = registered_variants()
IDS = [variant_id(v) for v in VARIANTS]


def _exact_twins(env) -> bool:
    """Hand-written scalar twins mirror the batched operations one for one (bitwise); the
    default sympy-lambdified RK4 twin agrees to rounding only."""
    return type(env.system).step_scalar is not System.step_scalar


def _assert_same(a, b, exact, what):
    a, b = np.asarray(a), np.asarray(b)
    if exact:
        assert np.array_equal(a, b), (what, a, b)
    else:
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=what)


def test_np_sum_reproduces_numpy_order():
    rng = np.random.default_rng(0)
    for n in list(range(1, 40)) + [127, 128, 129, 300]:
        a = rng.standard_normal((50, n)) * 10.0 ** rng.integers(-8, 8, size=(50, n))
        got = np.array([np_sum(row.tolist()) for row in a])
        assert np.array_equal(got, a.sum(axis=-1)), n


def test_scalar_math_matches_numpy_bitwise():
    """The premise of bitwise scalar twins: math.sin/cos/sqrt and float % equal numpy's here."""
    x = np.random.default_rng(1).uniform(-50, 50, 20000)
    assert np.array_equal(np.cos(x), [math.cos(v) for v in x])
    assert np.array_equal(np.sin(x), [math.sin(v) for v in x])
    assert np.array_equal(np.sqrt(np.abs(x)), [math.sqrt(abs(v)) for v in x])
    assert np.array_equal(np.remainder(x, 2 * np.pi), [v % (2 * math.pi) for v in x])


@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_single_env_fast_path_matches_batched_transition(variant):
    """env.step (scalar twins when available) equals transition/observe on the same inputs."""
    env_id, kw = variant
    env = gym.make(env_id, **kw).unwrapped
    exact = _exact_twins(env)
    rng = np.random.default_rng(3)
    env.reset(seed=11)
    m = env.system.m
    for k in range(300):
        # 1.5 u_max: exercises the clipping too
        a = (rng.uniform(-1.5, 1.5, m) * env.u_max).astype(np.float32)
        q, goal, t = env.state.copy(), env.goal.copy(), env.t
        obs, r, term, trunc, info = env.step(a)
        u = env.clip_action(a.astype(float))
        tr = env.transition(q, goal, t, u)
        ref_obs = env.observe(tr.state, goal, tr.t)
        _assert_same(env.state, tr.state, exact, "state")
        _assert_same(obs, ref_obs, exact, "obs")
        _assert_same(r, tr.reward, exact, "reward")
        _assert_same(info["error"], tr.error, exact, "error")
        assert term == bool(tr.terminated) and info["is_success"] == bool(tr.success)
        assert info["out_of_bounds"] == bool(tr.out_of_bounds) and trunc is False
        assert info.get(env.system.singular_reason(), False) == bool(tr.singular)
        assert obs.dtype == np.float32 and type(r) is float
        if term:
            env.reset()


def test_unicycle_uses_fast_path():
    env = gym.make("Unicycle-v0").unwrapped
    assert env._scalar_ok and env._scalar_usable()


def test_subclass_overriding_batched_method_falls_back():
    """A subclass that overrides a batched method without its scalar twin gets the batched path."""
    from nonholonomic_envs.envs.unicycle import UnicycleEnv
    from nonholonomic_envs.systems.unicycle import Unicycle

    class Shifted(Unicycle):
        def step(self, q, u, dt):
            return super().step(q, u, dt) + np.array([0.001, 0.0, 0.0])

    class ShiftedEnv(UnicycleEnv):
        system_cls = Shifted

    env = ShiftedEnv()
    assert not env._scalar_ok
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0]})
    env.step(np.zeros(2, dtype=np.float32))
    assert env.state[0] == pytest.approx(0.001)


class _Chained(System):
    """Chained form (2, 3) of section 7.4 with the default RK4 integrator (no exact flow):
    exercises the generic sympy-lambdified scalar twin."""

    name = "chained_test"
    state_names = ("x1", "x2", "x3")
    input_names = ("u1", "u2")
    angle_mask = (False, False, False)

    def _build_symbolic(self):
        import sympy as sp

        x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
        return __import__("nonholonomic_envs.systems.base", fromlist=["SymbolicModel"]).SymbolicModel(
            q=(x1, x2, x3), G=sp.Matrix([[1, 0], [0, 1], [x2, 0]])
        )


def test_generic_rk4_scalar_twin_matches_batched():
    from nonholonomic_envs.envs.core import NonholonomicEnv

    class ChainedEnv(NonholonomicEnv):
        system_cls = _Chained

    env = ChainedEnv()
    assert env._scalar_ok
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.uniform(-2, 2, 3)
        u = rng.uniform(-1, 1, 2)
        np.testing.assert_allclose(env.system.step_scalar(q.tolist(), u.tolist(), 0.05), env.system.step(q, u, 0.05), rtol=1e-12, atol=1e-12)
    env.reset(seed=0)
    for _ in range(100):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        q, goal, t = env.state.copy(), env.goal.copy(), env.t
        obs, r, term, _, info = env.step(a)
        tr = env.transition(q, goal, t, a.astype(float))
        np.testing.assert_allclose(env.state, tr.state, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(r, tr.reward, rtol=1e-12, atol=1e-12)
        assert term == bool(tr.terminated)
        if term:
            env.reset()


def test_uniform_is_generator_uniform():
    from nonholonomic_envs.envs.tasks import uniform

    lo, hi = np.array([-2.0, -2.0, -np.pi, 0.5]), np.array([2.0, 3.0, np.pi, 0.7])
    for seed in range(20):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        for _ in range(5):
            assert np.array_equal(uniform(a, lo, hi), b.uniform(lo, hi))
        assert a.random() == b.random()  # the streams stay in step
