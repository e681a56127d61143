"""The training recipes: TQC (sb3-contrib) and large-batch PPO through the native adapter.

Smoke runs of a few thousand steps each (seconds), through `baselines.sb3.train.train`, the
backend of `nonholonomic-envs train`; and the recipe configs' keys.
"""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
sb3_contrib = pytest.importorskip("sb3_contrib")

import nonholonomic_envs  # noqa: E402,F401
from baselines.sb3 import train as T  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
# rl-zoo3's own keys (rl_zoo3/exp_manager.py `_preprocess_hyperparams`), written out here
RL_ZOO3_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "env_wrapper", "noise_type", "noise_std",
                "frame_stack", "callback", "vec_env_wrapper", "monitor_kwargs"}

SMOKE = {
    "tqc": {"n_envs": 16, "n_timesteps": 2000, "policy": "MlpPolicy", "learning_starts": 400, "batch_size": 64,
            "train_freq": 1, "gradient_steps": 2, "policy_kwargs": "dict(net_arch=[16, 16], n_quantiles=5)",
            "env_kwargs": {"max_episode_steps": 50},
            "env_wrapper": ["baselines.sb3.wrappers.UnitActions",
                            {"baselines.sb3.wrappers.PotentialShaping": {"gamma": 0.99}}]},
    "ppo": {"n_envs": 128, "n_timesteps": 4096, "policy": "MlpPolicy", "n_steps": 16, "batch_size": 1024, "n_epochs": 1,
            "policy_kwargs": "dict(net_arch=[16, 16])", "env_kwargs": {"max_episode_steps": 50},
            "env_wrapper": ["baselines.sb3.wrappers.UnitActions"],
            "vec_env_wrapper": [{"baselines.sb3.curriculum.VecStartCurriculum": {"stages": [[0.5, 0.5], [1.0, 1.0]]}}]},
}


@pytest.mark.parametrize("algo", sorted(SMOKE))
def test_recipe_smoke_run_native(tmp_path, algo):
    hp = SMOKE[algo]
    cfg = tmp_path / "cfg.yml"
    cfg.write_text(yaml.safe_dump({"Unicycle-v0": hp}))
    res = T.train("Unicycle-v0", algo, config=cfg, seed=2, out=tmp_path / "run", eval_freq=2000, n_eval_episodes=10,
                  n_final_eval_episodes=10, checkpoint_freq=4096, progress_bar=False)
    s = json.loads((res.out / "summary.json").read_text())
    assert s["algo"] == algo and s["timesteps"] >= hp["n_timesteps"] and s["vec_env"] == "NativeVecEnv"
    assert 0.0 <= s["final_success_rate"] <= 1.0 and s["final_success_rate_stochastic"] is not None
    model = T._algo_class(algo).load(res.out / "model.zip", device="cpu")
    assert model.n_envs == hp["n_envs"]
    if algo == "tqc":
        assert isinstance(model, sb3_contrib.TQC) and model.gradient_steps == 2


def test_tqc_config_uses_only_zoo_keys_and_tqc_arguments():
    path = ROOT / "configs" / "tqc.yml"
    table = yaml.safe_load(path.read_text())
    params = set(inspect.signature(sb3_contrib.TQC.__init__).parameters) - {"self", "env"}
    for env_id, hp in table.items():
        assert env_id in gym.registry
        assert not set(hp) - RL_ZOO3_KEYS - params, sorted(set(hp) - RL_ZOO3_KEYS - params)
        prep = T.prepare("tqc", hp, env_id)
        T.make_wrapper(prep.wrappers)


@pytest.mark.parametrize("algo", ["ppo", "sac", "tqc"])
def test_vec_env_wrappers_of_the_configs_build(algo):
    """Every config entry's training env builds, curriculum included, and steps."""
    for env_id, hp in yaml.safe_load((ROOT / "configs" / f"{algo}.yml").read_text()).items():
        prep = T.prepare(algo, hp, env_id)
        if not prep.vec_wrappers or gym.spec(env_id).kwargs.get("goal_conditioned"):
            continue
        venv = T.make_train_env(env_id, 4, 0, prep.env_kwargs, prep.wrappers, vec_wrappers=prep.vec_wrappers)
        venv.reset()
        venv.step(np.zeros((4,) + venv.action_space.shape, dtype=np.float32))
        venv.close()


def test_tqc_is_a_learned_zoo_algorithm():
    from baselines.sb3 import zoo

    assert "tqc" in zoo.LEARNED_ALGOS
    from baselines.agents import agent_names

    assert {"tqc", "tqc-stochastic"} <= set(agent_names())


def test_cli_accepts_tqc():
    from baselines.cli.train import ALGOS

    assert "tqc" in ALGOS and set(T.ALGOS) == set(ALGOS)
