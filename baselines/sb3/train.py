"""Train a Stable-Baselines3 agent on a registered env from an rl-zoo3-format config.

Backend of `nonholonomic-envs train ENV_ID --algo {ppo,sac,td3,her-sac}`.

Configs (`configs/<algo>.yml`) are rl-zoo3 hyperparameter files keyed by env ID, so the same
files drive `python -m rl_zoo3.train --algo sac --env Unicycle-v0 --gym-packages
nonholonomic_envs --conf-file configs/sac.yml`. Keys are either rl-zoo3's own
(`ZOO_KEYS`: n_envs, n_timesteps, policy, normalize, env_kwargs, env_wrapper, noise_type,
noise_std, ...) or keyword arguments of the SB3 algorithm; `check_hyperparams` refuses
anything else. `her-sac` is SAC with `HerReplayBuffer` (rl-zoo3 has no separate HER algo:
its HER entries are SAC entries with `replay_buffer_class: HerReplayBuffer`); it reads
`configs/sac.yml` and needs a goal-conditioned env (a `...Goal-v0` ID, or any ID with
goal_conditioned=True, which is then added).

Training env (`--vec`, `make_train_env`): by default the SB3 adapter over the native vector
env (`baselines.sb3.vec_adapter.NativeVecEnv`: one batched numpy env, one process), with each
config wrapper replaced by its batched twin (`baselines.sb3.vec_wrappers`); `--vec dummy` is
SB3's DummyVecEnv over `gym.make` copies with the per-env wrappers, what rl-zoo3 builds. Both
give the same transitions for the same seeds (tests/learned/test_sb3_vec_wrappers.py). Goal-conditioned
(Dict-observation) envs train natively too: HER relabels through the adapter's
`env_method("compute_reward", ...)`, the prototype's batched `compute_reward`, which returns the
rewards the single envs give (tests/learned/test_sb3_adapter.py: HER's call through this chain vs
DummyVecEnv, and SAC+HER steps identical through either).

A run directory (`--out`, default `runs/<algo>/<env_id>_s<seed>`) receives
    model.zip, vecnormalize.pkl (if normalize), config.yml (the effective hyperparameters,
    itself a valid rl-zoo3 config), evaluations.npz + eval_curve.png (EvalCallback on the
    fixed evaluation set), checkpoints/ (model, replay buffer, VecNormalize every
    checkpoint_freq steps), tb/ (TensorBoard), summary.json (steps, wall time, seed, final
    success rate on the fixed set, the command).

The evaluation set is fixed: evaluation episode k resets with seed EVAL_SEED + k, whatever
the training seed, so success rates of different runs and algorithms are comparable.
The final evaluation runs the saved model through the agent interface (physical actions, bare
env) on 100 fixed episodes, with the deterministic policy (the mean action; what
EvalCallback uses) and with the stochastic one (a seeded draw from the policy's
distribution). `--resume` continues from the newest checkpoint; the step count (and the evaluation
history) continues where it stopped.
"""

from __future__ import annotations

import ast
import copy
import importlib
import inspect
import json
import platform
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import gymnasium as gym
import numpy as np
import yaml

__all__ = [
    "ALGOS", "ZOO_KEYS", "EVAL_SEED", "CONFIG_DIR", "load_hyperparams", "check_hyperparams", "train",
    "make_wrapper", "make_train_env", "make_eval_env", "VEC_KINDS", "evaluate_fixed_set", "eval_seeds", "TrainResult",
]

ALGOS = ("ppo", "sac", "td3", "her-sac", "tqc")
#: Keys rl-zoo3 consumes itself (everything else goes to the algorithm's constructor).
ZOO_KEYS = frozenset(
    {"n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "env_wrapper", "noise_type", "noise_std",
     "frame_stack", "callback", "vec_env_wrapper", "monitor_kwargs"}
)
#: rl-zoo3 keys this runner does not implement (refused with a clear error).
UNSUPPORTED_ZOO_KEYS = frozenset({"frame_stack", "callback", "monitor_kwargs"})
EVAL_SEED = 1_000_000
CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs"


def _algo_class(algo: str):
    from stable_baselines3 import PPO, SAC, TD3

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    if algo == "tqc":  # sb3-contrib's TQC, what rl-zoo3 uses for goal-conditioned parking
        try:
            from sb3_contrib import TQC
        except ImportError as exc:  # pragma: no cover - depends on the installed extras
            raise ValueError(f"algo 'tqc' needs sb3-contrib: pip install sb3-contrib ({exc})") from exc
        return TQC
    return {"ppo": PPO, "sac": SAC, "td3": TD3, "her-sac": SAC}[algo]


def config_path(algo: str) -> Path:
    return CONFIG_DIR / f"{'sac' if algo == 'her-sac' else algo}.yml"


def load_hyperparams(path: str | Path, env_id: str) -> dict[str, Any]:
    """The hyperparameters for env_id in an rl-zoo3 YAML file (or its `default` entry)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file {path} does not exist")
    with open(path) as f:
        table = yaml.safe_load(f) or {}
    if not isinstance(table, dict):
        raise ValueError(f"config file {path} must map env IDs to hyperparameters")
    if env_id in table:
        return copy.deepcopy(table[env_id])
    if "default" in table:
        return copy.deepcopy(table["default"])
    raise ValueError(f"no hyperparameters for {env_id!r} in {path}; it has {sorted(table)}")


def check_hyperparams(algo: str, hp: dict[str, Any]) -> None:
    """Every key is an rl-zoo3 key or a keyword of the SB3 algorithm (else ValueError)."""
    cls = _algo_class(algo)
    params = set(inspect.signature(cls.__init__).parameters) - {"self", "env"}
    bad = sorted(k for k in hp if k not in ZOO_KEYS and k not in params)
    if bad:
        raise ValueError(f"unknown hyperparameter(s) {bad} for {cls.__name__}; allowed: rl-zoo3 keys {sorted(ZOO_KEYS)} "
                         f"and {cls.__name__} arguments {sorted(params)}")
    if "n_timesteps" not in hp:
        raise ValueError("hyperparameters must set n_timesteps")
    if "policy" not in hp:
        raise ValueError("hyperparameters must set policy")


# ----- parsing of rl-zoo3 values ---------------------------------------------------------
def _safe_eval(text: str, what: str) -> Any:
    """Evaluate an rl-zoo3 Python-literal string ("dict(net_arch=[64, 64])") without builtins.

    Only dict(...) calls, literals and a few names (nn activations, HerReplayBuffer) are
    allowed, unlike rl-zoo3's plain eval.
    """
    import torch.nn as nn
    from stable_baselines3 import HerReplayBuffer

    from baselines.sb3.features import GoalFrameExtractor

    names = {"dict": dict, "nn": nn, "HerReplayBuffer": HerReplayBuffer, "GoalFrameExtractor": GoalFrameExtractor,
             "True": True, "False": False, "None": None}
    tree = ast.parse(text, mode="eval")
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id not in names:
            raise ValueError(f"{what}: name {node.id!r} is not allowed in {text!r}")
        if isinstance(node, ast.Attribute) and not (isinstance(node.value, ast.Name) and node.value.id == "nn"):
            raise ValueError(f"{what}: attribute access is not allowed in {text!r}")
        if isinstance(node, ast.Call) and not (isinstance(node.func, ast.Name) and node.func.id == "dict"):
            raise ValueError(f"{what}: only dict(...) calls are allowed in {text!r}")
    return eval(compile(tree, "<config>", "eval"), {"__builtins__": {}}, names)  # noqa: S307 - validated above


def _schedule(value: Any) -> Any:
    """rl-zoo3 schedule strings: "lin_0.001" = linear decay from 0.001 to 0."""
    if isinstance(value, str):
        kind, _, v = value.partition("_")
        if kind != "lin":
            raise ValueError(f"schedule must be 'lin_<value>', got {value!r}")
        v0 = float(v)
        return lambda progress_remaining: progress_remaining * v0
    return value


def _import(name: str) -> Any:
    module, _, attr = name.rpartition(".")
    if not module:
        raise ValueError(f"wrapper {name!r} must be a dotted path module.Class")
    return getattr(importlib.import_module(module), attr)


def wrapper_specs(value: Any) -> list[tuple[str, dict[str, Any]]]:
    """rl-zoo3 env_wrapper value -> [(dotted name, kwargs), ...]."""
    if value is None:
        return []
    items = value if isinstance(value, list) else [value]
    out = []
    for item in items:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1:
            (name, kw), = item.items()
            out.append((name, dict(kw or {})))
        else:
            raise ValueError(f"env_wrapper entries must be 'module.Class' or {{'module.Class': {{kwargs}}}}, got {item!r}")
    return out


def make_wrapper(specs: Sequence[tuple[str, dict[str, Any]]]) -> Callable[[gym.Env], gym.Env] | None:
    if not specs:
        return None
    classes = [(_import(n), kw) for n, kw in specs]

    def wrap(env: gym.Env) -> gym.Env:
        for cls, kw in classes:
            env = cls(env, **kw)
        return env

    return wrap


@dataclass
class Prepared:
    algo_kwargs: dict[str, Any]
    n_envs: int
    n_timesteps: int
    env_kwargs: dict[str, Any]
    wrappers: list[tuple[str, dict[str, Any]]]
    normalize: dict[str, Any] | None
    noise: tuple[str, float] | None
    #: rl-zoo3's `vec_env_wrapper`: VecEnv wrappers of the training env only (e.g. the start
    #: curriculum, `baselines.sb3.curriculum`), applied above the env wrappers' twins
    vec_wrappers: list[tuple[str, dict[str, Any]]] = None  # type: ignore[assignment]


def prepare(algo: str, hp: dict[str, Any], env_id: str) -> Prepared:
    """rl-zoo3's preprocessing of a hyperparameter entry (without its plain `eval`)."""
    hp = copy.deepcopy(hp)
    if algo == "her-sac" and "replay_buffer_class" not in hp:
        hp["replay_buffer_class"] = "HerReplayBuffer"
        hp.setdefault("replay_buffer_kwargs", "dict(goal_selection_strategy='future', n_sampled_goal=4)")
    check_hyperparams(algo, hp)
    bad = sorted(UNSUPPORTED_ZOO_KEYS & set(hp))
    if bad:
        raise ValueError(f"rl-zoo3 key(s) {bad} are not supported by nonholonomic-envs train")
    n_envs = int(hp.pop("n_envs", 1))
    n_timesteps = int(float(hp.pop("n_timesteps")))
    env_kwargs = dict(hp.pop("env_kwargs", None) or {})
    wrappers = wrapper_specs(hp.pop("env_wrapper", None))
    vec_wrappers = wrapper_specs(hp.pop("vec_env_wrapper", None))
    norm = hp.pop("normalize", False)
    if isinstance(norm, str):
        norm = _safe_eval(norm, "normalize")
    normalize = dict(norm) if isinstance(norm, dict) else ({} if norm else None)
    if normalize is not None and "gamma" in hp:
        normalize["gamma"] = hp["gamma"]
    noise = None
    if hp.get("noise_type") is not None:
        noise = (str(hp.pop("noise_type")).strip(), float(hp.pop("noise_std")))
    hp.pop("noise_type", None), hp.pop("noise_std", None)
    for key in ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs"):
        if isinstance(hp.get(key), str):
            hp[key] = _safe_eval(hp[key], key)
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in hp:
            hp[key] = _schedule(hp[key])
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    return Prepared(hp, n_envs, n_timesteps, env_kwargs, wrappers, normalize, noise, vec_wrappers)


# ----- evaluation on the fixed set -------------------------------------------------------------
def eval_seeds(n_episodes: int) -> list[int]:
    return [EVAL_SEED + k for k in range(n_episodes)]


def evaluate_fixed_set(
    predict: Callable[[Any], np.ndarray], env_id: str, env_kwargs: dict[str, Any] | None = None, n_episodes: int = 100,
    **overrides: Any,
) -> dict[str, Any]:
    """Run `predict` (batched obs -> batched *physical* actions) on the fixed evaluation set.

    All n_episodes run side by side, episode k from `reset(seed=EVAL_SEED + k)` of the bare
    registered env (no training wrappers). Returns success rate (info["is_success"] at the
    episode's end) and, per episode k, its outcome: `success[k]`, `final_error[k]`,
    `length[k]`, `return[k]` (so a re-run that differs names the episodes), with their
    summaries.
    """
    import nonholonomic_envs  # noqa: F401

    kw = {**(env_kwargs or {}), **overrides}
    envs = [gym.make(env_id, **kw) for _ in range(n_episodes)]
    obs = [e.reset(seed=s)[0] for e, s in zip(envs, eval_seeds(n_episodes))]
    done = np.zeros(n_episodes, dtype=bool)
    success = np.zeros(n_episodes, dtype=bool)
    final_error = np.zeros(n_episodes)
    length = np.zeros(n_episodes, dtype=int)
    ret = np.zeros(n_episodes)
    while not done.all():
        idx = np.flatnonzero(~done)
        batch = _stack([obs[i] for i in idx])
        actions = np.asarray(predict(batch))
        for j, i in enumerate(idx):
            o, r, term, trunc, info = envs[i].step(actions[j])
            obs[i] = o
            ret[i] += r
            length[i] += 1
            if term or trunc:
                done[i] = True
                success[i] = bool(info["is_success"])
                final_error[i] = float(info["error"])
    for e in envs:
        e.close()
    return {
        "n_episodes": n_episodes, "success_rate": float(success.mean()), "success": success.tolist(),
        "final_error": final_error.tolist(), "median_final_error": float(np.median(final_error)),
        "length": length.tolist(), "return": ret.tolist(),
        "mean_length": float(length.mean()), "mean_return": float(ret.mean()), "env_kwargs": kw,
        "eval_seeds": f"{EVAL_SEED} + k, k < {n_episodes}",
    }


def _stack(obs_list: list[Any]) -> Any:
    if isinstance(obs_list[0], dict):
        return {k: np.stack([o[k] for o in obs_list]) for k in obs_list[0]}
    return np.stack(obs_list)


# ----- the training env ----------------------------------------------------------------------
VEC_KINDS = ("native", "dummy")


def make_train_env(
    env_id: str, n_envs: int, seed: int | None, env_kwargs: dict[str, Any], wrappers: Sequence[tuple[str, dict[str, Any]]],
    vec: str = "native", vec_wrappers: Sequence[tuple[str, dict[str, Any]]] = (),
):
    """The training VecEnv: n_envs sub-envs, sub-env i seeded with seed + i, under a monitor.

    `vec_wrappers` (rl-zoo3's `vec_env_wrapper`: VecEnv wrapper classes and kwargs, e.g.
    `baselines.sb3.curriculum.VecStartCurriculum`) wrap the result, in order, either way.

    * "native": `NativeVecEnv` (one batched native vector env, SB3 semantics) under
      `VecMonitor`, then the batched twin of each config wrapper in the config's order
      (`baselines.sb3.vec_wrappers`).
    * "dummy": SB3's `make_vec_env` = DummyVecEnv over `gym.make` copies, each under
      `Monitor` and then the per-env wrappers (what rl-zoo3 builds).

    Both give the same transitions for the same seeds and actions (tests/learned/test_sb3_vec_wrappers.py);
    the monitors record the env's own reward (inside the wrappers) either way. Goal-conditioned
    envs (Dict observations, HER) use "native" as well. An env the native batch does not
    cover (a class declaring `native_vector = False`: `make_vector_env`'s documented
    SyncVectorEnv fallback) is built with "dummy".
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    if vec not in VEC_KINDS:
        raise ValueError(f"vec must be one of {list(VEC_KINDS)}, got {vec!r}")
    if vec == "native" and not _native_batch_covers(env_id, env_kwargs):
        vec = "dummy"
    if vec == "dummy":
        venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs, wrapper_class=make_wrapper(wrappers),
                            vec_env_cls=DummyVecEnv, monitor_kwargs={"info_keywords": ("is_success",)})
        return _wrap_vec(venv, vec_wrappers)
    from baselines.sb3.vec_adapter import NativeVecEnv
    from baselines.sb3.vec_wrappers import batched_wrapper

    twins = [batched_wrapper(_import(name), kw) for name, kw in wrappers]  # refuses a wrapper without a twin
    venv = NativeVecEnv(env_id, n_envs, **env_kwargs)
    if seed is not None:
        venv.seed(seed)
    venv = VecMonitor(venv, info_keywords=("is_success",))
    for twin in twins:
        venv = twin(venv)
    return _wrap_vec(venv, vec_wrappers)


def _wrap_vec(venv, vec_wrappers: Sequence[tuple[str, dict[str, Any]]]):
    for name, kw in vec_wrappers:
        venv = _import(name)(venv, **kw)
    return venv


def _native_batch_covers(env_id: str, env_kwargs: dict[str, Any]) -> bool:
    from nonholonomic_envs.envs.vector import NonholonomicVectorEnv, make_vector_env

    probe = make_vector_env(env_id, 1, **env_kwargs)
    try:
        return isinstance(probe, NonholonomicVectorEnv)
    finally:
        probe.close()


def make_eval_env(env_id: str, prep: "Prepared", n_eval_episodes: int, native: bool = True):
    """The evaluation VecEnv of `train`: the fixed set, the env's own start distribution.

    Eval env i plays episodes EVAL_SEED + i + n_eval_envs * j (n_eval_envs = min(10,
    n_eval_episodes)) of `gym.make(env_id, **env_kwargs)`, under the config's env wrappers (as
    the per-env wrappers, or with native=True as VecMonitor and the batched twins, the
    training chain's levels). The training-only VecEnv wrappers (`vec_env_wrapper`, e.g. the
    start curriculum) are not applied: a pass-through level stands in for each.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.sb3.wrappers import FixedSeedResets

    wrap = make_wrapper(prep.wrappers)
    n_eval_envs = min(10, n_eval_episodes)
    if n_eval_episodes % n_eval_envs:
        raise ValueError(f"n_eval_episodes must be a multiple of {n_eval_envs}, got {n_eval_episodes}")
    seeds = eval_seeds(n_eval_episodes)

    def eval_env_fn(i: int):
        def thunk():
            env = Monitor(gym.make(env_id, **prep.env_kwargs))
            env = FixedSeedResets(env, seeds[i::n_eval_envs])
            return wrap(env) if wrap is not None else env
        return thunk

    if not native:
        eval_env = DummyVecEnv([eval_env_fn(i) for i in range(n_eval_envs)])
    else:
        # the same wrapper chain as the native training env (VecMonitor, then the batched
        # twins), which SB3's VecNormalize synchronization walks level by level; the fixed
        # seeds stay per-env (FixedSeedResets), so the evaluation set is the same either way
        from stable_baselines3.common.vec_env import VecMonitor

        from baselines.sb3.vec_wrappers import batched_wrapper

        eval_env = VecMonitor(DummyVecEnv([
            (lambda i=i: FixedSeedResets(gym.make(env_id, **prep.env_kwargs), seeds[i::n_eval_envs])) for i in range(n_eval_envs)
        ]))
        for name, kw in prep.wrappers:
            eval_env = batched_wrapper(_import(name), kw)(eval_env)
    # the training-only VecEnv wrappers are not applied to the evaluation env (it keeps the
    # env's own start distribution); a pass-through level each keeps the two chains the same
    # depth for SB3's VecNormalize synchronization, which walks them level by level
    for _ in prep.vec_wrappers:
        eval_env = _PassThrough(eval_env)
    return eval_env


# ----- the run -------------------------------------------------------------------------------
@dataclass
class TrainResult:
    out: Path
    summary: dict[str, Any]


def _latest_checkpoint(ckpt_dir: Path) -> tuple[Path, int] | None:
    best = None
    for p in ckpt_dir.glob("model_*_steps.zip"):
        m = re.fullmatch(r"model_(\d+)_steps\.zip", p.name)
        if m and (best is None or int(m.group(1)) > best[1]):
            best = (p, int(m.group(1)))
    return best


def train(
    env_id: str,
    algo: str,
    *,
    config: str | Path | None = None,
    timesteps: int | None = None,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    out: str | Path | None = None,
    resume: bool = False,
    eval_freq: int | None = None,
    n_eval_episodes: int = 50,
    n_final_eval_episodes: int = 100,
    checkpoint_freq: int | None = None,
    progress_bar: bool = True,
    verbose: int = 0,
    command: str | None = None,
    vec: str = "native",
    after_eval: Any = None,
) -> TrainResult:
    """Train `algo` on `env_id`; see the module docstring for what the run directory holds.

    eval_freq / checkpoint_freq are in environment steps (default: n_timesteps / 20 and
    n_timesteps / 10). vec: "native" (the SB3 adapter over the native vector env, the
    config's wrappers as their batched twins) or "dummy" (DummyVecEnv over gym.make copies
    with the per-env wrappers); see `make_train_env`. after_eval: an SB3 `BaseCallback` run
    after each evaluation on the fixed set (EvalCallback's `callback_after_eval`: its `parent`
    holds the evaluation history; returning False stops training), e.g. a sweep's reporter.
    """
    if vec not in VEC_KINDS:
        raise ValueError(f"vec must be one of {list(VEC_KINDS)}, got {vec!r}")
    import torch

    torch.set_num_threads(1)  # the machine is shared; one core per run
    from stable_baselines3 import HerReplayBuffer
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import nonholonomic_envs  # noqa: F401

    cls = _algo_class(algo)
    cfg_path = Path(config) if config is not None else config_path(algo)
    raw_hp = load_hyperparams(cfg_path, env_id)
    # command-line env kwargs override the config's (as in rl-zoo3)
    if env_kwargs:
        raw_hp["env_kwargs"] = {**dict(raw_hp.get("env_kwargs") or {}), **env_kwargs}
    if timesteps is not None:
        raw_hp["n_timesteps"] = int(timesteps)
    if algo == "her-sac" and "replay_buffer_class" not in raw_hp:
        raw_hp["replay_buffer_class"] = "HerReplayBuffer"
        raw_hp.setdefault("replay_buffer_kwargs", "dict(goal_selection_strategy='future', n_sampled_goal=4)")
    prep = prepare(algo, raw_hp, env_id)
    is_goal = bool(gym.spec(env_id).kwargs.get("goal_conditioned")) or bool(prep.env_kwargs.get("goal_conditioned"))
    if algo == "her-sac" and not is_goal:
        prep.env_kwargs["goal_conditioned"] = True
        raw_hp["env_kwargs"] = {**dict(raw_hp.get("env_kwargs") or {}), "goal_conditioned": True}
        is_goal = True
    uses_her = prep.algo_kwargs.get("replay_buffer_class") is HerReplayBuffer
    if uses_her and not is_goal:
        raise ValueError(f"HerReplayBuffer needs a goal-conditioned env; {env_id} is not (pass --env-kwargs goal_conditioned=True)")
    total = prep.n_timesteps
    out = Path(out) if out is not None else Path("runs") / algo / f"{env_id}_s{seed}"
    out.mkdir(parents=True, exist_ok=True)
    ckpt_dir = out / "checkpoints"
    if not resume and (out / "model.zip").exists():
        raise ValueError(f"{out} already holds a finished run; pass --resume to continue it or choose another --out")

    venv = make_train_env(env_id, prep.n_envs, seed, prep.env_kwargs, prep.wrappers, vec=vec, vec_wrappers=prep.vec_wrappers)
    # the fixed evaluation set: eval env i plays episodes EVAL_SEED + i + n_eval_envs * j
    eval_env = make_eval_env(env_id, prep, n_eval_episodes, native=not isinstance(venv.unwrapped, DummyVecEnv))

    ckpt = _latest_checkpoint(ckpt_dir) if resume else None
    if resume and ckpt is None and not (out / "model.zip").exists():
        raise ValueError(f"--resume: no checkpoint in {ckpt_dir}")
    if prep.normalize is not None:
        vn_path = (ckpt_dir / f"model_vecnormalize_{ckpt[1]}_steps.pkl") if ckpt else None
        if vn_path is not None and vn_path.exists():
            venv = VecNormalize.load(str(vn_path), venv)
        else:
            venv = VecNormalize(venv, **prep.normalize)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False, **{k: v for k, v in prep.normalize.items() if k != "norm_reward"})

    kwargs = dict(prep.algo_kwargs)
    if prep.noise is not None:
        m = venv.action_space.shape[0]
        kind, std = prep.noise
        if "normal" in kind:
            kwargs["action_noise"] = NormalActionNoise(np.zeros(m), std * np.ones(m))
        elif "ornstein-uhlenbeck" in kind:
            kwargs["action_noise"] = OrnsteinUhlenbeckActionNoise(np.zeros(m), std * np.ones(m))
        else:
            raise ValueError(f"noise_type must be 'normal' or 'ornstein-uhlenbeck', got {kind!r}")
    policy = kwargs.pop("policy")
    progress_file = out / "progress.json"
    history = json.loads(progress_file.read_text()) if (resume and progress_file.exists()) else {"segments": []}
    if ckpt is not None:
        model = cls.load(str(ckpt[0]), env=venv, tensorboard_log=str(out / "tb"), device="cpu")
        rb = ckpt_dir / f"model_replay_buffer_{ckpt[1]}_steps.pkl"
        if rb.exists() and hasattr(model, "load_replay_buffer"):
            model.load_replay_buffer(str(rb))
    else:
        model = cls(policy, venv, seed=seed, verbose=verbose, tensorboard_log=str(out / "tb"), device="cpu", **kwargs)

    eval_freq = int(eval_freq or max(total // 20, 1))
    checkpoint_freq = int(checkpoint_freq or max(total // 10, 1))

    class FixedSetEval(EvalCallback):
        """EvalCallback whose every evaluation replays the same seeded episodes."""

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.env_method("rewind")
            return super()._on_step()

    eval_cb = FixedSetEval(eval_env, n_eval_episodes=n_eval_episodes, eval_freq=max(eval_freq // prep.n_envs, 1),
                           log_path=str(out), best_model_save_path=str(out / "best"), deterministic=True, verbose=verbose,
                           callback_after_eval=after_eval)
    prev = out / "evaluations.npz"
    if resume and prev.exists():
        # carry the evaluation history over so the curve continues
        d = np.load(prev)
        eval_cb.evaluations_timesteps = [int(t) for t in d["timesteps"] if t <= model.num_timesteps]
        k = len(eval_cb.evaluations_timesteps)
        eval_cb.evaluations_results = [list(r) for r in d["results"][:k]]
        eval_cb.evaluations_length = [list(r) for r in d["ep_lengths"][:k]]
        if "successes" in d:
            eval_cb.evaluations_successes = [list(r) for r in d["successes"][:k]]
        if k:
            eval_cb.best_mean_reward = float(np.max(np.mean(d["results"][:k], axis=1)))
    ckpt_cb = CheckpointCallback(max(checkpoint_freq // prep.n_envs, 1), str(ckpt_dir), name_prefix="model",
                                 save_replay_buffer=hasattr(model, "replay_buffer"), save_vecnormalize=prep.normalize is not None)
    remaining = total - model.num_timesteps
    start_steps = int(model.num_timesteps)
    # segments that reached a checkpoint before being interrupted count with the wall time
    # they had at that checkpoint (the one this run resumes from)
    history["segments"] = [g for g in history["segments"] if g["end_steps"] <= start_steps]
    t0 = time.time()

    def record(end_steps: int) -> None:
        seg = {"start_steps": start_steps, "end_steps": end_steps, "wall_time_s": round(time.time() - t0, 2),
               "command": command or ""}
        progress_file.write_text(json.dumps({"segments": history["segments"] + [seg]}, indent=1))

    class ProgressRecorder(BaseCallback):
        """Writes progress.json at every checkpoint, so an interrupted run keeps its wall time."""

        def _on_step(self) -> bool:
            if self.n_calls % ckpt_cb.save_freq == 0:
                record(int(self.num_timesteps))
            return True

    if remaining > 0:
        model.learn(remaining, callback=CallbackList([eval_cb, ckpt_cb, ProgressRecorder()]), progress_bar=progress_bar,
                    reset_num_timesteps=ckpt is None, tb_log_name=algo)
    record(int(model.num_timesteps))
    history = json.loads(progress_file.read_text())

    model.save(str(out / "model.zip"))
    if prep.normalize is not None:
        venv.save(str(out / "vecnormalize.pkl"))
    with open(out / "config.yml", "w") as f:
        yaml.safe_dump({env_id: raw_hp}, f, sort_keys=False)

    from baselines.sb3.agent import LearnedAgent

    agent = LearnedAgent.from_run(out, env_id=env_id, algo=algo)
    final = evaluate_fixed_set(lambda o: agent.predict(o, deterministic=True)[0], env_id, prep.env_kwargs, n_final_eval_episodes)
    stoch = None
    if algo != "td3":  # TD3's policy is deterministic
        agent.reset()
        stoch = evaluate_fixed_set(lambda o: agent.predict(o, deterministic=False)[0], env_id, prep.env_kwargs,
                                   n_final_eval_episodes)
    plot_eval_curve(out / "evaluations.npz", out / "eval_curve.png", f"{algo} on {env_id} (seed {seed})")
    import stable_baselines3
    import torch as _torch

    summary = {
        "env_id": env_id, "algo": algo, "seed": seed, "timesteps": int(model.num_timesteps),
        "wall_time_s": round(sum(s["wall_time_s"] for s in history["segments"]), 1), "segments": history["segments"],
        "final_success_rate": final["success_rate"], "final_median_error": final["median_final_error"],
        "final_success_rate_stochastic": None if stoch is None else stoch["success_rate"],
        "final_eval_episodes": n_final_eval_episodes, "eval_seeds": final["eval_seeds"], "env_kwargs": prep.env_kwargs,
        "config_file": str(cfg_path), "torch_threads": 1, "vec_env": type(venv.unwrapped).__name__,
        # the command of every segment (an interrupted run lists its --resume too)
        "command": " ; ".join(dict.fromkeys(g.get("command", "") for g in history["segments"] if g.get("command"))),
        "versions": {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
                     "torch": _torch.__version__, "gymnasium": gym.__version__},
    }
    from baselines.sb3.curriculum import curriculum_of

    cur = curriculum_of(venv)
    if cur is not None:
        summary["curriculum"] = {"stages": cur.schedule.stages.tolist(), "promote_at": cur.schedule.promote_at,
                                 "window": cur.schedule.window, "final_stage": cur.schedule.stage,
                                 "training_episodes": cur.schedule.episodes,
                                 "promotions": [{"episodes": e, "stage": k} for e, k in cur.schedule.history[1:]]}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "final_eval.json").write_text(json.dumps({**final, "stochastic": stoch}, indent=1))
    venv.close()
    eval_env.close()
    return TrainResult(out, summary)


def _pass_through_class():
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvWrapper

    class PassThrough(VecEnvWrapper):
        """A VecEnv wrapper that changes nothing (see its use in `train`)."""

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            return self.venv.step_wait()

    return PassThrough


def _PassThrough(venv):  # noqa: N802 - a class factory, used like a class
    return _pass_through_class()(venv)


def plot_eval_curve(npz: Path, png: Path, title: str) -> None:
    """Success rate and mean return on the fixed evaluation set vs training steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not npz.exists():
        return
    d = np.load(npz)
    t = d["timesteps"]
    fig, ax1 = plt.subplots(figsize=(6.4, 3.8))
    if "successes" in d and len(d["successes"]):
        ax1.plot(t, 100 * np.mean(d["successes"], axis=1), "o-", color="tab:green", label="success rate")
    ax1.set_ylim(-3, 103)
    ax1.set_xlabel("training steps")
    ax1.set_ylabel("success, deterministic policy,\non the fixed set [%]", color="tab:green")
    ax1.grid(alpha=0.3)
    ax2 = ax1.twinx()
    ax2.plot(t, np.mean(d["results"], axis=1), "s--", color="tab:blue", ms=3, label="mean return")
    ax2.set_ylabel("mean return (env reward)", color="tab:blue")
    ax1.set_title(title)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def command_line(argv: Sequence[str] | None = None) -> str:
    argv = list(sys.argv if argv is None else argv)
    return " ".join(argv)

