"""Kinematic unicycle laws lifted by backstepping (section 7.6) in the order-2 and dynamic envs."""

import math

import gymnasium as gym
import numpy as np
import pytest

import nonholonomic_envs  # noqa: F401
from baselines.agents import make_agent

TOL = {"polar+lift": 1e-5, "canudas+lift": 1e-5, "hybrid+lift": 4e-3}


@pytest.mark.parametrize("env_id,kw", [("Unicycle-v0", {"order": 2}), ("UnicycleDynamic-v0", {})])
@pytest.mark.parametrize("name", list(TOL))
def test_lifted_agents_reach_the_goal(env_id, kw, name):
    envs = [gym.make(env_id, terminate_on_success=False, max_episode_steps=10**6, **kw) for _ in range(3)]
    agent = make_agent(name, envs[0])
    starts = [(-1.0, 3.0, math.pi / 3), (1.0, 3.0, math.pi / 3), (1.5, -1.0, 2.5)]
    obs = np.stack([e.reset(options={"state": q})[0] for e, q in zip(envs, starts)])
    start = np.ones(3, dtype=bool)
    for _ in range(600):
        a, _ = agent.predict(obs, episode_start=start)
        start[:] = False
        for i, e in enumerate(envs):
            obs[i], _, term, _, info = e.step(a[i])
            assert not term
    errs = [e.unwrapped.task.error_norm(e.unwrapped.task.error(e.unwrapped.q, e.unwrapped.goal)) for e in envs]
    assert max(errs) < TOL[name], errs


def test_lift_applies_only_at_order_2_and_runs_in_evaluate_policy():
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    with pytest.raises(ValueError, match="does not apply"):
        make_agent("polar+lift", gym.make("Unicycle-v0"))
    env = Monitor(gym.make("UnicycleDynamic-v0"))
    env.reset(seed=0)
    rewards, lengths = evaluate_policy(make_agent("polar+lift", env), env, n_eval_episodes=2, return_episode_rewards=True)
    assert np.all(np.isfinite(rewards)) and len(lengths) == 2
