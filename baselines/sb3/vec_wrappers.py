"""Batched twins of the training wrappers of `baselines.sb3.wrappers`, as SB3 `VecEnvWrapper`s.

`nonholonomic-envs train` steps the native vector env through the SB3 adapter
(`baselines.sb3.vec_adapter.NativeVecEnv`) by default; a native batch has no per-env gymnasium
wrappers, so each training wrapper named in a config's `env_wrapper` list (rl-zoo3's format)
declares its batched twin in the class attribute `vec_wrapper`, and `batched_wrapper` builds
it. The twins reuse the per-env code (`RewardShaping`, gymnasium's `rescale_box`), so the
two paths give the same transitions for the same seeds (tests/learned/test_sb3_vec_wrappers.py,
bitwise against DummyVecEnv over the per-env wrappers). rl-zoo3 and `train --vec dummy` keep
using the per-env wrappers.

* `VecUnitActions`: the policy acts in [-1, 1]^m, mapped affinely to the env's bounds.
* `VecShapedReward`: r' = r - step_penalty - log_weight log(1 + error / log_scale)
  + success_bonus is_success, from each sub-env's info of the step (for a sub-env whose
  episode ended and was reset in the same step, the info of its last step, as SB3's adapter
  and DummyVecEnv both give it).
* `VecGoalShapedReward` (goal-conditioned envs): the shaping as a function of (achieved goal,
  desired goal) on the step's reward and on `env_method("compute_reward", ...)`, which HER
  calls for relabelled goals.
* `VecPotentialShaping`: r' = r + gamma Phi(s') - Phi(s) (`Potential`), Phi(s) from the
  sub-envs' states before the step, Phi(s') from each sub-env's info of the step (its last
  step for a sub-env reset in the same step), 0 at termination.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.spaces import Box
from gymnasium.wrappers.utils import rescale_box
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn, VecEnvWrapper

from baselines.sb3.wrappers import Potential, RewardShaping

__all__ = ["VecUnitActions", "VecShapedReward", "VecGoalShapedReward", "VecPotentialShaping", "batched_wrapper", "OBS_PRESERVING"]


class VecUnitActions(VecEnvWrapper):
    """Action space [-1, 1]^m, rescaled affinely to the env's bounds (batched `UnitActions`)."""

    def __init__(self, venv: VecEnv) -> None:
        space = venv.action_space
        if not isinstance(space, Box):
            raise ValueError(f"VecUnitActions needs a Box action space, got {space}")
        # the same bounds and the same affine map as UnitActions (gymnasium's RescaleAction)
        unit, _, self._to_env = rescale_box(space, np.full(space.shape, -1.0, np.float32), np.full(space.shape, 1.0, np.float32))
        super().__init__(venv, action_space=unit)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(self._to_env(np.asarray(actions)))

    def reset(self):
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        return self.venv.step_wait()


class VecShapedReward(VecEnvWrapper):
    """Batched `ShapedReward`: the same `RewardShaping` on each sub-env's (r, error, is_success)."""

    def __init__(self, venv: VecEnv, step_penalty: float = 0.0, success_bonus: float = 0.0, log_weight: float = 0.0,
                 log_scale: float = 0.05, alive_bonus: float = 0.0) -> None:
        if _has_compute_reward(venv):
            raise ValueError("ShapedReward cannot wrap a goal-conditioned env: its reward must stay compute_reward(...) for HER")
        self.shaping = RewardShaping(step_penalty, success_bonus, log_weight, log_scale, alive_bonus)
        super().__init__(venv)

    def reset(self):
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        error = np.array([info["error"] for info in infos], dtype=np.float64)
        success = np.array([bool(info.get("is_success", False)) for info in infos])
        # from the float32 reward, as ShapedReward does, so both paths round alike
        shaped = self.shaping(np.asarray(rewards, dtype=np.float32).astype(np.float64), error, success)
        return obs, shaped.astype(np.float32), dones, infos


class VecGoalShapedReward(VecEnvWrapper):
    """Batched `GoalShapedReward`: the same `RewardShaping` of (compute_reward, |e|, success) of
    the goals, on each step and on HER's `env_method("compute_reward", ...)`."""

    def __init__(self, venv: VecEnv, step_penalty: float = 0.0, success_bonus: float = 0.0, log_weight: float = 0.0,
                 log_scale: float = 0.05, alive_bonus: float = 0.0) -> None:
        if not _has_compute_reward(venv):
            raise ValueError("GoalShapedReward needs a goal-conditioned env (goal_conditioned=True); use ShapedReward otherwise")
        self.shaping = RewardShaping(step_penalty, success_bonus, log_weight, log_scale, alive_bonus)
        super().__init__(venv)

    def reset(self):
        return self.venv.reset()

    def _terms(self, achieved: np.ndarray, desired: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.venv.env_method("goal_distance", achieved, desired, indices=[0])[0]

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        base = self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)
        if method_name != "compute_reward":
            return base
        achieved, desired = method_args[0], method_args[1]
        error, success = self._terms(np.asarray(achieved), np.asarray(desired))
        return [self.shaping(r, error, success) for r in base]

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        achieved, desired = np.array(obs["achieved_goal"], dtype=float), np.array(obs["desired_goal"], dtype=float)
        for i, info in enumerate(infos):  # a sub-env reset in this step: the goals of its last step
            last = info.get("terminal_observation")
            if last is not None:
                achieved[i], desired[i] = last["achieved_goal"], last["desired_goal"]
        error, success = self._terms(achieved, desired)
        shaped = self.shaping(np.asarray(rewards, dtype=np.float32).astype(np.float64), error, success)
        return obs, shaped.astype(np.float32), dones, infos


class VecPotentialShaping(VecEnvWrapper):
    """Batched `PotentialShaping`: the same `Potential` on each sub-env's error before/after the step."""

    def __init__(self, venv: VecEnv, gamma: float, weight: float = 1.0, scale: float = 1.0, power: float = 0.5) -> None:
        if _has_compute_reward(venv):
            raise ValueError("PotentialShaping cannot wrap a goal-conditioned env: its reward must stay compute_reward(...) for HER")
        self.potential = Potential(gamma, weight, scale, power)
        self._before: np.ndarray | None = None
        super().__init__(venv)

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        # the error of every sub-env's current state (a start a curriculum moved included)
        self._before = _current_errors(self.venv)
        self.venv.step_async(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        after = np.array([info["error"] for info in infos], dtype=np.float64)
        # terminated (not a time-limit truncation): SB3 marks the truncations in the info
        term = np.asarray(dones, dtype=bool) & ~np.array([bool(i.get("TimeLimit.truncated", False)) for i in infos])
        f = self.potential.shaping(self._before, after, term)
        return obs, (np.asarray(rewards, dtype=np.float32).astype(np.float64) + f).astype(np.float32), dones, infos


def _current_errors(venv: VecEnv) -> np.ndarray:
    """|e| of each sub-env's current state, from the native batch or DummyVecEnv underneath."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.sb3.vec_adapter import NativeVecEnv

    v = venv
    while not isinstance(v, (NativeVecEnv, DummyVecEnv)):
        v = getattr(v, "venv", None)
        if v is None:
            raise ValueError("VecPotentialShaping needs the native adapter or a DummyVecEnv underneath")
    if isinstance(v, NativeVecEnv):
        nv = v.venv
        task = nv.env.task
        return np.asarray(task.error_norm(task.error(nv._config(nv.state), nv.goal)), dtype=np.float64)
    from baselines.sb3.wrappers import current_error

    return np.array([current_error(e) for e in v.envs], dtype=np.float64)


#: VecEnv wrappers of this module that leave observations untouched
OBS_PRESERVING = frozenset({"VecUnitActions", "VecShapedReward", "VecGoalShapedReward", "VecPotentialShaping"})


def _has_compute_reward(venv: VecEnv) -> bool:
    try:
        return bool(venv.has_attr("compute_reward"))
    except Exception:  # noqa: BLE001 - a VecEnv without attribute access has no HER reward either
        return False


def batched_wrapper(cls: type, kwargs: dict[str, Any]):
    """The VecEnv wrapper factory twin of the per-env wrapper `cls` (its `vec_wrapper`)."""
    twin = getattr(cls, "vec_wrapper", None)
    if twin is None:
        raise ValueError(
            f"env_wrapper {cls.__module__}.{cls.__qualname__} has no batched twin (class attribute `vec_wrapper`), "
            "so it cannot wrap the native vector env; train with --vec dummy"
        )
    if isinstance(twin, str):
        twin = globals()[twin]
    return lambda venv: twin(venv, **kwargs)
