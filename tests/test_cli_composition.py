"""The console script `nonholonomic-envs` is `baselines.cli.main`: the env-side commands of
`nonholonomic_envs.cli` (list, rollout, analyze) and the baselines ones, with the same
options; the env-side entry runs alone and names baselines for an agent command."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import tomllib

from nonholonomic_envs import cli as env_cli
from nonholonomic_envs.cli.rollout import PlainInputs, run_episode

ROOT = Path(__file__).resolve().parents[1]
ALL_COMMANDS = ["list", "rollout", "agents", "analyze", "reproduce", "leaderboard", "train", "sweep", "dataset"]


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def _options(parser: argparse.ArgumentParser) -> list[tuple]:
    return [(tuple(a.option_strings), a.dest, a.default, a.nargs, a.required, a.help) for a in parser._actions]


def _console_main():
    target = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["nonholonomic-envs"]
    mod, _, func = target.partition(":")
    return importlib.import_module(mod), getattr(importlib.import_module(mod), func)


def test_the_console_script_has_every_command_in_order():
    mod, main = _console_main()
    assert mod.__name__ == "baselines.cli" and main is mod.main
    assert list(_subparsers(mod.build_parser())) == ALL_COMMANDS


def test_env_side_commands_are_the_same_in_both_parsers():
    from baselines import cli as full_cli

    full, env = _subparsers(full_cli.build_parser()), _subparsers(env_cli.build_parser())
    assert list(env) == ["list", "rollout", "analyze"]
    assert set(env) | set(env_cli.BASELINES_COMMANDS) == set(ALL_COMMANDS) and not set(env) & set(env_cli.BASELINES_COMMANDS)
    for name in env:
        assert _options(full[name]) == _options(env[name]), name


@pytest.mark.parametrize("command", env_cli.BASELINES_COMMANDS)
def test_env_side_entry_names_baselines_for_an_agent_command(command, capsys):
    assert env_cli.main([command, "--help"]) == 2
    err = capsys.readouterr().err
    assert f"`{command}` is a command of the baselines package" in err and f"`python -m baselines.cli {command} ...`" in err


def test_env_side_help_lists_the_baselines_commands(capsys):
    with pytest.raises(SystemExit):
        env_cli.main(["--help"])
    out = " ".join(capsys.readouterr().out.split())  # argparse wraps the epilog
    assert "{list,rollout,analyze}" in out and "train, sweep, dataset are in the baselines package" in out


@pytest.mark.parametrize("env_id, kwargs", [("Unicycle-v0", {}), ("CarLike-v0", {}), ("Unicycle-v0", {"order": 2}), ("SpaceRobot-v0", {})])
@pytest.mark.parametrize("name", ["zero", "random"])
def test_plain_inputs_are_the_builtin_agents(env_id, kwargs, name):
    """Without baselines, rollout's zero and random give the same episode as the agents of those names."""
    from baselines.agents import make_agent

    runs = []
    for make in (PlainInputs, make_agent):
        env = gym.make(env_id, **kwargs)
        runs.append(run_episode(env, make(name, env), seed=3, steps=25))
        env.close()
    for key in ("q", "u", "error", "is_success"):
        assert np.array_equal(runs[0][key], runs[1][key]), key


def test_rollout_with_an_agent_through_the_console_script(capsys):
    _, main = _console_main()
    assert main(["rollout", "Unicycle-v0", "--agent", "polar", "--steps", "200"]) == 0
    out = capsys.readouterr().out
    assert "Unicycle-v0 agent=polar seed=0:" in out and "success True" in out
    assert env_cli.main(["rollout", "Unicycle-v0", "--agent", "polar", "--steps", "2"]) == 2
    err = capsys.readouterr().err
    assert "unknown agent 'polar' without the baselines package" in err and "python -m baselines.cli rollout" in err
    assert main(["rollout", "Unicycle-v0", "--agent", "nope", "--steps", "2"]) == 2
    assert "unknown agent 'nope'; available:" in capsys.readouterr().err  # the registry's own message


def test_python_m_baselines_cli():
    r = subprocess.run([sys.executable, "-m", "baselines.cli", "agents", "--env", "PPR-v0"], capture_output=True, text=True, check=True, cwd=ROOT)
    assert "holonomy" in r.stdout and "samson" not in r.stdout
