"""The `nonholonomic-envs` console script: the env-side commands and the baselines ones.

`nonholonomic_envs.cli` has the commands that need only the envs (list, rollout, analyze);
this package adds those that need the agents, SB3 or Minari (agents, reproduce,
leaderboard, train, sweep, dataset) and gives rollout every registered agent. Each
subcommand is a module with `add_parser(subparsers)` and `run(args) -> int`; `SUBCOMMANDS`
lists them (full module names) in help order.
"""

from __future__ import annotations

import argparse

from nonholonomic_envs import cli as env_cli

__all__ = ["main", "build_parser", "SUBCOMMANDS"]

SUBCOMMANDS = [
    "nonholonomic_envs.cli.list_envs",
    "baselines.cli.rollout",
    "baselines.cli.agents",
    "nonholonomic_envs.cli.analyze",
    "baselines.cli.reproduce",
    "baselines.cli.leaderboard",
    "baselines.cli.train",
    "baselines.cli.sweep",
    "baselines.cli.dataset",
]


def build_parser() -> argparse.ArgumentParser:
    return env_cli.build_parser(SUBCOMMANDS)


def main(argv: list[str] | None = None) -> int:
    return env_cli.main(argv, commands=SUBCOMMANDS)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
