"""Policy features for goal-conditioned envs: the goal-frame error of an SE(2) pose.

The unicycle and the car-like robot are invariant under planar rigid motions (section 7.2:
their kinematic models (7.12), (7.13) do not depend on the position, and the heading enters
only through the rotation R(theta)): a motion that reaches goal g from q reaches g' = h g from
h q for every h in SE(2). A policy of the goal-frame error

    e = (R(theta_g)^T (p - p_g), theta - theta_g),   p = (x, y),

inherits that symmetry, so what it learns for one goal holds for every goal, and Hindsight
Experience Replay's relabelled goals all teach the same map. This is what the non-goal envs
observe already (`observation.encode_angles` of the task's goal-frame error); here the policy
computes it from the goal-env Dict observation itself.

`GoalFrameExtractor` is an SB3 features extractor for `MultiInputPolicy`: from
`achieved_goal` and `desired_goal` (encoded as in `envs.goal`: x, y, cos theta, sin theta,
then the other coordinates, angles as (cos, sin)) it computes

    [e_x, e_y, cos(theta - theta_g), sin(theta - theta_g), achieved[4:], desired[4:], observation[g:]]

(the other coordinates, e.g. the car's steering angle, are body quantities: both are kept;
`observation[g:]` are the clock features, if any). Use it in a config as
`policy_kwargs: "dict(net_arch=[64, 64], features_extractor_class=GoalFrameExtractor)"`.
"""

from __future__ import annotations

import gymnasium as gym
import torch as th
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["GoalFrameExtractor", "goal_frame_features"]


def goal_frame_features(achieved: th.Tensor, desired: th.Tensor, observation: th.Tensor) -> th.Tensor:
    """The features of the module docstring, batched over the leading axis."""
    dx, dy = achieved[:, 0] - desired[:, 0], achieved[:, 1] - desired[:, 1]
    c, s = achieved[:, 2], achieved[:, 3]
    cg, sg = desired[:, 2], desired[:, 3]
    ex = cg * dx + sg * dy
    ey = -sg * dx + cg * dy
    ce = c * cg + s * sg          # cos(theta - theta_g)
    se = s * cg - c * sg          # sin(theta - theta_g)
    g = achieved.shape[1]
    parts = [th.stack([ex, ey, ce, se], dim=1), achieved[:, 4:], desired[:, 4:], observation[:, g:]]
    return th.cat(parts, dim=1)


class GoalFrameExtractor(BaseFeaturesExtractor):
    """SB3 features extractor: the SE(2) goal-frame error of a goal-env Dict observation."""

    def __init__(self, observation_space: gym.spaces.Dict) -> None:
        for key in ("observation", "achieved_goal", "desired_goal"):
            if key not in observation_space.spaces:
                raise ValueError(f"GoalFrameExtractor needs a goal-env Dict observation with {key!r}, got keys {list(observation_space.spaces)}")
        g = observation_space["achieved_goal"].shape[0]
        o = observation_space["observation"].shape[0]
        if g < 4 or observation_space["desired_goal"].shape[0] != g or o < g:
            raise ValueError(f"GoalFrameExtractor needs goals encoded as (x, y, cos theta, sin theta, ...) (>= 4 entries), got {g}")
        super().__init__(observation_space, features_dim=4 + 2 * (g - 4) + (o - g))

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return goal_frame_features(observations["achieved_goal"], observations["desired_goal"], observations["observation"])
