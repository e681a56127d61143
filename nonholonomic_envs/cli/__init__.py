"""The env-side `nonholonomic-envs` commands: list, rollout, analyze.

Each subcommand lives in a module with two functions, `add_parser(subparsers)` and
`run(args) -> int`; `SUBCOMMANDS` lists this package's in help order. `main` (also
`python -m nonholonomic_envs.cli`) runs them alone, without the baselines package: the
console script `nonholonomic-envs` is `baselines.cli.main`, which builds the same parser
over these commands and the baselines ones (`BASELINES_COMMANDS`: agents, training, the
leaderboard, datasets). Here those are a clear error naming the package.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Sequence

__all__ = ["main", "build_parser", "SUBCOMMANDS", "BASELINES_COMMANDS"]

SUBCOMMANDS = ["list_envs", "rollout", "analyze"]

#: the commands of `baselines.cli` (they need the agents, SB3 or Minari)
BASELINES_COMMANDS = ("agents", "reproduce", "leaderboard", "train", "sweep", "dataset")

DESCRIPTION = "Gymnasium envs for nonholonomic mechanical systems (De Luca & Oriolo, ch. 7)."


def build_parser(commands: Sequence[str] | None = None, epilog: str | None = None) -> argparse.ArgumentParser:
    """The parser over the subcommand modules `commands` (full module names, in help order;
    default: this package's `SUBCOMMANDS`)."""
    if commands is None:
        commands = [f"{__name__}.{name}" for name in SUBCOMMANDS]
    parser = argparse.ArgumentParser(prog="nonholonomic-envs", description=DESCRIPTION, epilog=epilog)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in commands:
        mod = importlib.import_module(name)
        p = mod.add_parser(sub)
        p.set_defaults(_run=mod.run)
    return parser


def _baselines_command(argv: Sequence[str]) -> str | None:
    """The baselines command `argv` asks for, if any (the first argument that is not an option)."""
    cmd = next((a for a in argv if not a.startswith("-")), None)
    return cmd if cmd in BASELINES_COMMANDS else None


def main(argv: list[str] | None = None, commands: Sequence[str] | None = None) -> int:
    """Run one command line; `commands` as in `build_parser` (default: the env-side ones)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if commands is None:
        cmd = _baselines_command(argv)
        if cmd is not None:
            print(f"error: `{cmd}` is a command of the baselines package (agents, training, the leaderboard, datasets), "
                  f"not of nonholonomic_envs: run `nonholonomic-envs {cmd} ...` (the console script) or `python -m baselines.cli {cmd} ...` "
                  "with baselines installed", file=sys.stderr)
            return 2
        parser = build_parser(epilog="The commands " + ", ".join(BASELINES_COMMANDS) + " are in the baselines package "
                                     "(the `nonholonomic-envs` console script, `python -m baselines.cli`).")
    else:
        parser = build_parser(commands)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
