"""`nonholonomic-envs rollout ENV_ID --agent NAME` with every registered agent.

The env-side command (`nonholonomic_envs.cli.rollout`: same options, episode, plot and video)
with `baselines.agents.make_agent` building the agent.
"""

from __future__ import annotations

import argparse

from nonholonomic_envs.cli import rollout as env_rollout

__all__ = ["add_parser", "run"]

add_parser = env_rollout.add_parser


def run(args: argparse.Namespace) -> int:
    from baselines.agents import make_agent

    return env_rollout.run(args, make_agent=make_agent)
