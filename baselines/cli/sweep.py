"""`nonholonomic-envs sweep ENV_ID --algo ALGO --seeds 0-4 [--grid KEY=V1,V2 ...] [--ray ADDRESS] [--asha]`.

Trains every (grid variant, seed) as a Ray Tune trial, each producing the run directory
`nonholonomic-envs train` produces, under OUT/runs/<variant>/s<seed>; writes OUT/SUMMARY.md,
OUT/summary.csv (mean and spread of the fixed-set success rate and of the wall time per
variant) and OUT/learning_curves.png. Running the same command again resumes an interrupted
sweep. Without --ray a local Ray instance with this machine's CPUs runs the trials. Needs the
`train` and `distributed` extras. See `baselines/sb3/sweep.py`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from baselines.cli.train import ALGOS
from nonholonomic_envs.cli.common import parse_kwargs


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("sweep", help="train over seeds and a hyperparameter grid as Ray Tune trials (train + distributed extras)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("env_id")
    p.add_argument("--algo", required=True, choices=ALGOS)
    p.add_argument("--seeds", default="0-4", help="seeds: a range 0-4, a list 0,3,7, or both 0-2,5 (default 0-4)")
    p.add_argument("--grid", nargs="+", default=[], metavar="KEY=V1,V2",
                   help="hyperparameter values to sweep (config keys, or env_kwargs.NAME); variants = the Cartesian product")
    p.add_argument("--config", type=Path, default=None, help="rl-zoo3 YAML file (default: configs/<algo>.yml)")
    p.add_argument("--timesteps", type=int, default=None, help="override n_timesteps of the config")
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V", help="env kwargs (override the config's env_kwargs)")
    p.add_argument("--out", type=Path, default=None, help="sweep directory (default: runs/sweeps/<algo>/<env_id>)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="join this Ray cluster ('auto' or HOST:PORT of `ray start --head`); default: a new local instance")
    p.add_argument("--asha", action="store_true", help="stop weak trials early (Tune's ASHA on the fixed-set success rate)")
    p.add_argument("--cpus-per-trial", type=float, default=1.0)
    p.add_argument("--eval-freq", type=int, default=None, help="steps between evaluations (default: n_timesteps/20)")
    p.add_argument("--eval-episodes", type=int, default=50, help="size of the fixed evaluation set during training (multiple of 10)")
    p.add_argument("--final-eval-episodes", type=int, default=100, help="size of the fixed set for the final evaluation")
    p.add_argument("--checkpoint-freq", type=int, default=None, help="steps between checkpoints (default: n_timesteps/10)")
    p.add_argument("--vec", choices=("native", "dummy"), default="native", help="training VecEnv (see `train --help`)")
    p.add_argument("--quiet", action="store_true", help="no Tune status tables")
    return p


def run(args: argparse.Namespace) -> int:
    from baselines.leaderboard.distributed import require_ray
    from baselines.sb3.sweep import parse_grid, parse_seeds

    require_ray()
    try:
        import stable_baselines3  # noqa: F401

        from baselines.sb3.sweep import sweep
    except ImportError as exc:  # pragma: no cover - depends on the installed extras
        raise ValueError(f"sweep needs stable-baselines3 and torch: pip install -e '.[train,distributed]' ({exc})") from exc
    res = sweep(
        args.env_id, args.algo, parse_seeds(args.seeds), parse_grid(args.grid), out=args.out, address=args.ray, asha=args.asha,
        config=args.config, timesteps=args.timesteps, env_kwargs=parse_kwargs(args.env_kwargs), eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes, final_eval_episodes=args.final_eval_episodes, checkpoint_freq=args.checkpoint_freq,
        vec=args.vec, cpus_per_trial=args.cpus_per_trial, verbose=0 if args.quiet else 1,
    )
    for v in res.summary["variants"]:
        s, w = v["success"], v["wall_time_s"]
        fin = sum(r["status"] == "finished" for r in v["runs"])
        print(json.dumps({"variant": v["variant"], "finished": fin, "seeds": len(v["runs"]), "success_mean": s["mean"],
                          "success_std": s["std"], "wall_time_s_mean": w["mean"]}))
    print(f"wrote {res.out / 'SUMMARY.md'}, {res.out / 'summary.csv'} and {res.out / 'learning_curves.png'}")
    for e in res.errors:
        print(f"error: trial failed: {e}")
    return 1 if res.errors else 0
