"""A trained SB3 policy behind the common agent interface (`baselines.agents.Agent`).

`LearnedAgent.predict(observation, state=None, episode_start=None, deterministic=True)`
takes the bare env's observations (batched (B, obs_dim), a single (obs_dim,), or a Dict of
such arrays for goal-conditioned envs), applies the VecNormalize observation statistics the
policy was trained with (if any), and returns *physical* inputs in [-u_max, u_max]: the
`UnitActions` rescaling used in training is undone here, so the agent drives the
registered env directly, like any classical agent. With deterministic=False the action is a
draw from the policy's distribution (PPO: Gaussian clipped to the bounds; SAC: squashed
Gaussian), from the agent's own generator seeded with `seed` (reset by `reset()`).
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from baselines.agents import Agent, EnvConstants
from baselines.sb3.wrappers import INFERENCE_NEUTRAL, unit_to_physical

__all__ = ["LearnedAgent"]

_UNIT = "baselines.sb3.wrappers.UnitActions"


class LearnedAgent(Agent):
    """An SB3 model + its observation normalization + its action scaling."""

    kind = "learned"

    def __init__(self, constants: EnvConstants, model: Any, *, unit_actions: bool, obs_rms: Any = None,
                 clip_obs: float = 10.0, epsilon: float = 1e-8, name: str = "learned", source: str = "",
                 seed: int = 0, stochastic: bool = False) -> None:
        super().__init__(constants)
        self.model = model
        self.unit_actions = unit_actions
        self.obs_rms = obs_rms
        self.clip_obs = clip_obs
        self.epsilon = epsilon
        self.name = name
        self.source = source
        self.seed = seed
        #: always sample (the "<algo>-stochastic" zoo agents), whatever `deterministic` says
        self.stochastic = stochastic
        self.rng = np.random.default_rng(seed)

    # ----- construction ----------------------------------------------------------------
    @staticmethod
    def read_config(config_file: Path, env_id: str) -> dict[str, Any]:
        with open(config_file) as f:
            table = yaml.safe_load(f)
        if env_id not in table:
            raise ValueError(f"{config_file} has no entry for {env_id!r} (it has {sorted(table)})")
        return table[env_id]

    @classmethod
    def from_files(cls, model_file: Path, config_file: Path, vecnormalize_file: Path | None, *, env_id: str, algo: str,
                   constants: EnvConstants | None = None, name: str | None = None) -> "LearnedAgent":
        """Load a trained model. The caller is responsible for having verified the files
        (an SB3 zip and a VecNormalize pickle can run code when loaded; see `zoo.py`)."""
        from baselines.sb3.train import _algo_class, wrapper_specs

        hp = cls.read_config(Path(config_file), env_id)
        names = [n for n, _ in wrapper_specs(hp.get("env_wrapper"))]
        unknown = [n for n in names if n not in INFERENCE_NEUTRAL]
        if unknown:
            raise ValueError(f"cannot run a policy trained under wrapper(s) {unknown} on the bare env")
        # inference only: no replay buffer (HER's would need the training env)
        custom = {"buffer_size": 1}
        if hp.get("replay_buffer_class") is not None:
            from stable_baselines3.common.buffers import DictReplayBuffer

            custom |= {"replay_buffer_class": DictReplayBuffer, "replay_buffer_kwargs": {}}
        model = _algo_class(algo).load(str(model_file), device="cpu", custom_objects=custom)
        obs_rms, clip_obs, eps = None, 10.0, 1e-8
        if vecnormalize_file is not None:
            with open(vecnormalize_file, "rb") as f:
                vn = pickle.load(f)
            if vn.norm_obs:
                obs_rms, clip_obs, eps = vn.obs_rms, float(vn.clip_obs), float(vn.epsilon)
        if constants is None:
            import gymnasium as gym

            import nonholonomic_envs  # noqa: F401
            from baselines.agents import constants_of

            env = gym.make(env_id, **dict(hp.get("env_kwargs") or {}))
            constants = constants_of(env)
            env.close()
        agent = cls(constants, model, unit_actions=_UNIT in names, obs_rms=obs_rms, clip_obs=clip_obs, epsilon=eps,
                    name=name or algo, source=str(model_file))
        agent._files = tuple(Path(f) for f in (model_file, config_file, vecnormalize_file) if f is not None)
        return agent

    def fingerprint(self) -> str:
        """SHA-256 of the files the policy was loaded from (model, config, VecNormalize), so a
        retrained model is a new agent version (the leaderboard recomputes its cells)."""
        import hashlib

        h = hashlib.sha256()
        for f in getattr(self, "_files", ()):
            h.update(f.name.encode())
            h.update(f.read_bytes())
        return h.hexdigest()

    @classmethod
    def from_run(cls, run_dir: Path, *, env_id: str, algo: str) -> "LearnedAgent":
        """Load the final model of a training run directory (files written by this process)."""
        run_dir = Path(run_dir)
        vn = run_dir / "vecnormalize.pkl"
        return cls.from_files(run_dir / "model.zip", run_dir / "config.yml", vn if vn.exists() else None,
                              env_id=env_id, algo=algo)

    # ----- interface -------------------------------------------------------------------------
    def _normalize(self, obs: Any) -> Any:
        if self.obs_rms is None:
            return obs
        if isinstance(obs, dict):
            return {k: self._norm1(v, self.obs_rms[k]) if k in self.obs_rms else v for k, v in obs.items()}
        return self._norm1(obs, self.obs_rms)

    def _norm1(self, x: np.ndarray, rms: Any) -> np.ndarray:
        return np.clip((x - rms.mean) / np.sqrt(rms.var + self.epsilon), -self.clip_obs, self.clip_obs).astype(np.float32)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        if isinstance(observation, dict):
            obs = {k: np.asarray(v, dtype=np.float32) for k, v in observation.items()}
            single = obs["observation"].ndim == 1
            if single:
                obs = {k: v[None] for k, v in obs.items()}
        else:
            obs = np.asarray(observation, dtype=np.float32)
            single = obs.ndim == 1
            if single:
                obs = obs[None]
        obs = self._normalize(obs)
        if deterministic and not self.stochastic:
            a, _ = self.model.predict(obs, deterministic=True)
        else:
            a = self._sample(obs)
        a = np.asarray(a, dtype=float).reshape(-1, self.constants.m)
        um = self.constants.u_max
        u = unit_to_physical(a, -um, um) if self.unit_actions else np.clip(a, -um, um)
        u = u.astype(np.float32)
        return (u[0] if single else u), state

    def _sample(self, obs: Any) -> np.ndarray:
        """A draw from the policy's action distribution with the agent's own seeded generator
        (SB3's own sampling uses torch's global RNG; this keeps evaluations reproducible)."""
        import torch

        policy = self.model.policy
        obs_t, _ = policy.obs_to_tensor(obs)
        with torch.no_grad():
            if hasattr(policy, "get_distribution"):  # PPO: Gaussian, clipped to the bounds
                d = policy.get_distribution(obs_t).distribution
                mean, std = d.mean.numpy(), d.stddev.numpy()
                return np.clip(mean + std * self.rng.standard_normal(mean.shape), -1.0, 1.0)
            if hasattr(policy, "actor") and hasattr(policy.actor, "get_action_dist_params"):  # SAC: squashed Gaussian
                mean, log_std, _ = policy.actor.get_action_dist_params(obs_t)
                mean, std = mean.numpy(), np.exp(log_std.numpy())
                return np.tanh(mean + std * self.rng.standard_normal(mean.shape))
        raise ValueError(f"{type(self.model).__name__} has a deterministic policy; use deterministic=True")

    def reset(self) -> None:
        super().reset()
        self.rng = np.random.default_rng(self.seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.predict(obs)[0]
