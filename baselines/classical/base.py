"""Shared machinery of the classical reference agents.

* `decode_error`: the goal-frame configuration error e (B, n) read back from an observation
  by the envs' own codec (`nonholonomic_envs.envs.observation`: every angle coordinate
  arrives as (cos, sin); clock features, if any, follow it and are ignored here: agents
  keep their own clock).
* `scale_to_bounds`: input saturation by *uniform scaling*. For a driftless system
  qdot = G(q) u, replacing u by u / s (s >= 1) is a reparametrization of time: the
  closed-loop path of a static law is unchanged, only traversed more slowly, and a
  Lyapunov function that decreased still decreases. Clipping each input separately would
  instead bend the path. This is how every classical agent here respects `u_max`.
* `ClassicalAgent`: base class with a per-env step counter (the agent's own clock,
  t = k dt since the episode start; reset on `episode_start`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from baselines.agents import Agent, EnvConstants
from nonholonomic_envs.envs.observation import decode_angles

__all__ = ["wrap", "decode_error", "scale_to_bounds", "ClassicalAgent"]


def wrap(a: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def decode_error(obs: np.ndarray, angle_mask: Sequence[bool]) -> np.ndarray:
    """The goal-frame error e (B, n) of observations (B, >= encoded_dim): the shared decoder
    `decode_angles` on their leading entries (what follows, e.g. clock features, is ignored)."""
    return decode_angles(obs, angle_mask, trailing=True)


def scale_to_bounds(u: np.ndarray, u_max: np.ndarray) -> np.ndarray:
    """u / max(1, max_i |u_i| / u_max_i), row-wise: saturation as a slow-down, not a clip."""
    u = np.asarray(u, dtype=float)
    ratio = np.max(np.abs(u) / np.asarray(u_max, dtype=float), axis=-1, keepdims=True)
    return u / np.maximum(ratio, 1.0)


class ClassicalAgent(Agent):
    """Base of the classical agents: decodes e, keeps a per-env clock, scales to u_max.

    Subclasses implement `control(e, t) -> u` on batches (e: (B, n), t: (B,)), a pure
    function of the error, the time and the agent's per-env state; state transitions (a
    switching mode, a stage, a plan made at the first step) go in `update(e, t)`, called once
    per step before `control`. Keeping `control` pure lets a dynamic-level wrapper
    differentiate the law along the motion (`lift.LiftAgent`). Per-env state is allocated in
    `allocate` and cleared in `reset_envs`.
    """

    kind = "classical"

    def __init__(self, constants: EnvConstants) -> None:
        super().__init__(constants)
        self.dt = float(constants.dt)
        self.steps = np.zeros(0, dtype=np.int64)

    def allocate(self, n_envs: int) -> None:
        super().allocate(n_envs)
        self.steps = np.zeros(n_envs, dtype=np.int64)

    def reset_envs(self, mask: np.ndarray) -> None:
        self.steps[mask] = 0

    @property
    def t(self) -> np.ndarray:
        """Time since each env's episode start (s), at the start of the current step."""
        return self.steps * self.dt

    def decode(self, obs: np.ndarray) -> np.ndarray:
        return decode_error(obs, self.constants.angle_mask)

    def update(self, e: np.ndarray, t: np.ndarray) -> None:
        """Advance the per-env discrete state (mode, stage, plan) given the current error."""

    def control(self, e: np.ndarray, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def act(self, obs: np.ndarray) -> np.ndarray:
        e = self.decode(obs)
        self.update(e, self.t)
        u = self.control(e, self.t)
        self.steps += 1
        return scale_to_bounds(u, self.constants.u_max)
