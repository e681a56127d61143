"""Benchmark: wall time of the default leaderboard over all classical agents (target: <= 60 s on a 2-core machine).

    python benchmarks/bench_leaderboard.py [--agents NAME ...] [--plugin MODULE[:FUNC] ...]
                                           [--episodes N] [--repeat R]

Runs the default leaderboard on the shipped `configs/leaderboard.yaml`, its classical cells
only (the default run's plan: every suite and env, the config's `full_run_agents` and
`in_default_run: false` envs left out; learned agents are left out, as the target is stated
for the classical ones) into a fresh temporary directory with `--force`, so nothing is
reused, and reports
* the total wall time (evaluation + LEADERBOARD.md + CSV + plots) and the evaluation alone;
* the simulated episode-steps per second of the batched evaluation;
* in the same run, Gymnasium's own `Pendulum-v1` stepped one episode-step at a time (with a
  constant action, the cheapest agent there is) for reference: the ratio says how much faster
  the batched leaderboard simulates (agent included) than a plain per-step Gymnasium loop.
With `--agents`, those agents instead of the classical ones (e.g. when none is registered).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def pendulum_steps_per_second(n_steps: int) -> float:
    import gymnasium as gym
    import numpy as np

    env = gym.make("Pendulum-v1")
    env.reset(seed=0)
    a = np.zeros(1, dtype=np.float32)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n_steps):
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    env.close()
    return n_steps / wall, n_steps / cpu


def _clear_agent_caches() -> None:
    """Empty the agents' per-process memo tables (module-level dicts named *_CACHE, e.g.
    openloop._PLAN_CACHE), so that a repeat costs what a fresh process does."""
    for name, mod in list(sys.modules.items()):
        if not name.startswith("baselines."):
            continue
        for attr, val in list(vars(mod).items()):
            if attr.endswith("_CACHE") and isinstance(val, dict):
                val.clear()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agents", nargs="+", default=None)
    p.add_argument("--plugin", nargs="+", default=[])
    p.add_argument("--episodes", type=int, default=None)
    p.add_argument("--repeat", type=int, default=1)
    args = p.parse_args(argv)

    import nonholonomic_envs  # noqa: F401
    from baselines.agents import _load_plugins
    from baselines.cli.leaderboard import load_plugin
    from baselines.leaderboard.report import write_report
    from baselines.leaderboard.runner import applicable_agents, run_leaderboard
    from baselines.leaderboard.suites import load_config
    from nonholonomic_envs.envs.registry import ENVS

    for spec in args.plugin:
        load_plugin(spec)
    _load_plugins()
    config = load_config()
    agents = args.agents
    if agents is None:
        agents = sorted({a.name for e in ENVS for a, _ in applicable_agents(config, e.id) if a.kind == "classical"})
        if not agents:
            print("no classical agents are registered; pass --agents (and --plugin)", file=sys.stderr)
            return 2
    best = None
    for r in range(args.repeat):
        _clear_agent_caches()  # every repeat from scratch: no plan or grid memoized by an earlier one
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            c0 = time.process_time()
            # the default run's classical cells (its plan: full_run_agents and in_default_run
            # envs left out), or the named agents
            select = {"kinds": ("classical",)} if args.agents is None else {"agent_names": agents}
            cells, stats = run_leaderboard(config, out, episodes=args.episodes, progress=False, force=True, **select)
            t_eval = time.perf_counter() - t0
            c_eval = time.process_time() - c0
            write_report(cells, stats.specs, out, plots=True)
            t_total = time.perf_counter() - t0
            c_total = time.process_time() - c0
        steps = sum(stats.specs[(c.env_id, c.suite)].episodes * stats.specs[(c.env_id, c.suite)].horizon for c in cells)
        per_agent: dict[str, float] = {}
        for c in cells:
            per_agent[c.agent] = per_agent.get(c.agent, 0.0) + c.row.get("cpu_time", 0.0)
        if best is None or t_total < best[1]:
            best = (t_eval, t_total, steps, len(cells), sorted({c.env_id for c in cells}), c_eval, c_total, per_agent)
        print(f"run {r + 1}: {len(cells)} cells, {steps} episode-steps, evaluation {t_eval:.2f} s (CPU {c_eval:.2f} s), "
              f"total with report {t_total:.2f} s (CPU {c_total:.2f} s)")
    t_eval, t_total, steps, n_cells, envs, c_eval, c_total, per_agent = best
    pend, pend_cpu = pendulum_steps_per_second(min(steps, 200_000))
    lb_rate, lb_cpu = steps / t_eval, steps / c_eval
    print(f"agents: {' '.join(agents)}")
    print("CPU time per agent over its cells: " + ", ".join(f"{a} {t:.2f} s" for a, t in sorted(per_agent.items(), key=lambda kv: -kv[1])))
    print(f"load average during the run: {os.getloadavg()[0]:.2f} (2 cores shared)")
    print(f"envs: {' '.join(envs)}")
    print(f"default leaderboard: {n_cells} cells, {steps} episode-steps: evaluation {t_eval:.2f} s, total {t_total:.2f} s "
          f"(CPU {c_total:.2f} s; target <= 60 s: {'met' if t_total <= 60 else 'NOT met'})")
    print(f"batched evaluation: {lb_rate:,.0f} episode-steps/s wall, {lb_cpu:,.0f} per CPU-s (agent included); "
          f"Gymnasium Pendulum-v1 per-step loop: {pend:,.0f} steps/s wall, {pend_cpu:,.0f} per CPU-s; "
          f"ratio {lb_rate / pend:.2f} (wall), {lb_cpu / pend_cpu:.2f} (CPU)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
