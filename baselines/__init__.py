"""Reference agents (classical and learned), SB3 training and the leaderboard.

`make_agent(name, env)` builds any registered agent for an env; every agent has SB3's
`predict(observation, state=None, episode_start=None, deterministic=True)` interface.
"""

from baselines.agents import Agent, EnvConstants, agent_names, make_agent, register_agent

__all__ = ["Agent", "EnvConstants", "agent_names", "make_agent", "register_agent"]
