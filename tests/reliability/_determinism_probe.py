"""Run in a fresh interpreter by tests/reliability/test_reliability_determinism.py: print one JSON object
{job key: SHA-256 of a seeded rollout} for a list of jobs, so that one subprocess covers many
envs (the per-process import cost dominates on a loaded machine).

usage: python tests/reliability/_determinism_probe.py JOBS_JSON_FILE

Each job is a dict with "key" and "kind":
  "env":   {"id", "kwargs", "seed", "steps"}: gym.make, actions from a generator seeded with
           the seed (uniform in the action space), reset(seed=seed);
  "vec":   {"id", "kwargs", "num_envs", "seed", "steps"}: gym.make_vec with the registry's
           vector entry point (the native batched env), reset(seed=seed);
  "agent": {"id", "kwargs", "agent", "seed", "steps"}: a registered agent (classical or
           built-in) acting on the single env;
  "zoo":   {"id", "kwargs", "agent", "episodes"}: the fixed-set evaluation
           (`baselines.sb3.train.evaluate_fixed_set`) of a learned zoo agent;
The hash covers observations, rewards, termination/truncation flags, the boolean and float
entries of `info`, and the full simulator state.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

import nonholonomic_envs  # noqa: E402,F401


def _flat(obs) -> np.ndarray:
    if isinstance(obs, dict):
        return np.concatenate([np.ravel(obs[k]) for k in sorted(obs)])
    return np.ravel(obs)


def _update(h, obs, r, term, trunc, info, state) -> None:
    h.update(np.ascontiguousarray(_flat(obs), dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(r, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(term, dtype=bool).tobytes() + np.ascontiguousarray(trunc, dtype=bool).tobytes())
    for k in sorted(info):
        v = info[k]
        if isinstance(v, (bool, float, int, np.bool_, np.floating, np.integer)):
            h.update(k.encode() + np.float64(v).tobytes())
        elif isinstance(v, np.ndarray) and v.dtype.kind in "biuf":
            h.update(k.encode() + np.ascontiguousarray(v, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(state, dtype=np.float64).tobytes())


def run_env(job: dict) -> str:
    env = gym.make(job["id"], **job["kwargs"])
    rng = np.random.default_rng(job["seed"])
    lo, hi = env.action_space.low.astype(float), env.action_space.high.astype(float)
    h = hashlib.sha256()
    obs, info = env.reset(seed=job["seed"])
    _update(h, obs, 0.0, False, False, info, env.unwrapped.state)
    for _ in range(job["steps"]):
        obs, r, term, trunc, info = env.step(rng.uniform(lo, hi).astype(np.float32))
        _update(h, obs, r, term, trunc, info, env.unwrapped.state)
        if term or trunc:
            obs, info = env.reset()
    return h.hexdigest()


def run_vec(job: dict) -> str:
    env = gym.make_vec(job["id"], num_envs=job["num_envs"], vectorization_mode="vector_entry_point", **job["kwargs"])
    rng = np.random.default_rng(job["seed"])
    space = env.action_space
    lo, hi = space.low.astype(float), space.high.astype(float)
    h = hashlib.sha256()
    obs, info = env.reset(seed=job["seed"])
    for _ in range(job["steps"]):
        obs, r, term, trunc, info = env.step(rng.uniform(lo, hi).astype(np.float32))
        state = getattr(env.unwrapped, "state", np.zeros(0))
        _update(h, obs, r, term, trunc, {k: v for k, v in info.items() if not k.startswith("_")}, state)
    env.close()
    return h.hexdigest()


def run_agent(job: dict) -> str:
    from baselines.agents import make_agent

    env = gym.make(job["id"], **job["kwargs"])
    agent = make_agent(job["agent"], env)
    h = hashlib.sha256()
    obs, info = env.reset(seed=job["seed"])
    start = True
    for _ in range(job["steps"]):
        batched = {k: v[None] for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)[None]
        a, _ = agent.predict(batched, episode_start=np.array([start]), deterministic=True)
        start = False
        obs, r, term, trunc, info = env.step(np.asarray(a)[0])
        _update(h, obs, r, term, trunc, info, env.unwrapped.state)
        if term or trunc:
            obs, info = env.reset()
            start = True
    return h.hexdigest()


def run_zoo(job: dict) -> str:
    """The fixed-set evaluation of a zoo model (the function that wrote its eval.json)."""
    import torch

    from baselines.agents import make_agent
    from baselines.sb3.train import evaluate_fixed_set

    torch.set_num_threads(1)
    agent = make_agent(job["agent"], gym.make(job["id"], **job["kwargs"]))
    result = evaluate_fixed_set(lambda obs: agent.predict(obs, deterministic=True)[0], job["id"], job["kwargs"], n_episodes=job["episodes"])
    return hashlib.sha256(json.dumps(result, sort_keys=True, default=float).encode()).hexdigest()


RUNNERS = {"env": run_env, "vec": run_vec, "agent": run_agent, "zoo": run_zoo}


def main() -> None:
    with open(sys.argv[1]) as f:
        jobs = json.load(f)
    out = {job["key"]: RUNNERS[job["kind"]](job) for job in jobs}
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
