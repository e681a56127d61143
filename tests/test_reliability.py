"""Reliability across the whole suite (issue 10), generated from the registry so that a new
env or variant is covered without editing this file.

* property-based rollouts (hypothesis): random seeds and actions including the action-space
  extremes and far beyond them -> finite observations inside their spaces, wrapped angles,
  A(q)^T G(q) = 0 along the visited states;
* parameter sweeps from each system's declared ranges (`param(...)` fields): random valid
  values give working envs; values outside the range raise ValueError naming the parameter;
* determinism across processes (different hash seeds): identical SHA-256 of seeded rollouts.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import registered_variants, variant_id
from nonholonomic_envs.envs.registry import ENVS

VARIANTS = registered_variants()
ENV_IDS = [e.id for e in ENVS]
PROBE = Path(__file__).with_name("_determinism_probe.py")


def _env_class(env_id: str):
    spec = gym.spec(env_id)
    ep = spec.entry_point
    if isinstance(ep, str):
        mod, name = ep.split(":")
        import importlib

        return getattr(importlib.import_module(mod), name)
    return ep


def _configuration(env) -> np.ndarray:
    u = env.unwrapped
    return np.asarray(u.state)[..., : u.system.n]


def _check_invariants(env, obs) -> None:
    space = env.observation_space
    if isinstance(obs, dict):
        for k, v in obs.items():
            assert np.all(np.isfinite(v)), k
    else:
        assert np.all(np.isfinite(obs))
    assert space.contains(obs), (obs, space)
    u = env.unwrapped
    q = _configuration(env)
    mask = np.asarray(u.system.angle_mask, dtype=bool)
    assert np.all(q[mask] >= -np.pi) and np.all(q[mask] < np.pi), q
    A, G = u.system.A(q), u.system.G(q)
    scale = 1.0 + np.max(np.abs(A)) * np.max(np.abs(G))
    assert np.max(np.abs(A.T @ G), initial=0.0) <= 1e-10 * scale


action_factor = st.one_of(
    st.sampled_from([-1.0, 1.0, 0.0, -10.0, 10.0]),  # the extremes of the action space and beyond
    st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False),
)


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), data=st.data())
def test_property_rollouts_stay_finite_and_valid(variant, seed, data):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    obs, info = env.reset(seed=seed)
    _check_invariants(env, obs)
    m = env.action_space.shape[0]
    hi = env.action_space.high.astype(float)
    for _ in range(25):
        factors = np.array(data.draw(st.lists(action_factor, min_size=m, max_size=m)))
        obs, r, term, trunc, info = env.step((factors * hi).astype(np.float32))
        assert math.isfinite(r)
        assert math.isfinite(info["error"])
        _check_invariants(env, obs)
        if term or trunc:
            obs, info = env.reset()
    env.close()


def _ranged_fields(env_id: str):
    cls = _env_class(env_id)
    # dynamic envs also take the plant's physical parameters (masses, inertias)
    classes = [cls.system_cls.Params] + ([cls.plant_cls.Params] if getattr(cls, "plant_cls", None) is not None else [])
    defaults = SimpleNamespace(**{k: getattr(p(), k) for p in classes for k in p.field_names()})
    return classes, defaults, {k: r for p in classes for k, r in p.ranges().items()}


def _valid_value(rng, low, high, default):
    lo = low if math.isfinite(low) else (default - 10.0 if isinstance(default, float) else -10.0)
    if math.isfinite(high):
        hi = high
    else:
        hi = max(lo, 0.0) + 2.0 * max(abs(default) if isinstance(default, (int, float)) else 1.0, 1.0)
    # stay strictly inside and away from boundaries where models become singular
    return float(lo + (hi - lo) * rng.uniform(0.1, 0.9))


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_random_valid_parameters_give_working_envs(env_id):
    params_cls, defaults, ranges = _ranged_fields(env_id)
    rng = np.random.default_rng(0)
    for _ in range(3):
        kwargs = {}
        for name, (low, high, _closed) in ranges.items():
            d = getattr(defaults, name)
            if isinstance(d, tuple):
                kwargs[name] = tuple(_valid_value(rng, low, high, float(x)) for x in d)
            elif isinstance(d, int) and not isinstance(d, bool):
                continue  # structural integers (sizes) are covered by the registry variants
            else:
                kwargs[name] = _valid_value(rng, low, high, float(d))
        try:
            env = gym.make(env_id, **kwargs)
        except ValueError as exc:  # a cross-field condition (e.g. d_i <= l_i): must name a field
            assert any(k in str(exc) for k in kwargs), exc
            continue
        obs, _ = env.reset(seed=1)
        for _ in range(10):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            _check_invariants(env, obs)
            if term or trunc:
                break
        env.close()


def _invalid_values(low, high, closed, default):
    bad = [float("nan"), float("inf") if not math.isinf(high) else float("-inf"), "abc"]
    if math.isfinite(low):
        bad.append(low if not closed[0] else low - max(1e-3, 1e-3 * abs(low)))
    if math.isfinite(high):
        bad.append(high if not closed[1] else high + max(1e-3, 1e-3 * abs(high)))
    return bad


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_parameter_sweep_out_of_range_raises_naming_parameter(env_id):
    params_cls, defaults, ranges = _ranged_fields(env_id)
    for name, (low, high, closed) in ranges.items():
        d = getattr(defaults, name)
        if isinstance(d, bool):
            continue
        for bad in _invalid_values(low, high, closed, d):
            value = (bad,) + tuple(d[1:]) if isinstance(d, tuple) else bad
            with pytest.raises(ValueError, match=name):
                gym.make(env_id, **{name: value})


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_bad_reset_options_raise_and_env_stays_usable(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    n = env.unwrapped.system.n
    for bad in (np.full(n, np.nan), np.full(n, np.inf), np.full(n, 1e9), "abc", np.zeros((2, n))):
        with pytest.raises(ValueError, match="state"):
            env.reset(options={"state": bad})
        with pytest.raises(ValueError, match="goal"):
            env.reset(options={"goal": bad})
    obs, _ = env.reset(seed=0)
    _check_invariants(env, obs)


@pytest.mark.parametrize("variant", VARIANTS, ids=[variant_id(v) for v in VARIANTS])
def test_wrong_dtype_actions_raise(variant):
    env_id, kw = variant
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    m = env.action_space.shape[0]
    for bad in (np.zeros(m, dtype=complex) + 1j, np.array([object()] * m), np.array(["a"] * m), np.ones(m, dtype=bool), None):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    env.step(np.zeros(m, dtype=np.float64))  # float64 and ints are accepted
    env.step(np.zeros(m, dtype=np.int64))


def _probe(env_id: str, kwargs: dict, seed: int, steps: int, agent: str = "random", hashseed: str = "0") -> str:
    import os

    env = dict(os.environ, PYTHONHASHSEED=hashseed, SDL_VIDEODRIVER="dummy")
    # the code under test (this checkout), not whatever copy is installed
    env["PYTHONPATH"] = os.pathsep.join([str(PROBE.parent.parent)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    out = subprocess.run([sys.executable, str(PROBE), env_id, json.dumps(kwargs), str(seed), str(steps), agent],
                         capture_output=True, text=True, env=env, check=True, cwd=str(PROBE.parent.parent))
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_determinism_across_processes(env_id):
    a = _probe(env_id, {}, seed=11, steps=120, hashseed="1")
    b = _probe(env_id, {}, seed=11, steps=120, hashseed="2")
    c = _probe(env_id, {}, seed=12, steps=120, hashseed="1")
    assert a == b
    assert a != c  # the hash does depend on the seed (the test can fail)
