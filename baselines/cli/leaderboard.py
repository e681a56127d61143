"""`nonholonomic-envs leaderboard`: evaluate agents on the fixed suites, write the leaderboard.

    nonholonomic-envs leaderboard [--suite NAME ...] [--envs ID ...] [--agents NAME ...]
                                  [--episodes N] [--out DIR] [--config FILE] [--plugin MODULE ...]
                                  [--full] [--ray [ADDRESS]]

Defaults: every suite of `configs/leaderboard.yaml`, every registered env that has an
applicable non-builtin agent, every applicable classical and learned agent (the builtin `zero`
and `random` only with `--agents` or `--include-builtins`), output in `leaderboard/`. The
config keeps slow cells out of the default run (`in_default_run: false` envs,
`full_run_agents` of an env); `--full` runs them too.
Finished cells are reused (the run resumes after an interruption); see
`baselines/leaderboard/runner.py`. With `--ray` every cell is a Ray task: on a new local Ray
instance with the machine's CPUs, or with `--ray ADDRESS` (`auto`, or the HOST:PORT that
`ray start --head` prints) on that cluster; same results and files as the serial run
(`baselines/leaderboard/distributed.py`; needs the `distributed` extra).
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import sys
from pathlib import Path


def add_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("leaderboard", help="evaluate agents on the fixed suites; write LEADERBOARD.md, leaderboard.csv, plots",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", nargs="+", default=None, metavar="NAME", help="suites to run (default: all in the config)")
    p.add_argument("--envs", nargs="+", default=None, metavar="ID", help="env IDs (default: every env with an applicable agent)")
    p.add_argument("--agents", nargs="+", default=None, metavar="NAME", help="agent names (default: every applicable classical and learned agent)")
    p.add_argument("--episodes", type=int, default=None, metavar="N", help="random starts per env besides the named cases (default: from the config)")
    p.add_argument("--out", type=Path, default=Path("leaderboard"), help="output directory (default: leaderboard/)")
    p.add_argument("--config", type=Path, default=None, help="suites YAML (default: configs/leaderboard.yaml)")
    p.add_argument(
        "--plugin", nargs="+", default=[], metavar="MODULE", help="import MODULE (or MODULE:FUNCTION, then call it) first, e.g. to register your own agents"
    )
    p.add_argument("--include-builtins", action="store_true", help="also evaluate the builtin zero and random agents")
    p.add_argument(
        "--full", action="store_true", help="the full run: also the envs and agents the config keeps out of the default run (in_default_run, full_run_agents)"
    )
    p.add_argument("--force", action="store_true", help="recompute every cell even if a valid one exists")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="run each cell as a Ray task: alone, on a new local Ray instance with this machine's CPUs; with "
        "ADDRESS ('auto' or HOST:PORT of `ray start --head`), on that cluster (needs the distributed extra)",
    )
    return p


def load_plugin(spec: str) -> None:
    """Import MODULE, or import MODULE and call FUNCTION() for MODULE:FUNCTION."""
    mod_name, _, func = spec.partition(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ValueError(f"--plugin {spec!r}: module {mod_name!r} cannot be imported: {exc}") from exc
    if func:
        fn = getattr(mod, func, None)
        if not callable(fn):
            raise ValueError(f"--plugin {spec!r}: {mod_name} has no function {func!r}")
        fn()


def canonical_command(args: argparse.Namespace) -> str:
    """The command line that reproduces this run (non-default options only)."""
    parts = ["nonholonomic-envs", "leaderboard"]
    for flag, value in (("--suite", args.suite), ("--envs", args.envs), ("--agents", args.agents), ("--plugin", args.plugin or None)):
        if value:
            parts += [flag, *value]
    if args.episodes is not None:
        parts += ["--episodes", str(args.episodes)]
    if args.config is not None:
        parts += ["--config", str(args.config)]
    if args.include_builtins:
        parts.append("--include-builtins")
    if args.full:
        parts.append("--full")
    if str(args.out) != "leaderboard":
        parts += ["--out", str(args.out)]
    return " ".join(shlex.quote(p) for p in parts)


def run(args: argparse.Namespace) -> int:
    import nonholonomic_envs  # noqa: F401
    from baselines.leaderboard.report import write_report
    from baselines.leaderboard.runner import run_leaderboard
    from baselines.leaderboard.suites import load_config

    for spec in args.plugin:
        load_plugin(spec)
    if args.episodes is not None and args.episodes < 0:
        raise ValueError(f"--episodes must be >= 0, got {args.episodes}")
    ray_address: str | None | bool = False if args.ray is None else (args.ray or None)
    if ray_address is not False:
        from baselines.leaderboard.distributed import require_ray

        require_ray()  # a clear error before any work when the extra is not installed
    config = load_config(args.config)
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    try:
        cells, stats = run_leaderboard(
            config,
            args.out,
            env_ids=args.envs,
            agent_names=args.agents,
            suites=args.suite,
            episodes=args.episodes,
            include_builtins=args.include_builtins,
            progress=not args.no_progress,
            force=args.force,
            log=log,
            ray_address=ray_address,
            plugins=args.plugin,
            full=args.full,
        )
    except RuntimeError as exc:
        from baselines.leaderboard.distributed import ClusterError

        if not isinstance(exc, ClusterError):
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1
    for note in stats.notes:
        log(f"note: {note}")
    if not cells:
        raise ValueError("no cells to evaluate (no applicable agents for the selected envs); see `nonholonomic-envs list`")
    command = canonical_command(args)
    paths = write_report(cells, stats.specs, args.out, plots=not args.no_plots, command=command)
    failed = [c for c in cells if not c.ok]
    print(
        f"{len(cells)} cells ({len(stats.computed)} computed, {len(stats.reused)} reused"
        + (f", {len(stats.recomputed)} stale or corrupt recomputed" if stats.recomputed else "")
        + f") in {stats.wall_time:.1f} s; wrote {paths['markdown']}, {paths['csv']} and {paths['excerpt']}"
    )
    for c in failed:
        print(f"warning: {c.env_id} {c.agent} {c.suite}: agent failed: {c.payload['message'].splitlines()[0]}", file=sys.stderr)
    return 0
