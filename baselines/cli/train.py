"""`nonholonomic-envs train ENV_ID --algo {ppo,sac,td3,her-sac,tqc}`: train an SB3 agent.

The backend is `baselines.sb3.train` (rl-zoo3-format configs, fixed evaluation set,
checkpoints and `--resume`, TensorBoard logs, summary JSON and evaluation-curve PNG).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from nonholonomic_envs.cli.common import parse_kwargs

ALGOS = ("ppo", "sac", "td3", "her-sac", "tqc")


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("train", help="train a Stable-Baselines3 agent (needs the `train` extra)",
                       description="Train PPO / SAC / TD3 / HER-SAC / TQC (sb3-contrib) on a registered env with rl-zoo3-format "
                                   "hyperparameters (configs/<algo>.yml, keyed by env ID).")
    p.add_argument("env_id")
    p.add_argument("--algo", required=True, choices=ALGOS)
    p.add_argument("--config", type=Path, default=None, help="rl-zoo3 YAML file (default: configs/<algo>.yml; her-sac: configs/sac.yml)")
    p.add_argument("--timesteps", type=int, default=None, help="override n_timesteps of the config")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env-kwargs", nargs="*", default=[], metavar="K=V", help="env kwargs (override the config's env_kwargs)")
    p.add_argument("--out", type=Path, default=None, help="run directory (default: runs/<algo>/<env_id>_s<seed>)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--eval-freq", type=int, default=None, help="steps between evaluations (default: n_timesteps/20)")
    p.add_argument("--eval-episodes", type=int, default=50, help="size of the fixed evaluation set during training (multiple of 10)")
    p.add_argument("--final-eval-episodes", type=int, default=100, help="size of the fixed set for the final evaluation")
    p.add_argument("--checkpoint-freq", type=int, default=None, help="steps between checkpoints (default: n_timesteps/10)")
    p.add_argument("--vec", choices=("native", "dummy"), default="native",
                   help="training VecEnv: the SB3 adapter over the native vector env (default; config wrappers as batched "
                        "twins) or SB3's DummyVecEnv over gym.make copies (per-env wrappers, as rl-zoo3)")
    p.add_argument("--no-progress-bar", action="store_true")
    p.add_argument("--verbose", type=int, default=0)
    return p


def run(args: argparse.Namespace) -> int:
    try:
        from baselines.sb3.train import train
    except ImportError as exc:  # pragma: no cover - depends on the installed extras
        raise ValueError(f"train needs stable-baselines3 and torch: pip install 'nonholonomic-envs[train]' ({exc})") from exc
    cmd = "nonholonomic-envs " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv and sys.argv[0] else ""
    res = train(
        args.env_id, args.algo, config=args.config, timesteps=args.timesteps, seed=args.seed,
        env_kwargs=parse_kwargs(args.env_kwargs), out=args.out, resume=args.resume, eval_freq=args.eval_freq,
        n_eval_episodes=args.eval_episodes, n_final_eval_episodes=args.final_eval_episodes,
        checkpoint_freq=args.checkpoint_freq, progress_bar=not args.no_progress_bar, verbose=args.verbose, command=cmd,
        vec=args.vec,
    )
    s = res.summary
    print(json.dumps({k: s[k] for k in ("env_id", "algo", "seed", "timesteps", "wall_time_s", "final_success_rate", "final_median_error")}))
    print(f"wrote {res.out}")
    return 0
