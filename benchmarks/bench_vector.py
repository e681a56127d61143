"""Native vector throughput: `gym.make_vec(ID, num_envs=N)` for every registered env vs
Gymnasium's native `CartPoleVectorEnv` at the same N (steps of one sub-env per second).

    python -m benchmarks.bench_vector [--sizes 256 4096 65536] [--ids Unicycle-v0 ...]

Both are stepped with pre-sampled batched actions (16 arrays, cycled), NEXT_STEP autoreset,
and their registered episode lengths, so resets are included in both. For an env with a
compiled step (`nonholonomic_envs.kernels`) the kernel's own time inside the real steps is
measured too (`kernel_share`), and the full step's time over the kernel's is printed: the
distance of the vector env to its model's own arithmetic floor.
"""

from __future__ import annotations

import argparse

from benchmarks.common import interleaved, machine_info, save


def stepper(venv, steps: int):

    venv.action_space.seed(0)
    actions = [venv.action_space.sample() for _ in range(16)]
    venv.reset(seed=0)
    n = venv.num_envs
    k = [0]

    def run() -> int:
        for _ in range(steps):
            venv.step(actions[k[0] & 15])
            k[0] += 1
        return steps * n

    return run


def kernel_share(venv, steps: int) -> float:
    """The fraction of the full vector step's time spent in its compiled kernel, measured in
    real steps (the kernel's numba call timed inside them): 1 / this is the step's time over
    its kernel's, the distance of the vector env to its model's own arithmetic floor."""
    import time

    kernel = venv.env.step_kernel()
    fn = kernel._fn
    spent = [0.0]

    def timed(*args):
        t0 = time.perf_counter()
        fn(*args)
        spent[0] += time.perf_counter() - t0

    run = stepper(venv, steps)
    run()  # warm
    kernel._fn = timed
    try:
        spent[0] = 0.0
        t0 = time.perf_counter()
        for _ in range(5):
            run()
        total = time.perf_counter() - t0
    finally:
        kernel._fn = fn
    return spent[0] / total


def trig_floor(n: int, steps: int):
    """Only the transcendental calls one Unicycle-v0 vector step needs, as a rate: cos and sin
    of the mean heading (the exact flow's chord direction) on n float64 values. The goal
    heading's are computed once for the task's fixed goal, the half turn's sinc is a
    polynomial and the observation's cos/sin come from these by angle addition. No
    implementation of the env with exact float64 trigonometry (numpy's float64 sin/cos are
    libm's, bitwise `math.sin`) can be faster; the fused kernel calls libm's `sincos`, one
    call for both, so it can beat this floor by a little."""
    import numpy as np

    rng = np.random.default_rng(0)
    heading = rng.uniform(-np.pi, np.pi, n)
    out = np.empty(n)

    def run() -> int:
        for _ in range(steps):
            np.cos(heading, out=out)
            np.sin(heading, out=out)
        return steps * n

    return run


def main(argv=None) -> dict:
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401
    from nonholonomic_envs.envs.registry import ENVS

    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 4096, 65536])
    p.add_argument("--ids", nargs="+", default=[e.id for e in ENVS])
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--min-time", type=float, default=0.4)
    p.add_argument("--trig-floor", action="store_true", help="also time the trig calls of a Unicycle-v0 step alone")
    p.add_argument("--save-as", default="vector", help="results/<name>.json to write (default vector)")
    args = p.parse_args(argv)
    rows = []
    for n in args.sizes:
        ref = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
        steps = max(1, 20000 // n)
        ref_run = stepper(ref, steps)
        if args.trig_floor:
            res = interleaved(trig_floor(n, steps), ref_run, args.rounds, args.min_time)
            rows.append({"id": "trig-floor(Unicycle-v0)", "num_envs": n, **res})
            print(f"{'trig floor (Unicycle-v0)':28s} N={n:6d} {'np.cos + np.sin':24s} {res['candidate_per_s']:12.0f} steps/s   "
                  f"CartPoleVectorEnv {res['reference_per_s']:12.0f} steps/s   ratio {res['ratio']:.2f} "
                  f"[{res['ratio_min']:.2f}, {res['ratio_max']:.2f}]", flush=True)
        for env_id in args.ids:
            venv = gym.make_vec(env_id, num_envs=n)
            native = type(venv).__name__
            res = interleaved(stepper(venv, steps), ref_run, args.rounds, args.min_time)
            row = {"id": env_id, "num_envs": n, "class": native, **res}
            kern = ""
            if getattr(getattr(venv, "env", None), "step_kernel", None) is not None and venv.env.step_kernel() is not None:
                share = kernel_share(venv, steps)
                row["kernel_share"] = share
                row["step_over_kernel_time"] = 1.0 / share
                kern = f"   kernel {100 * share:4.1f} % of the step (step time / kernel time {1.0 / share:.2f})"
            rows.append(row)
            print(f"{env_id:28s} N={n:6d} {native:24s} {res['candidate_per_s']:12.0f} steps/s   "
                  f"CartPoleVectorEnv {res['reference_per_s']:12.0f} steps/s   ratio {res['ratio']:.2f} "
                  f"[{res['ratio_min']:.2f}, {res['ratio_max']:.2f}]{kern}", flush=True)
            venv.close()
        ref.close()
    payload = {"machine": machine_info(), "rows": rows}
    print("saved", save(args.save_as, payload))
    return payload


if __name__ == "__main__":
    main()
