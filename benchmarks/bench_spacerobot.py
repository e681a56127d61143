"""The space robot's cost per step as the chain grows: `SpaceRobot-v0` with n_bodies = 2..10,
single env through `gym.make` (the scalar fast path: RK4 of the lambdified sympy model) and
one sub-env step of the native vector env at N = 1024, with CartPole-v1 timed in the same
run as the reference (ratio = SpaceRobot steps/s / CartPole-v1 steps/s).

    python -m benchmarks.bench_spacerobot [--bodies 2 3 ... 10] [--rounds 5]
"""

from __future__ import annotations

import argparse

from benchmarks.bench_single import stepper
from benchmarks.bench_vector import stepper as vstepper
from benchmarks.common import interleaved, machine_info, save


def main(argv=None) -> dict:
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--id", default="SpaceRobot-v0")
    p.add_argument("--bodies", type=int, nargs="+", default=list(range(2, 11)))
    p.add_argument("--rounds", type=int, default=5)
    p.add_argument("--min-time", type=float, default=0.3)
    p.add_argument("--num-envs", type=int, default=1024)
    args = p.parse_args(argv)
    ref = stepper(gym.make("CartPole-v1"))
    rows = []
    for nb in args.bodies:
        env = gym.make(args.id, n_bodies=nb)
        single = interleaved(stepper(env), ref, args.rounds, args.min_time)
        venv = gym.make_vec(args.id, num_envs=args.num_envs, n_bodies=nb)
        vec = interleaved(vstepper(venv, 20), ref, args.rounds, args.min_time)
        row = {
            "n_bodies": nb, "n": int(env.unwrapped.system.n),
            "single_us_per_step": 1e6 / single["candidate_per_s"], "single_ratio_vs_CartPole": single["ratio"],
            "vector_us_per_env_step": 1e6 / vec["candidate_per_s"], "vector_ratio_vs_CartPole_single": vec["ratio"],
            "compiled": env.unwrapped.kernel_unavailable is None, "single": single, "vector": vec,
        }
        rows.append(row)
        print(f"n_bodies={nb:2d}  single {row['single_us_per_step']:8.1f} us/step (x{single['ratio']:.2f} CartPole-v1)   "
              f"vector N={args.num_envs} {row['vector_us_per_env_step']:7.2f} us/env-step", flush=True)
        env.close()
        venv.close()
    payload = {"machine": machine_info(), "id": args.id, "num_envs": args.num_envs, "rows": rows}
    print("saved", save("spacerobot", payload))
    return payload


if __name__ == "__main__":
    main()
