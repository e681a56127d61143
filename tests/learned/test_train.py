"""Training: rl-zoo3 configs, smoke runs of every algorithm, resume, the learned-agent adapter."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")
pytest.importorskip("torch")

import nonholonomic_envs  # noqa: E402,F401
from baselines.sb3 import train as T  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CONFIGS = {"ppo": ROOT / "configs" / "ppo.yml", "sac": ROOT / "configs" / "sac.yml", "td3": ROOT / "configs" / "td3.yml"}
# rl-zoo3's own keys (rl_zoo3/exp_manager.py `_preprocess_hyperparams`), written out here
# rather than imported from the code under test
RL_ZOO3_KEYS = {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "env_wrapper", "noise_type", "noise_std",
                "frame_stack", "callback", "vec_env_wrapper", "monitor_kwargs"}


def _sb3_class(algo):
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


@pytest.mark.parametrize("algo", sorted(CONFIGS))
def test_config_files_use_only_zoo_keys_and_algorithm_arguments(algo):
    table = yaml.safe_load(CONFIGS[algo].read_text())
    assert table, f"{CONFIGS[algo]} is empty"
    params = set(inspect.signature(_sb3_class(algo).__init__).parameters) - {"self", "env"}
    registered = set(gym.registry)
    for env_id, hp in table.items():
        assert env_id in registered, f"{env_id} in {CONFIGS[algo].name} is not a registered env"
        bad = set(hp) - RL_ZOO3_KEYS - params
        assert not bad, f"{CONFIGS[algo].name}[{env_id}]: {sorted(bad)} are neither rl-zoo3 keys nor {algo} arguments"
        assert {"n_timesteps", "policy"} <= set(hp)
        T.check_hyperparams(algo, hp)
        prep = T.prepare(algo, hp, env_id)  # policy_kwargs parse, wrappers import
        T.make_wrapper(prep.wrappers)
        gym.make(env_id, **prep.env_kwargs).close()  # env_kwargs are valid
        if hp.get("replay_buffer_class") == "HerReplayBuffer":
            assert gym.spec(env_id).kwargs.get("goal_conditioned") or prep.env_kwargs.get("goal_conditioned")


def test_unknown_hyperparameter_rejected():
    with pytest.raises(ValueError, match="n_stepz"):
        T.check_hyperparams("ppo", {"n_timesteps": 10, "policy": "MlpPolicy", "n_stepz": 3})


def test_config_strings_are_not_evaluated_freely():
    with pytest.raises(ValueError, match="allowed"):
        T._safe_eval("__import__('os').system('true')", "policy_kwargs")
    assert T._safe_eval("dict(net_arch=[8, 8], activation_fn=nn.Tanh)", "policy_kwargs")["net_arch"] == [8, 8]


SMOKE = {
    "ppo": ("Unicycle-v0", {"n_envs": 2, "n_timesteps": 256, "policy": "MlpPolicy", "n_steps": 64, "batch_size": 64,
                            "n_epochs": 2, "policy_kwargs": "dict(net_arch=[16, 16])", "normalize": True,
                            "env_wrapper": ["baselines.sb3.wrappers.UnitActions",
                                            {"baselines.sb3.wrappers.ShapedReward": {"step_penalty": 0.05}}]}),
    "sac": ("Unicycle-v0", {"n_timesteps": 256, "policy": "MlpPolicy", "learning_starts": 64, "batch_size": 32,
                            "policy_kwargs": "dict(net_arch=[16, 16])", "env_wrapper": "baselines.sb3.wrappers.UnitActions"}),
    "td3": ("Unicycle-v0", {"n_timesteps": 256, "policy": "MlpPolicy", "learning_starts": 64, "batch_size": 32,
                            "noise_type": "normal", "noise_std": 0.1, "policy_kwargs": "dict(net_arch=[16, 16])"}),
    "her-sac": ("UnicycleGoal-v0", {"n_timesteps": 300, "policy": "MultiInputPolicy", "learning_starts": 100,
                                    "batch_size": 32, "policy_kwargs": "dict(net_arch=[16, 16])",
                                    "replay_buffer_kwargs": "dict(goal_selection_strategy='future', n_sampled_goal=2)",
                                    "env_wrapper": "baselines.sb3.wrappers.UnitActions",
                                    # HER samples only from finished episodes: short ones here
                                    "env_kwargs": {"max_episode_steps": 50}}),
}
# short episodes keep the evaluations of these smoke runs cheap
for _env_id, _hp in SMOKE.values():
    _hp.setdefault("env_kwargs", {"max_episode_steps": 50})


def _write_config(tmp_path, env_id, hp):
    p = tmp_path / "cfg.yml"
    p.write_text(yaml.safe_dump({env_id: hp}))
    return p


def _run(tmp_path, algo, **kw):
    env_id, hp = SMOKE[algo]
    cfg = _write_config(tmp_path, env_id, hp)
    return T.train(env_id, algo, config=cfg, seed=1, out=tmp_path / "run", eval_freq=128, n_eval_episodes=10,
                   n_final_eval_episodes=10, checkpoint_freq=128, progress_bar=False, **kw)


@pytest.mark.parametrize("algo", sorted(SMOKE))
def test_smoke_training_run(tmp_path, algo):
    res = _run(tmp_path, algo)
    out = res.out
    for f in ("model.zip", "config.yml", "summary.json", "eval_curve.png", "evaluations.npz", "final_eval.json"):
        assert (out / f).exists(), f
    assert any((out / "tb").rglob("events.out.tfevents*")), "no TensorBoard log"
    assert any((out / "checkpoints").glob("model_*_steps.zip"))
    s = json.loads((out / "summary.json").read_text())
    env_id, hp = SMOKE[algo]
    assert s["timesteps"] >= hp["n_timesteps"] and s["seed"] == 1 and s["algo"] == algo
    assert s["wall_time_s"] > 0 and 0.0 <= s["final_success_rate"] <= 1.0
    d = np.load(out / "evaluations.npz")
    assert len(d["timesteps"]) >= 2 and d["successes"].shape[1] == 10  # success rate logged on the 10-episode set
    # the saved config is itself a valid rl-zoo3 entry for the same algorithm
    saved = T.load_hyperparams(out / "config.yml", env_id)
    T.check_hyperparams(algo, saved)
    if hp.get("normalize"):
        assert (out / "vecnormalize.pkl").exists()
    if algo == "her-sac":
        assert saved.get("replay_buffer_class") == "HerReplayBuffer"


@pytest.mark.parametrize("vec", ["native", "dummy"])
def test_training_env_kind_recorded(tmp_path, vec):
    """train builds the native adapter by default and DummyVecEnv with vec="dummy" (PPO with
    VecNormalize and both training wrappers: the evaluation env mirrors the wrapper chain)."""
    res = _run(tmp_path, "ppo", vec=vec)
    assert res.summary["vec_env"] == {"native": "NativeVecEnv", "dummy": "DummyVecEnv"}[vec]
    assert res.summary["timesteps"] >= SMOKE["ppo"][1]["n_timesteps"]


def test_her_requires_goal_env(tmp_path):
    env_id, hp = SMOKE["sac"]
    cfg = _write_config(tmp_path, env_id, hp | {"replay_buffer_class": "HerReplayBuffer"})
    with pytest.raises(ValueError, match="goal-conditioned"):
        T.train(env_id, "sac", config=cfg, out=tmp_path / "r", progress_bar=False)


def test_resume_continues_step_count(tmp_path):
    """An interrupted run (stopped after its first checkpoint) resumes at that step count."""
    env_id, hp = SMOKE["sac"]
    cfg = _write_config(tmp_path, env_id, hp)
    out = tmp_path / "run"
    # the "interrupted" run: trained to 128 steps, checkpoint written at 128
    T.train(env_id, "sac", config=cfg, timesteps=128, out=out, eval_freq=64, n_eval_episodes=10,
            n_final_eval_episodes=10, checkpoint_freq=128, progress_bar=False)
    (out / "model.zip").unlink()  # as if the process had died before the end
    first_wall = json.loads((out / "progress.json").read_text())["segments"][0]["wall_time_s"]
    assert (out / "checkpoints" / "model_128_steps.zip").exists()
    assert (out / "checkpoints" / "model_replay_buffer_128_steps.pkl").exists()
    res = T.train(env_id, "sac", config=cfg, timesteps=256, out=out, resume=True, eval_freq=64, n_eval_episodes=10,
                  n_final_eval_episodes=10, checkpoint_freq=128, progress_bar=False)
    s = res.summary
    assert s["timesteps"] == 256
    assert [(g["start_steps"], g["end_steps"]) for g in s["segments"]] == [(0, 128), (128, 256)]
    assert s["segments"][0]["wall_time_s"] == first_wall and s["wall_time_s"] >= first_wall  # wall time adds up
    t = np.load(out / "evaluations.npz")["timesteps"]
    assert list(t) == [64, 128, 192, 256]  # the evaluation history continues too
    from stable_baselines3 import SAC

    assert SAC.load(out / "model.zip").num_timesteps == 256
    assert (out / "checkpoints" / "model_256_steps.zip").exists()


def test_finished_run_not_overwritten(tmp_path):
    _run(tmp_path, "td3")
    with pytest.raises(ValueError, match="resume"):
        _run(tmp_path, "td3")


def test_learned_agent_maps_back_to_physical_actions(tmp_path):
    from baselines.sb3.agent import LearnedAgent

    res = _run(tmp_path, "sac")
    agent = LearnedAgent.from_run(res.out, env_id="Unicycle-v0", algo="sac")
    env = gym.make("Unicycle-v0")
    obs = np.stack([env.reset(seed=s)[0] for s in range(7)])
    u, _ = agent.predict(obs)
    a, _ = agent.model.predict(obs, deterministic=True)  # the policy's own output, in [-1, 1]
    assert u.shape == (7, 2) and np.allclose(u, a * np.array([2.0, 4.0]), atol=1e-6)
    u1, _ = agent.predict(obs[0])
    assert u1.shape == (2,) and np.allclose(u1, u[0])


def test_fixed_evaluation_set_is_fixed():
    from baselines.agents import make_agent

    env = gym.make("Unicycle-v0")
    agent = make_agent("random", env)
    a = T.evaluate_fixed_set(lambda o: agent.predict(o)[0], "Unicycle-v0", n_episodes=5)
    agent = make_agent("random", env)
    b = T.evaluate_fixed_set(lambda o: agent.predict(o)[0], "Unicycle-v0", n_episodes=5)
    assert a["final_error"] == b["final_error"]
    # episode k starts from reset(seed=EVAL_SEED + k), independent of any training seed
    e = gym.make("Unicycle-v0")
    e.reset(seed=T.EVAL_SEED + 3)
    q3 = e.unwrapped.state.copy()
    zero = make_agent("zero", env)
    z = T.evaluate_fixed_set(lambda o: zero.predict(o)[0], "Unicycle-v0", n_episodes=4, terminate_on_success=False)
    assert np.isclose(z["final_error"][3], np.linalg.norm(q3))  # u = 0: the pose error never changes (goal = origin)


def test_cli_train_parses_and_runs(tmp_path):
    from baselines.cli import main

    env_id, hp = SMOKE["td3"]
    cfg = _write_config(tmp_path, env_id, hp)
    rc = main(["train", env_id, "--algo", "td3", "--config", str(cfg), "--timesteps", "128", "--out", str(tmp_path / "c"),
               "--env-kwargs", "clock=True", "--eval-freq", "64", "--eval-episodes", "10", "--final-eval-episodes", "10",
               "--no-progress-bar"])
    assert rc == 0
    s = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert s["env_kwargs"] == {"max_episode_steps": 50, "clock": True} and s["timesteps"] == 128
    assert main(["train", env_id, "--algo", "td3", "--config", str(tmp_path / "missing.yml")]) == 2


def test_cli_train_vec_dummy_then_resume(tmp_path):
    """`train --vec dummy`, interrupted after its first checkpoint, then `train --resume` to a
    longer run: the step count, the segments and the DummyVecEnv are recorded."""
    from stable_baselines3 import TD3

    from baselines.cli import main

    env_id, hp = SMOKE["td3"]
    cfg = _write_config(tmp_path, env_id, hp)
    out = tmp_path / "run"
    common = ["train", env_id, "--algo", "td3", "--config", str(cfg), "--out", str(out), "--vec", "dummy",
              "--eval-freq", "64", "--eval-episodes", "10", "--final-eval-episodes", "10", "--checkpoint-freq", "64",
              "--no-progress-bar"]
    assert main([*common, "--timesteps", "128"]) == 0
    assert json.loads((out / "summary.json").read_text())["vec_env"] == "DummyVecEnv"
    (out / "model.zip").unlink()  # as if the process had died after its last checkpoint
    assert main([*common, "--timesteps", "192", "--resume"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["timesteps"] == 192 and s["vec_env"] == "DummyVecEnv"
    assert [(g["start_steps"], g["end_steps"]) for g in s["segments"]] == [(0, 128), (128, 192)]
    assert TD3.load(out / "model.zip", device="cpu").num_timesteps == 192


def _require(module: str) -> None:
    """Skip unless `module` is installed, without importing it here: importing rl_zoo3 patches
    gymnasium's TimeLimit for the rest of the process (see below); the runs that need it are
    subprocesses."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        pytest.skip(f"{module} is not installed (the test extra has it)")


@pytest.fixture
def gymnasium_time_limit_restored():
    """Importing rl_zoo3 replaces gymnasium's TimeLimit process-wide (rl_zoo3.gym_patches: its
    PatchedTimeLimit adds info["TimeLimit.truncated"] to every `gym.make(..., max_episode_steps)`
    env); put gymnasium's back afterwards, so that later tests see the `gym.make` users get."""
    import gymnasium.envs.registration as registration
    import gymnasium.wrappers as wrappers
    import gymnasium.wrappers.common as common

    missing = object()
    saved = [(m, m.__dict__.get("TimeLimit", missing)) for m in (wrappers, common, registration)]
    yield
    for module, value in saved:
        if value is missing:
            module.__dict__.pop("TimeLimit", None)
        else:
            module.TimeLimit = value


def test_rl_zoo3_parses_our_wrappers(gymnasium_time_limit_restored):
    """Fast variant: rl-zoo3's own env_wrapper parser resolves every config's wrappers."""
    pytest.importorskip("rl_zoo3")
    from rl_zoo3.utils import get_wrapper_class

    for path in CONFIGS.values():
        for env_id, hp in yaml.safe_load(path.read_text()).items():
            if "env_wrapper" in hp:
                wrap = get_wrapper_class(dict(hp))
                env = wrap(gym.make(env_id, **hp.get("env_kwargs", {})))
                env.reset(seed=0)
                env.step(env.action_space.sample())


@pytest.mark.slow
def test_rl_zoo3_runs_our_config(tmp_path):
    _require("rl_zoo3")
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env", "Unicycle-v0", "--gym-packages",
           "nonholonomic_envs", "--conf-file", str(ROOT / "configs" / "sac.yml"), "-n", "300", "-f", str(tmp_path),
           "--eval-freq", "-1", "--hyperparams", "learning_starts:100", "--seed", "0"]
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert list(tmp_path.rglob("Unicycle-v0.zip")), "rl-zoo3 saved no model"


_RL_ZOO3_TRAIN_AND_ENJOY = """
import sys
from rl_zoo3.train import train
from rl_zoo3.enjoy import enjoy

conf, folder = sys.argv[1], sys.argv[2]
common = ["--algo", "ppo", "--env", "Unicycle-v0", "--gym-packages", "nonholonomic_envs", "--num-threads", "1"]
sys.argv = ["rl_zoo3.train", *common, "--conf-file", conf, "-n", "256", "-f", folder, "--eval-freq", "-1",
            "--seed", "0", "--env-kwargs", "max_episode_steps:50",
            "--hyperparams", "n_envs:2", "n_steps:64", "batch_size:64", "n_epochs:1"]
train()
print("ENJOY", flush=True)
sys.argv = ["rl_zoo3.enjoy", *common, "-f", folder, "--exp-id", "1", "-n", "150", "--no-render", "--deterministic"]
enjoy()
"""


def test_rl_zoo3_train_and_enjoy(tmp_path):
    """The documented `python -m rl_zoo3.train ... --conf-file configs/ppo.yml`, then
    `python -m rl_zoo3.enjoy` on the model it saved (256 steps; the entry points those module
    commands call, in one interpreter to pay rl-zoo3's import once). In a subprocess: importing
    rl_zoo3 patches gymnasium's TimeLimit process-wide. The first episode's return printed by
    enjoy is recomputed here, without rl-zoo3, from the saved model on the config's wrappers."""
    _require("rl_zoo3")
    _require("requests")  # rl_zoo3.enjoy imports huggingface_sb3, which needs it
    import re

    from stable_baselines3 import PPO

    from baselines.sb3.wrappers import ShapedReward, UnitActions

    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""),
           "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    r = subprocess.run([sys.executable, "-c", _RL_ZOO3_TRAIN_AND_ENJOY, str(ROOT / "configs" / "ppo.yml"), str(tmp_path)],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    run = tmp_path / "ppo" / "Unicycle-v0_1"
    # rl-zoo3 writes its hyperparameters as a python OrderedDict tag (our own temporary file)
    saved = dict(yaml.load((run / "Unicycle-v0" / "config.yml").read_text(), Loader=yaml.UnsafeLoader))
    assert saved["n_steps"] == 64 and saved["n_envs"] == 2 and saved["policy_kwargs"] == "dict(net_arch=[64, 64], log_std_init=-0.5)"
    enjoyed = r.stdout.split("ENJOY", 1)[1]
    returns = [float(x) for x in re.findall(r"Episode Reward: (-?[0-9.]+)", enjoyed)]
    lengths = [int(x) for x in re.findall(r"Episode Length (\d+)", enjoyed)]
    assert len(returns) >= 2 and all(0 < n <= 50 for n in lengths) and sum(lengths) <= 150, enjoyed
    assert "Success rate:" in enjoyed  # our info["is_success"] reached rl-zoo3 at every episode end

    model = PPO.load(run / "Unicycle-v0.zip", device="cpu")
    assert model.num_timesteps == 256
    # enjoy's test env, rebuilt without rl-zoo3: the config's env wrappers around the env with
    # the command's env kwargs, in one seeded DummyVecEnv, under the config's vec_env_wrapper
    # (rl_zoo3.enjoy applies it to its test env too: the curriculum's first-stage starts)
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.sb3.curriculum import VecStartCurriculum

    wrappers = [w if isinstance(w, dict) else {w: {}} for w in saved["env_wrapper"]]
    assert [next(iter(w)) for w in wrappers] == ["baselines.sb3.wrappers.UnitActions", "baselines.sb3.wrappers.ShapedReward"]
    shaping = wrappers[1]["baselines.sb3.wrappers.ShapedReward"]
    (vec_wrapper,) = saved["vec_env_wrapper"]
    curriculum = dict(vec_wrapper["baselines.sb3.curriculum.VecStartCurriculum"])
    venv = DummyVecEnv([lambda: ShapedReward(UnitActions(gym.make("Unicycle-v0", max_episode_steps=50)), **shaping)])
    venv.seed(0)
    venv = VecStartCurriculum(venv, **curriculum, verbose=0)
    obs = venv.reset()
    total, done = 0.0, False
    while not done:
        obs, rew, dones, _ = venv.step(model.predict(obs, deterministic=True)[0])
        total, done = total + float(rew[0]), bool(dones[0])
    assert abs(total - returns[0]) <= 0.006, (total, returns[0])
