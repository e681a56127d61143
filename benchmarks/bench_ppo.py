"""SB3 PPO training frames/s: the native adapter (`NativeVecEnv`) vs `DummyVecEnv` of 8
`gym.make` copies, same env, same hyperparameters, one torch thread, in the same run.

    python -m benchmarks.bench_ppo [--id Unicycle-v0] [--timesteps 16384] [--repeats 3]
        [--adapter-envs 8 64]

Frames/s = timesteps / wall time of `model.learn` (rollout collection and gradient updates;
model construction excluded). `env_share_*` is the fraction of that wall time spent inside
the vec env's reset/step (a timing VecEnvWrapper): at 8 envs an infinitely fast env could
speed PPO up by at most 1 / (1 - share) (`max_speedup_at_8_envs_from_env_alone`). With 8 envs the adapter only removes the per-env Python loop;
with more envs (same n_steps * n_envs per update, so the same number of gradient steps per
frame) it also batches the policy's forward pass, which is where PPO's time goes.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from benchmarks.common import machine_info, save


def _env_timer():
    """A VecEnvWrapper class that adds the wall time spent in the wrapped env's reset/step."""
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class EnvTime(VecEnvWrapper):
        def __init__(self, venv):
            super().__init__(venv)
            self.seconds = 0.0

        def reset(self):
            t0 = time.perf_counter()
            out = self.venv.reset()
            self.seconds += time.perf_counter() - t0
            return out

        def step_wait(self):
            t0 = time.perf_counter()
            out = self.venv.step_wait()
            self.seconds += time.perf_counter() - t0
            return out

    return EnvTime


def frames_per_s(make_venv, n_envs: int, timesteps: int, rollout: int, seed: int) -> tuple[float, float]:
    """(frames/s of model.learn, fraction of its wall time spent inside the vec env)."""
    from stable_baselines3 import PPO

    venv = _env_timer()(make_venv(n_envs))
    model = PPO("MlpPolicy", venv, n_steps=max(1, rollout // n_envs), batch_size=256, n_epochs=4, seed=seed, device="cpu", verbose=0)
    venv.seconds = 0.0
    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps)
    dt = time.perf_counter() - t0
    venv.close()
    return model.num_timesteps / dt, venv.seconds / dt


def main(argv=None) -> dict:
    import gymnasium as gym
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    import nonholonomic_envs  # noqa: F401
    from baselines.sb3.vec_adapter import NativeVecEnv

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--id", default="Unicycle-v0")
    p.add_argument("--timesteps", type=int, default=16384)
    p.add_argument("--rollout", type=int, default=2048, help="n_steps * n_envs per update")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--adapter-envs", type=int, nargs="+", default=[8, 64])
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    def dummy(n):
        return VecMonitor(DummyVecEnv([lambda: gym.make(args.id) for _ in range(n)]))

    def native(n):
        return VecMonitor(NativeVecEnv(args.id, n))

    results: dict = {"id": args.id, "timesteps": args.timesteps, "rollout": args.rollout, "runs": []}
    for r in range(args.repeats):  # interleave, so load drifts hit both
        d, d_share = frames_per_s(dummy, 8, args.timesteps, args.rollout, seed=r)
        row = {"repeat": r, "DummyVecEnv_8": d, "env_share_DummyVecEnv_8": d_share, "load_average_1min": os.getloadavg()[0]}
        for n in args.adapter_envs:
            row[f"NativeVecEnv_{n}"], row[f"env_share_NativeVecEnv_{n}"] = frames_per_s(native, n, args.timesteps, args.rollout, seed=r)
        results["runs"].append(row)
        print(row, flush=True)
    summary = {}
    for key in results["runs"][0]:
        if key == "repeat":
            continue
        summary[key] = statistics.median(run[key] for run in results["runs"])
    # an env that cost nothing would make DummyVecEnv(8)'s PPO at most 1 / (1 - share) faster
    summary["max_speedup_at_8_envs_from_env_alone"] = 1.0 / (1.0 - summary["env_share_DummyVecEnv_8"])
    for n in args.adapter_envs:
        ratios = [run[f"NativeVecEnv_{n}"] / run["DummyVecEnv_8"] for run in results["runs"]]
        summary[f"ratio_NativeVecEnv_{n}_vs_DummyVecEnv_8"] = statistics.median(ratios)
    results["summary"] = summary
    for k, v in summary.items():
        print(f"{k:45s} {v:10.2f}")
    payload = {"machine": machine_info(), **results}
    print("saved", save("ppo", payload))
    return payload


if __name__ == "__main__":
    main()
