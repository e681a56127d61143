"""Shared check for the agent tests: batched predict equals per-env predict."""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from baselines.agents import make_agent


def check_batched_equals_single(name: str, envs: Sequence, first_obs: Sequence[np.ndarray], reset_env: Callable,
                                steps: int = 40, reset_step: int = 15, atol: float = 1e-6) -> None:
    """Run agent `name` on all envs at once (env 1 is reset by `reset_env(env)` at `reset_step`,
    so per-env state must reset on `episode_start`), then replay each env's observation stream
    through a fresh agent one env at a time: the actions must agree."""
    agent = make_agent(name, envs[0])
    obs = np.stack(first_obs)
    start = np.ones(len(envs), dtype=bool)
    log = []
    for k in range(steps):
        if k == reset_step:
            obs[1] = reset_env(envs[1])
            start[1] = True
        a, _ = agent.predict(obs, episode_start=start)
        log.append((obs.copy(), start.copy(), a.copy()))
        start[:] = False
        for i, e in enumerate(envs):
            obs[i] = e.step(a[i])[0]
    for i in range(len(envs)):
        single = make_agent(name, envs[0])
        for o, s, a in log:
            b, _ = single.predict(o[i][None], episode_start=s[i][None])
            assert np.allclose(b[0], a[i], atol=atol), (name, i)
