"""Training frames/s of the configured recipes, side by side with SB3 PPO on DummyVecEnv(8).

    python -m benchmarks.bench_training [--id Unicycle-v0] [--recipes ppo sac tqc]
        [--frames 20000] [--rounds 3]

Each recipe is the entry for `--id` in `configs/<algo>.yml`, built exactly as
`nonholonomic-envs train` builds it (`baselines.sb3.train.prepare` and `make_train_env`: the
native vector env through the SB3 adapter with the config's n_envs and wrappers, VecNormalize
if the config asks, the algorithm's own hyperparameters; the training-only VecEnv wrappers,
e.g. the start curriculum, included). The reference is SB3 PPO on `DummyVecEnv` of 8
`gym.make` copies of the same env (SB3's `make_vec_env`) under the PPO config's wrappers, with
the settings of `benchmarks/bench_ppo.py` (n_steps 256 = 2048 transitions per update, batch
256, 4 epochs; SB3's default 10 epochs of batch 64 would make the reference ~3x slower).

All models are built first; off-policy models are first run past `learning_starts` (their
random-action warm-up is not what the recipe's rate is about). Then, in each round, every
candidate and the reference learn `--frames` more frames (`learn(..., reset_num_timesteps=False)`),
timed; the order alternates between rounds so load drifts hit all. Reported: the median
frames/s per recipe and the median of the per-round ratios to the reference. One torch
thread (`torch.set_num_threads(1)`), as the training runs. Frames/s here are env steps
(transitions) per second of wall time, gradient updates included.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from benchmarks.common import machine_info, save


def build(algo: str, env_id: str, seed: int = 0):
    """The model of the recipe `algo` for env_id, as `train` builds it (no callbacks)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from baselines.sb3 import train as T

    hp = T.load_hyperparams(T.config_path(algo), env_id)
    prep = T.prepare(algo, hp, env_id)
    venv = T.make_train_env(env_id, prep.n_envs, seed, prep.env_kwargs, prep.wrappers, vec="native",
                            vec_wrappers=prep.vec_wrappers)
    if prep.normalize is not None:
        venv = VecNormalize(venv, **prep.normalize)
    kw = dict(prep.algo_kwargs)
    policy = kw.pop("policy")
    return T._algo_class(algo)(policy, venv, seed=seed, device="cpu", verbose=0, **kw), prep


def reference(env_id: str, seed: int = 0):
    """SB3 PPO on DummyVecEnv(8) with the PPO config's wrappers, bench_ppo's settings."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.sb3 import train as T

    prep = T.prepare("ppo", T.load_hyperparams(T.config_path("ppo"), env_id), env_id)
    venv = make_vec_env(env_id, n_envs=8, seed=seed, env_kwargs=prep.env_kwargs, wrapper_class=T.make_wrapper(prep.wrappers),
                        vec_env_cls=DummyVecEnv)
    return PPO("MlpPolicy", venv, n_steps=256, batch_size=256, n_epochs=4, seed=seed, device="cpu", verbose=0)


def timed_learn(model, frames: int) -> float:
    t0 = time.perf_counter()
    start = model.num_timesteps
    model.learn(frames, reset_num_timesteps=False)
    return (model.num_timesteps - start) / (time.perf_counter() - t0)


def main(argv=None) -> dict:
    import torch

    import nonholonomic_envs  # noqa: F401

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--id", default="Unicycle-v0")
    p.add_argument("--recipes", nargs="+", default=["ppo", "sac", "tqc"], help="algorithms whose configs/<algo>.yml entry to time")
    p.add_argument("--frames", type=int, default=20000, help="frames per timed segment")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--name", default=None, help="results file name (default: training_<id>)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    models, recipe = {}, {}
    for algo in args.recipes:
        model, prep = build(algo, args.id)
        ls = int(getattr(model, "learning_starts", 0) or 0)
        if ls:
            model.learn(ls + prep.n_envs, reset_num_timesteps=False)  # past the random warm-up
        models[algo] = model
        recipe[algo] = {"n_envs": prep.n_envs, **{k: v for k, v in prep.algo_kwargs.items() if k in (
            "n_steps", "batch_size", "n_epochs", "train_freq", "gradient_steps", "learning_starts")}}
        if isinstance(recipe[algo].get("train_freq"), tuple):
            recipe[algo]["train_freq"] = list(recipe[algo]["train_freq"])
    ref = reference(args.id)
    names = list(models) + ["PPO_DummyVecEnv_8"]
    allm = {**models, "PPO_DummyVecEnv_8": ref}
    rows = []
    for r in range(args.rounds):
        order = names if r % 2 == 0 else names[::-1]
        row = {"round": r, "load_average_1min": os.getloadavg()[0]}
        for name in order:
            row[name] = timed_learn(allm[name], args.frames)
        rows.append(row)
        print(row, flush=True)
    summary = {}
    for name in names:
        summary[f"{name}_frames_per_s"] = statistics.median(row[name] for row in rows)
    for name in models:
        summary[f"ratio_{name}_vs_PPO_DummyVecEnv_8"] = statistics.median(row[name] / row["PPO_DummyVecEnv_8"] for row in rows)
    for k, v in summary.items():
        print(f"{k:45s} {v:10.2f}")
    payload = {"machine": machine_info(), "id": args.id, "frames": args.frames, "rounds": rows, "recipes": recipe,
               "summary": summary}
    print("saved", save(args.name or f"training_{args.id}", payload))
    return payload


if __name__ == "__main__":
    main()
