"""Single-env steps/s through `gym.make` (all default wrappers) for every registered env, as
ratios to Gymnasium's `CartPole-v1` and `Pendulum-v1` timed in the same run.

    python -m benchmarks.bench_single [--ids Unicycle-v0 ...] [--rounds 7]

Each env is stepped with 64 pre-sampled actions (cycled) and reset when an episode ends,
exactly as the references are; resets are therefore included in the rates.
"""

from __future__ import annotations

import argparse

from benchmarks.common import interleaved, machine_info, save


def stepper(env, steps: int = 2000):
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(64)]
    env.reset(seed=0)
    k = [0]

    def run() -> int:
        for _ in range(steps):
            _, _, term, trunc, _ = env.step(actions[k[0] & 63])
            k[0] += 1
            if term or trunc:
                env.reset()
        return steps

    return run


def main(argv=None) -> dict:
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401
    from nonholonomic_envs.envs.registry import ENVS

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--ids", nargs="+", default=[e.id for e in ENVS])
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--min-time", type=float, default=0.3)
    p.add_argument("--save-as", default="single", help="results/<name>.json to write (default single)")
    args = p.parse_args(argv)
    refs = {name: stepper(gym.make(name)) for name in ("CartPole-v1", "Pendulum-v1")}
    rows = []
    for env_id in args.ids:
        env = gym.make(env_id)
        run = stepper(env)
        row = {"id": env_id, "compiled": getattr(env.unwrapped, "kernel_unavailable", "n/a") is None}
        for ref_name, ref in refs.items():
            res = interleaved(run, ref, args.rounds, args.min_time)
            row[ref_name] = res
        rows.append(row)
        c, pd = row["CartPole-v1"], row["Pendulum-v1"]
        print(f"{env_id:28s} {c['candidate_per_s']:9.0f} steps/s   x{c['ratio']:.2f} CartPole-v1 "
              f"[{c['ratio_min']:.2f}, {c['ratio_max']:.2f}]   x{pd['ratio']:.2f} Pendulum-v1 "
              f"[{pd['ratio_min']:.2f}, {pd['ratio_max']:.2f}]   compiled: {row['compiled']}", flush=True)
        env.close()
    payload = {"machine": machine_info(), "rows": rows}
    print("saved", save(args.save_as, payload))
    return payload


if __name__ == "__main__":
    main()
