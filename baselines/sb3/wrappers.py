"""Gymnasium wrappers used for training; each is named in a config's `env_wrapper` list
(rl-zoo3's format), so `nonholonomic-envs train` and `python -m rl_zoo3.train` build the
same training env.

* `UnitActions`: the policy acts in [-1, 1]^m, mapped affinely to [-u_max, u_max]. PPO's
  Gaussian policy starts with unit standard deviation, and SAC/TD3 squash to [-1, 1]
  anyway; with this wrapper one set of hyperparameters fits every env. A learned agent
  (`baselines.sb3.agent.LearnedAgent`) maps the policy's output back to physical inputs.
* `ShapedReward`: training-only reward shaping, r' = r - step_penalty + success_bonus *
  info["is_success"]. With termination on success, a constant step penalty makes the
  return a (discounted) time-to-goal, which keeps rewarding precision where the quadratic
  cost -dt e^T W e has become flat (|e| ~ pos_tol). Success is judged by the env's own
  test, so evaluation (which reads `info["is_success"]`) is unaffected.
* `PotentialShaping`: training-only potential-based shaping (Ng, Harada & Russell 1999),
  r' = r + gamma Phi(s') - Phi(s) with Phi = -weight (error / scale)^power; at a
  terminal step (success) Phi(s') = 0. It leaves the optimal policies of the discounted
  task unchanged while giving a dense signal toward the goal; power < 1 keeps the
  gradient alive near the goal (see docs/training.md).
* `FixedSeedResets`: every reset uses the next seed of a fixed list (`rewind()` restarts
  it), which makes an evaluation set a fixed, reproducible set of (start, goal) pairs.
"""

from __future__ import annotations

from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RescaleAction

__all__ = ["UnitActions", "ShapedReward", "GoalShapedReward", "RewardShaping", "PotentialShaping", "Potential", "FixedSeedResets",
           "unit_to_physical", "INFERENCE_NEUTRAL"]


def unit_to_physical(a: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Map actions in [-1, 1] to [low, high] (as `UnitActions` does), batched."""
    a = np.clip(np.asarray(a, dtype=float), -1.0, 1.0)
    return low + (a + 1.0) * 0.5 * (high - low)


class RewardShaping:
    """The shaping of `ShapedReward` as a batched function (r, error, is_success) -> r'.

    One implementation for the per-env wrapper and the batched vector wrapper
    (`baselines.sb3.vec_wrappers`), so both give the same rewards.
    """

    def __init__(self, step_penalty: float = 0.0, success_bonus: float = 0.0, log_weight: float = 0.0,
                 log_scale: float = 0.05, alive_bonus: float = 0.0) -> None:
        for name, v in (("step_penalty", step_penalty), ("success_bonus", success_bonus), ("log_weight", log_weight),
                        ("alive_bonus", alive_bonus)):
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not np.isfinite(log_scale) or log_scale <= 0:
            raise ValueError(f"log_scale must be a finite number > 0, got {log_scale!r}")
        self.step_penalty = float(step_penalty)
        self.alive_bonus = float(alive_bonus)
        self.success_bonus = float(success_bonus)
        self.log_weight = float(log_weight)
        self.log_scale = float(log_scale)

    def __call__(self, r: np.ndarray, error: np.ndarray, is_success: np.ndarray) -> np.ndarray:
        r = np.asarray(r, dtype=np.float64) - self.step_penalty + self.alive_bonus
        if self.log_weight:
            r = r - self.log_weight * np.log1p(np.asarray(error, dtype=np.float64) / self.log_scale)
        return r + self.success_bonus * np.asarray(is_success, dtype=np.float64)


class UnitActions(RescaleAction):
    """Action space [-1, 1]^m, rescaled affinely to the env's bounds."""

    #: batched twin in baselines.sb3.vec_wrappers (for the native vector env)
    vec_wrapper = "VecUnitActions"

    def __init__(self, env: gym.Env) -> None:
        shape = env.action_space.shape
        super().__init__(env, min_action=np.full(shape, -1.0, np.float32), max_action=np.full(shape, 1.0, np.float32))


class ShapedReward(gym.Wrapper):
    """r' = r - step_penalty + alive_bonus - log_weight * log(1 + error / log_scale) + success_bonus * is_success.

    Training only. `error` is the env's `info["error"]` (|e|_2 of the goal-frame error, angles
    in rad). The log term is sharp near the goal (slope log_weight / log_scale at error 0,
    where the env's quadratic cost has slope 0), so the last centimetres keep paying.
    """

    def __init__(self, env: gym.Env, step_penalty: float = 0.0, success_bonus: float = 0.0, log_weight: float = 0.0,
                 log_scale: float = 0.05, alive_bonus: float = 0.0) -> None:
        super().__init__(env)
        if hasattr(env.unwrapped, "compute_reward"):
            raise ValueError("ShapedReward cannot wrap a goal-conditioned env: its reward must stay compute_reward(...) for HER")
        self.shaping = RewardShaping(step_penalty, success_bonus, log_weight, log_scale, alive_bonus)

    vec_wrapper = "VecShapedReward"

    def step(self, action: Any):
        obs, r, term, trunc, info = self.env.step(action)
        # from the float32 reward (what SB3 stores anyway), so that VecShapedReward over the
        # native adapter, which returns float32 rewards, rounds alike
        r = float(self.shaping(np.float64(np.float32(r)), np.float64(info["error"]), np.bool_(info.get("is_success", False))))
        return obs, r, term, trunc, info


class GoalShapedReward(gym.Wrapper):
    """`ShapedReward` for goal-conditioned envs, as a function of the goals, so HER can relabel it.

    r' = shaping(compute_reward(ag, dg, info), |e(ag, dg)|, success(ag, dg)) with the terms of
    `RewardShaping`; `compute_reward` is replaced by the same function, so a relabelled
    transition (same achieved goal, another desired goal) gets the shaped reward of that goal,
    and the step reward is, as for the bare env, `compute_reward` of the step's own observation.
    Training only.
    """

    vec_wrapper = "VecGoalShapedReward"

    def __init__(self, env: gym.Env, step_penalty: float = 0.0, success_bonus: float = 0.0, log_weight: float = 0.0,
                 log_scale: float = 0.05, alive_bonus: float = 0.0) -> None:
        super().__init__(env)
        if not hasattr(env.unwrapped, "compute_reward"):
            raise ValueError("GoalShapedReward needs a goal-conditioned env (goal_conditioned=True); use ShapedReward otherwise")
        self.shaping = RewardShaping(step_penalty, success_bonus, log_weight, log_scale, alive_bonus)

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> Any:
        base = self.env.unwrapped.compute_reward(achieved_goal, desired_goal, info)
        error, success = self.env.unwrapped.goal_distance(achieved_goal, desired_goal)
        r = self.shaping(base, error, success)
        return float(r) if np.ndim(r) == 0 else r

    def step(self, action: Any):
        obs, _, term, trunc, info = self.env.step(action)
        return obs, float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info)), term, trunc, info


class Potential:
    """Phi(error) = -weight (error / scale)^power, batched; the shaping term of `PotentialShaping`."""

    def __init__(self, gamma: float, weight: float = 1.0, scale: float = 1.0, power: float = 0.5) -> None:
        for name, v in (("gamma", gamma), ("weight", weight), ("scale", scale), ("power", power)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if not 0 < gamma <= 1:
            raise ValueError(f"gamma must be in (0, 1], got {gamma!r}")
        if weight < 0:
            raise ValueError(f"weight must be >= 0, got {weight!r}")
        if scale <= 0 or power <= 0:
            raise ValueError(f"scale and power must be > 0, got scale={scale!r}, power={power!r}")
        self.gamma, self.weight, self.scale, self.power = float(gamma), float(weight), float(scale), float(power)

    def __call__(self, error: np.ndarray) -> np.ndarray:
        return -self.weight * (np.asarray(error, dtype=np.float64) / self.scale) ** self.power

    def shaping(self, error_before: np.ndarray, error_after: np.ndarray, terminated: np.ndarray) -> np.ndarray:
        """gamma Phi(s') - Phi(s), with Phi(s') = 0 where the episode terminated."""
        after = np.where(np.asarray(terminated, dtype=bool), 0.0, self(error_after))
        return self.gamma * after - self(error_before)


def current_error(env: gym.Env) -> float:
    """|e| of the env's current state (the value its info["error"] reports)."""
    u = env.unwrapped
    return float(u.task.error_norm(u.task.error(u.q, u.goal)))


class PotentialShaping(gym.Wrapper):
    """r' = r + gamma Phi(s') - Phi(s), Phi = -weight (error / scale)^power (training only).

    Phi(s) is read from the env's state before the step (so a start moved by a curriculum
    counts), Phi(s') from the step's info["error"]; Phi(s') = 0 at termination (success).
    gamma should be the algorithm's discount (then the optimal policies are unchanged).
    """

    vec_wrapper = "VecPotentialShaping"

    def __init__(self, env: gym.Env, gamma: float, weight: float = 1.0, scale: float = 1.0, power: float = 0.5) -> None:
        super().__init__(env)
        if hasattr(env.unwrapped, "compute_reward"):
            raise ValueError("PotentialShaping cannot wrap a goal-conditioned env: its reward must stay compute_reward(...) for HER")
        self.potential = Potential(gamma, weight, scale, power)

    def step(self, action: Any):
        before = current_error(self.env)
        obs, r, term, trunc, info = self.env.step(action)
        f = self.potential.shaping(np.float64(before), np.float64(info["error"]), np.bool_(term))
        # from the float32 reward, as the batched twin over the native adapter
        return obs, float(np.float64(np.float32(r)) + f), term, trunc, info


class FixedSeedResets(gym.Wrapper):
    """Reset k uses seeds[k mod len(seeds)], whatever seed the caller passes."""

    def __init__(self, env: gym.Env, seeds: Sequence[int]) -> None:
        super().__init__(env)
        if len(seeds) == 0:
            raise ValueError("seeds must not be empty")
        self.seeds = [int(s) for s in seeds]
        self._k = 0

    def rewind(self) -> None:
        self._k = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        s = self.seeds[self._k % len(self.seeds)]
        self._k += 1
        return self.env.reset(seed=s, options=options)


#: Wrappers that only change actions' units or the training reward: a policy trained
#: under them runs on the bare env (LearnedAgent undoes UnitActions).
INFERENCE_NEUTRAL = {"baselines.sb3.wrappers.UnitActions", "baselines.sb3.wrappers.ShapedReward",
                     "baselines.sb3.wrappers.GoalShapedReward", "baselines.sb3.wrappers.PotentialShaping"}
