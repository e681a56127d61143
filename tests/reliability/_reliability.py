"""Helpers shared by the reliability tests (tests/test_reliability*.py).

Everything is derived from the registry (`ENVS` rows and their documented `variants`) and
from the parameter ranges that each system declares with `param(...)`, so a new env, variant
or parameter is covered without editing the tests. The helpers tolerate the optional parts
of the env core (a `plant` of order 2, Dict observations of goal-conditioned envs).
"""

from __future__ import annotations

import importlib
import math
import re
from typing import Any, Iterable

import gymnasium as gym
import numpy as np

from nonholonomic_envs.envs.registry import ENVS

VARIANTS: list[tuple[str, dict]] = [(e.id, dict(v)) for e in ENVS for v in e.variants]
ENV_IDS: list[str] = [e.id for e in ENVS]


def variant_id(p: tuple[str, dict]) -> str:
    env_id, kw = p
    return env_id + ("" if not kw else "[" + ",".join(f"{k}={v}" for k, v in kw.items()) + "]")


VARIANT_IDS = [variant_id(v) for v in VARIANTS]


def env_class(env_id: str) -> type:
    ep = gym.spec(env_id).entry_point
    if isinstance(ep, str):
        mod, name = ep.split(":")
        return getattr(importlib.import_module(mod), name)
    return ep


def registered_kwargs(env_id: str) -> dict:
    """The kwargs the registry row passes to the env (e.g. goal_conditioned=True)."""
    return dict(gym.spec(env_id).kwargs or {})


def make_raw(env_id: str, **kw: Any):
    """The unwrapped env class instance (no wrappers: fast, and no passive-checker warnings)."""
    return env_class(env_id)(**{**registered_kwargs(env_id), **kw})


# ----- state access (order 1: x = q; order 2: x = (q, v)) --------------------------------
def plant_of(u) -> Any:
    return getattr(u, "plant", u.system)


def configuration(u, x: np.ndarray | None = None) -> np.ndarray:
    """The configuration q of the env's (or a given) plant state."""
    x = np.asarray(u.state if x is None else x, dtype=float)
    p = plant_of(u)
    if hasattr(p, "configuration"):
        return np.asarray(p.configuration(x), dtype=float)
    return x[..., : u.system.n]


def flat(obs: Any) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([np.ravel(obs[k]) for k in sorted(obs)])
    return np.ravel(obs)


def param_classes(env_cls: type) -> list[type]:
    """The Params dataclasses whose fields are keyword arguments of the env (system, plant)."""
    out = [env_cls.system_cls.Params]
    plant_cls = getattr(env_cls, "plant_cls", None)
    if plant_cls is not None and plant_cls.Params not in out:
        out.append(plant_cls.Params)
    return out


# ----- invariants --------------------------------------------------------------------------
def check_observation(env, obs) -> None:
    """Finite and inside the observation space (Box or Dict)."""
    assert np.all(np.isfinite(flat(obs))), obs
    assert env.observation_space.contains(obs), (obs, env.observation_space)


def check_state(u) -> None:
    """Wrapped angles, A(q)^T G(q) = 0 at the current configuration, finite state."""
    assert np.all(np.isfinite(u.state)), u.state
    q = configuration(u)
    mask = np.asarray(u.system.angle_mask, dtype=bool)
    assert np.all(q[mask] >= -np.pi) and np.all(q[mask] < np.pi), q
    if not bool(u.system.singular(q)):
        check_annihilation(u.system, q)


def check_annihilation(system, q: np.ndarray, rtol: float = 1e-10) -> None:
    """|A(q)^T G(q)| small relative to |A| |G| (batched)."""
    A, G = system.A(q), system.G(q)
    if A.shape[-1] == 0:
        return
    AtG = np.einsum("...ik,...ij->...kj", A, G)
    scale = 1.0 + np.max(np.abs(A), axis=(-2, -1)) * np.max(np.abs(G), axis=(-2, -1))
    err = np.max(np.abs(AtG), axis=(-2, -1))
    assert np.all(err <= rtol * scale), (err.max(), q)


#: The info keys that can explain a termination (besides the system's singular reason).
TERMINATION_KEYS = ("is_success", "out_of_bounds", "numerical_fault")


def check_termination_explained(u, info: dict, terminated: bool) -> None:
    """A terminated step always says why in `info` (success, bounds, singularity, fault)."""
    if not terminated:
        return
    reason = plant_of(u).singular_reason()
    assert any(bool(info.get(k)) for k in TERMINATION_KEYS + (reason,)), info


# ----- ranges and error messages ----------------------------------------------------------------
_RANGE_RE = re.compile(
    r"(<=|>=|<|>|≤|≥|\bin\s*[\[\(]|one of|between|must be (a )?finite|must be (an )?integer|True or False|"
    r"at least|at most|positive|within|inside|beyond|outside|together|allowed|shape|sequence of|numbers?\b)",
    re.IGNORECASE,
)


def names_a_range(msg: str) -> bool:
    """Does an error message state what is allowed (an interval, a comparison, a choice)?"""
    return bool(_RANGE_RE.search(msg))


def range_texts(low: float, high: float, closed: tuple[bool, bool]) -> list[str]:
    """Acceptable spellings of a declared range in an error message."""
    lo_c = closed[0] and math.isfinite(low)
    hi_c = closed[1] and math.isfinite(high)
    lb, rb = "[" if lo_c else "(", "]" if hi_c else ")"
    out = [f"{lb}{low:g}, {high:g}{rb}"]
    if math.isfinite(low) and not math.isfinite(high):
        out += [f"{'>=' if lo_c else '>'} {low:g}", f"{'≥' if lo_c else '>'}{low:g}"]
    if math.isfinite(high) and not math.isfinite(low):
        out += [f"{'<=' if hi_c else '<'} {high:g}"]
    return out


def assert_names(exc: BaseException, *names: str, range_text: Iterable[str] | None = None) -> None:
    """The ValueError message names each of `names` and states the allowed range."""
    msg = str(exc)
    for n in names:
        assert n in msg, f"message does not name {n!r}: {msg}"
    if range_text is not None:
        texts = list(range_text)
        assert any(t in msg for t in texts), f"message does not state the range {texts}: {msg}"
    else:
        assert names_a_range(msg), f"message does not state what is allowed: {msg}"


# ----- valid parameter values from the declared ranges -------------------------------------------
def valid_value(low: float, high: float, closed: tuple[bool, bool], default: Any, frac: float) -> float:
    """A value inside the declared range, frac in (0, 1) placing it between the ends.

    Bounded ranges: linear between the ends. Half-bounded: log-uniform over four decades
    around the default (or 1). frac close to 0 or 1 reaches the ends of the range.
    """
    d = float(default) if isinstance(default, (int, float)) and not isinstance(default, bool) else 1.0
    if math.isfinite(low) and math.isfinite(high):
        return float(low + (high - low) * frac)
    if math.isfinite(low):
        base = (d - low) if d > low else 1.0
        return float(low + base * 10.0 ** (4.0 * frac - 2.0))
    if math.isfinite(high):
        base = (high - d) if d < high else 1.0
        return float(high - base * 10.0 ** (4.0 * frac - 2.0))
    return float(d + 20.0 * (frac - 0.5))


def ranged_fields(env, variant_kw: dict) -> list[tuple[str, tuple, Any]]:
    """[(field, (low, high, closed), current value)] for the Params fields an env accepts,
    read from an env instance (so per-body tuples have the variant's length)."""
    u = env.unwrapped
    out = []
    for obj in (u.system, plant_of(u)):
        p = getattr(obj, "params", None)
        if p is None:
            continue
        for name, rng in type(p).ranges().items():
            if name in variant_kw or any(name == o[0] for o in out):
                continue
            out.append((name, rng, getattr(p, name)))
    return out


def random_valid_params(env, variant_kw: dict, fracs: list[float]) -> dict:
    """Random values inside every declared range (fracs cycled); sizes (ints) are kept as
    they are (they are covered by the registry variants and change tuple lengths)."""
    kw = {}
    for i, (name, (low, high, closed), default) in enumerate(ranged_fields(env, variant_kw)):
        f = fracs[i % len(fracs)]
        if isinstance(default, bool):
            continue
        if isinstance(default, (int, np.integer)):
            continue
        elif isinstance(default, tuple):
            kw[name] = tuple(valid_value(low, high, closed, x, f) for x in default)
        else:
            kw[name] = valid_value(low, high, closed, default, f)
    return kw


def agent_signature(env, agent_name: str) -> tuple:
    """What makes an (agent, env variant) pair different for the agent tests: the system, its
    dimension, the model order and the observation kind (variants differing only in clock
    features, reward type or kwargs the law ignores are covered once)."""
    u = env.unwrapped
    return (agent_name, type(u.system).__name__, type(plant_of(u)).__name__, u.system.n, getattr(u, "order", 1),
            isinstance(env.observation_space, gym.spaces.Dict))
