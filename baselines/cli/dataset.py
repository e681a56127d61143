"""`nonholonomic-envs dataset`: record an agent's episodes as a Minari dataset.

    nonholonomic-envs dataset ENV_ID --agent NAME [--episodes N] [--suite SUITE] [--seed S]
                              [--env-kwargs k=v ...] [--name NAME] [--out DIR] [--collector]

The dataset's ID is `nonholonomic/<ENV_ID>/<agent or NAME>-v0`, written under DIR (default: Minari's
own datasets path, `$MINARI_DATASETS_PATH` or `~/.minari/datasets`); load it with
`minari.load_dataset(ID)` (with MINARI_DATASETS_PATH=DIR). With `--suite`, the episodes are the
leaderboard suite's (its cases plus `--episodes` seeded random starts); otherwise `--episodes`
episodes from the env's reset distribution seeded S, S+1, ... All episodes run as one batch
through the native vector env; `--collector` records them one at a time through
`minari.DataCollector` instead (the same episodes, slower). See `baselines.datasets.collect.py`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from nonholonomic_envs.cli.common import parse_kwargs


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("dataset", help="record an agent's episodes as a Minari dataset",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("env_id", metavar="ENV_ID")
    p.add_argument("--agent", required=True, help="agent name (see `nonholonomic-envs agents --env ENV_ID`)")
    p.add_argument("--episodes", type=int, default=None, metavar="N",
                   help="episodes (with --suite: random starts besides the named cases, default from the config)")
    p.add_argument("--suite", default=None, help="record the episodes of this perturbation-free leaderboard suite (e.g. nominal)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode (without --suite)")
    p.add_argument("--env-kwargs", nargs="+", default=[], metavar="K=V", help="env kwargs (without --suite)")
    p.add_argument("--config", type=Path, default=None, help="suites YAML (default: configs/leaderboard.yaml)")
    p.add_argument("--name", default=None, help="dataset name in the ID instead of the agent's (e.g. hybrid-clock)")
    p.add_argument("--out", type=Path, default=None, help="datasets root (default: Minari's datasets path)")
    p.add_argument("--collector", action="store_true", help="record through minari.DataCollector, one episode at a time")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def run(args: argparse.Namespace) -> int:
    try:
        from baselines.datasets import collect as R
    except ImportError as exc:  # minari is an optional extra
        raise ValueError(f"the dataset command needs minari: pip install -e \".[datasets]\" ({exc})") from exc
    if args.suite is None and args.episodes is None:
        raise ValueError("--episodes is required without --suite")
    kwargs = parse_kwargs(args.env_kwargs)
    if args.collector:
        collector, plan, returns = R.record_with_collector(args.env_id, args.agent, args.episodes, suite=args.suite,
                                                           seed=args.seed, env_kwargs=kwargs, config=args.config)
        ds = R.write_collected(collector, plan, returns, args.env_id, args.agent, root=args.out, name=args.name)
    else:
        plan = R.plan_episodes(args.env_id, args.episodes, args.suite, args.seed, kwargs, args.config)
        bar = None
        if not args.no_progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=plan.horizon, unit="step", desc=f"{args.env_id} {args.agent} x {len(plan.seeds)}", file=sys.stderr)
        try:
            rec = R.record_plan(args.env_id, args.agent, plan, progress=None if bar is None else bar.update)
        finally:
            if bar is not None:
                bar.close()
        ds = R.write_dataset(rec, root=args.out, name=args.name)
    meta = ds.storage.metadata
    print(f"{meta['dataset_id']}: {meta['total_episodes']} episodes, {meta['total_steps']} steps, "
          f"ref_min_score {meta['ref_min_score']:.4g} (zero agent), ref_max_score {meta['ref_max_score']:.4g} ({args.agent})")
    print(f"written under {args.out if args.out is not None else 'the Minari datasets path'}")
    return 0
