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


def test_zoomed_features_are_saved_and_loaded(tmp_path):
    """A clone with zoomed error features: its extra inputs are tanh((o - o0) / s) of the
    encoded error (o0 the observation at zero error), computed here by hand, and the loaded
    agent acts as the trained network does."""
    import torch

    rec = D.train_dagger("Unicycle-v0", "polar", "zoom-smoke", iterations=0, episodes=3, steps=40, zoom=(0.05, 0.5),
                         models_dir=tmp_path, log=lambda s: None)
    assert rec["zoom"] == {"origin": [0.0, 0.0, 1.0, 0.0], "scales": [0.05, 0.5]} and "--zoom 0.05 0.5" in rec["command"]
    env = gym.make("Unicycle-v0")
    agent = O.load_model(tmp_path / "Unicycle-v0/zoom-smoke", constants_of(env), "zoom-smoke", tmp_path)
    obs = np.stack([env.reset(seed=s)[0] for s in range(6)])
    x = torch.as_tensor(((obs - agent.obs_mean) / agent.obs_std).astype(np.float32))
    feats = agent.net[0](x).numpy()
    d = obs[:, :4] - np.array([0.0, 0.0, 1.0, 0.0], dtype=np.float32)
    np.testing.assert_allclose(feats, np.concatenate([x.numpy(), np.tanh(d / 0.05), np.tanh(d / 0.5)], axis=1), rtol=1e-5, atol=1e-6)
    with torch.no_grad():
        expected = agent.net(x).numpy() * env.unwrapped.u_max
    np.testing.assert_allclose(agent.predict(obs)[0], expected, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="zoom"):
        D.train_dagger("Unicycle-v0", "polar", "x", iterations=0, episodes=1, steps=1, zoom=(0.0,))


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="iterations"):
        D.train_dagger("Unicycle-v0", "polar", "x", iterations=-1)
    with pytest.raises(ValueError, match="horizon"):
        D.train_dagger("Unicycle-v0", "polar", "x", iterations=0, episodes=1, steps=1, horizon=0)
    with pytest.raises(ValueError, match="does not apply"):
        D.train_dagger("Unicycle-v0", "exponential", "x", iterations=0, episodes=1, steps=1)
