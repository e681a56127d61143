"""DAgger (`baselines.datasets.dagger`): the rollouts' labels and a short training end to end."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

import nonholonomic_envs  # noqa: F401
from baselines.agents import Agent, constants_of, make_agent
from baselines.datasets import dagger as D
from baselines.datasets import offline as O
from baselines.datasets.collect import record


def test_expert_driven_rollouts_are_the_experts_recorded_episodes():
    """Driven by the expert itself, the rollouts are the expert's episodes as `collect.record`
    records them (same seeds, same horizon, episodes to the horizon)."""
    kw = {"terminate_on_success": False}
    expert = make_agent("polar", gym.make("Unicycle-v0", **kw).unwrapped)
    d = D.rollouts("Unicycle-v0", {}, expert, None, 3, 500, 40)
    rec = record("Unicycle-v0", "polar", 3, seed=500, env_kwargs=kw)
    obs = np.concatenate([np.asarray(o[:40], dtype=np.float32) for o in rec.observations])
    act = np.concatenate([np.asarray(a[:40], dtype=np.float32) for a in rec.actions])
    assert d["dropped"] == 0 and d["obs"].shape == (120, 4)
    # rollouts() stacks step by step (all rows of step k, then step k + 1): reorder per episode
    order = np.arange(120).reshape(40, 3).T.ravel()
    np.testing.assert_array_equal(d["obs"][order], obs)
    np.testing.assert_array_equal(d["action"][order], act)


class _Zero(Agent):
    kind = "learned"

    def act(self, obs):
        return np.zeros((obs.shape[0], 2))


class _NanOnRowZero(Agent):
    kind = "classical"

    def act(self, obs):
        u = np.full((obs.shape[0], 2), 0.5)
        u[0] = np.nan
        return u


def test_learner_drives_and_non_finite_labels_are_dropped():
    env = gym.make("Unicycle-v0").unwrapped
    c = constants_of(env)
    d = D.rollouts("Unicycle-v0", {}, _NanOnRowZero(c), _Zero(c), 4, 7, 10)
    # the zero learner holds every row at its start: each row's observation never changes
    starts = np.stack([gym.make("Unicycle-v0").reset(seed=7 + k)[0] for k in range(4)])
    assert d["dropped"] == 10 and d["obs"].shape == (30, 4)
    np.testing.assert_array_equal(d["obs"], np.tile(starts[1:], (10, 1)))
    assert np.all(d["action"] == 0.5) and d["success_rate"] == 0.0


def test_short_training_saves_a_verified_agent(tmp_path):
    rec = D.train_dagger("Unicycle-v0", "polar", "dagger-smoke", iterations=1, episodes=4, steps=60, models_dir=tmp_path,
                         log=lambda s: None)
    hist = rec["train"]["history"]
    assert [h["iteration"] for h in hist] == [0, 1] and hist[0]["driver"] == "expert" and hist[1]["driver"] == "learner"
    assert hist[1]["data"] == hist[0]["labels"] + hist[1]["labels"]
    assert 0.0 <= rec["eval"]["success_rate"] <= 1.0 and len(rec["eval"]["success"]) == 100
    manifest = json.loads((tmp_path / "MANIFEST.json").read_text())
    assert [(m["name"], m["algo"]) for m in manifest["models"]] == [("dagger-smoke", "dagger")]
    env = gym.make("Unicycle-v0")
    agent = O.load_model(tmp_path / "Unicycle-v0/dagger-smoke", constants_of(env), "dagger-smoke", tmp_path)
    obs = np.stack([env.reset(seed=s)[0] for s in range(5)])
    u, _ = agent.predict(obs)
    assert u.shape == (5, 2) and np.all(np.isfinite(u)) and np.all(np.abs(u) <= env.unwrapped.u_max + 1e-6)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="iterations"):
        D.train_dagger("Unicycle-v0", "polar", "x", iterations=-1)
    with pytest.raises(ValueError, match="horizon"):
        D.train_dagger("Unicycle-v0", "polar", "x", iterations=0, episodes=1, steps=1, horizon=0)
    with pytest.raises(ValueError, match="does not apply"):
        D.train_dagger("Unicycle-v0", "exponential", "x", iterations=0, episodes=1, steps=1)
