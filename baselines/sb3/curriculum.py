"""A start-distribution curriculum for training: starts begin near the goal and widen.

`VecStartCurriculum` is an SB3 `VecEnvWrapper` (rl-zoo3's `vec_env_wrapper` key of a
config) over the training VecEnv. Every new episode's start is first drawn by the env from
its own default distribution (`reset`, or the autoreset of a finished episode); the wrapper
then moves it toward the episode's goal,

    q0' = wrap(goal + s * wrap(q0 - goal)),   s_i = distance scale (linear components of q),
                                              s_i = heading scale (angle components, task.angle_mask),

so at scale (1, 1) the start *is* the default draw and the curriculum ends on the env's own
distribution. (For second-order plants the moved start is at rest, as the env's own starts.)
The scales follow a schedule of stages [[distance, heading], ...]; the wrapper advances to the
next stage when the success rate (`info["is_success"]` at the end of an episode, the env's own
test) of the last `window` training episodes finished in the current stage reaches
`promote_at`. The schedule lives in the config:

    vec_env_wrapper:
      - baselines.sb3.curriculum.VecStartCurriculum:
          stages: [[0.1, 0.1], [0.3, 0.3], [0.6, 0.6], [1.0, 1.0]]
          promote_at: 0.8
          window: 256

Only training sees it: `nonholonomic-envs train` builds its evaluation env (and the final
evaluation on the fixed set, and the leaderboard its own envs) without `vec_env_wrapper`, so
evaluation always uses the env's default distribution and its tolerances. (rl-zoo3's own
runner applies `vec_env_wrapper` to its evaluation env as well.)

The training env must be the native batch (`baselines.sb3.vec_adapter.NativeVecEnv`) or
SB3's DummyVecEnv over registered envs, possibly under VecMonitor and the observation-
preserving training wrappers of `baselines.sb3.vec_wrappers`; the wrapper changes the
sub-envs' state rows and recomputes their observations with the env's own `observe`.
Goal-conditioned (Dict-observation) envs are refused: with HER the start distribution is
part of what the relabelled goals cover.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvStepReturn, VecEnvWrapper

from baselines.sb3.vec_adapter import NativeVecEnv

__all__ = ["StartSchedule", "VecStartCurriculum", "shrink_start"]


class StartSchedule:
    """Stages of (distance scale, heading scale) and the promotion rule (no env involved)."""

    def __init__(self, stages: Sequence[Sequence[float]], promote_at: float = 0.8, window: int = 256) -> None:
        try:
            arr = np.asarray(stages, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"stages must be a list of [distance_scale, heading_scale] pairs, got {stages!r}") from exc
        if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) == 0:
            raise ValueError(f"stages must be a non-empty list of [distance_scale, heading_scale] pairs, got {stages!r}")
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0) or np.any(arr > 1):
            raise ValueError(f"stages: every scale must be in (0, 1], got {arr.tolist()}")
        if np.any(np.diff(arr, axis=0) < 0):
            raise ValueError(f"stages must widen: each scale >= the previous stage's, got {arr.tolist()}")
        if not np.allclose(arr[-1], 1.0):
            raise ValueError(f"stages must end at [1.0, 1.0] (the env's own start distribution), got {arr[-1].tolist()}")
        if not (isinstance(promote_at, (int, float)) and 0 < promote_at <= 1):
            raise ValueError(f"promote_at must be in (0, 1], got {promote_at!r}")
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
            raise ValueError(f"window must be an integer >= 1, got {window!r}")
        self.stages = arr
        self.promote_at = float(promote_at)
        self.window = int(window)
        self.stage = 0
        self._recent: deque[bool] = deque(maxlen=self.window)
        self.episodes = 0
        #: (episodes finished so far, stage entered) for every promotion, (0, 0) first
        self.history: list[tuple[int, int]] = [(0, 0)]

    @property
    def scales(self) -> tuple[float, float]:
        d, h = self.stages[self.stage]
        return float(d), float(h)

    @property
    def final(self) -> bool:
        return self.stage == len(self.stages) - 1

    def success_rate(self) -> float | None:
        """Success rate of the last `window` episodes of this stage (None before `window`)."""
        return float(np.mean(self._recent)) if len(self._recent) == self.window else None

    def record(self, successes: Sequence[bool]) -> bool:
        """Count finished episodes (in order); True if the stage advanced. At most one
        promotion per call, and the window restarts at each stage."""
        promoted = False
        for s in successes:
            self.episodes += 1
            self._recent.append(bool(s))
            rate = self.success_rate()
            if not promoted and not self.final and rate is not None and rate >= self.promote_at:
                self.stage += 1
                self._recent.clear()
                self.history.append((self.episodes, self.stage))
                promoted = True
        return promoted


def shrink_start(q: np.ndarray, goal: np.ndarray, angle_mask: np.ndarray, distance_scale: float, heading_scale: float,
                 wrap) -> np.ndarray:
    """q' = wrap(goal + s * wrap(q - goal)) with s = distance_scale on linear components and
    heading_scale on angle components, batched over leading axes."""
    s = np.where(np.asarray(angle_mask, dtype=bool), heading_scale, distance_scale)
    d = wrap(np.asarray(q, dtype=float) - goal)
    return wrap(goal + s * d)


class VecStartCurriculum(VecEnvWrapper):
    """The start curriculum as a VecEnv wrapper; see the module docstring."""

    def __init__(self, venv: VecEnv, stages: Sequence[Sequence[float]], promote_at: float = 0.8, window: int = 256,
                 verbose: int = 1) -> None:
        super().__init__(venv)
        self.verbose = int(verbose)
        self.schedule = StartSchedule(stages, promote_at, window)
        self._base = _base_env(venv)
        if isinstance(self.observation_space, __import__("gymnasium").spaces.Dict):
            raise ValueError("VecStartCurriculum does not apply to goal-conditioned (Dict-observation) envs")

    # ----- the sub-envs' states ---------------------------------------------------------------
    def _proto(self):
        """The env whose system / task / observe describe every sub-env."""
        if isinstance(self._base, NativeVecEnv):
            return self._base.venv.env
        return self._base.envs[0].unwrapped

    def _rows(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if isinstance(self._base, NativeVecEnv):
            nv = self._base.venv
            return nv.state[idx], nv.goal[idx], nv.t[idx]
        envs = [self._base.envs[i].unwrapped for i in idx]
        return (np.stack([e.state for e in envs]), np.stack([e.goal for e in envs]), np.array([e.t for e in envs], dtype=float))

    def _set_state(self, idx: np.ndarray, state: np.ndarray) -> None:
        if isinstance(self._base, NativeVecEnv):
            self._base.venv.state[idx] = state
        else:
            for j, i in enumerate(idx):
                self._base.envs[i].unwrapped.state = np.array(state[j])

    def _apply(self, idx: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Move the starts of sub-envs idx toward their goals; their new observations in obs."""
        d, h = self.schedule.scales
        if len(idx) == 0 or (d == 1.0 and h == 1.0):
            return obs
        env = self._proto()
        state, goal, t = self._rows(idx)
        order = getattr(env, "order", 1)
        q = state if order == 1 else env.plant.configuration(state)
        q_new = shrink_start(q, goal, env.task.angle_mask, d, h, env.system.wrap)
        # second-order plants start at rest, as the env's own starts (NonholonomicEnv._lift)
        new_state = q_new if order == 1 else np.stack([env.plant.join(qi) for qi in q_new])
        self._set_state(idx, new_state)
        obs = np.array(obs, copy=True)
        obs[idx] = env.observe(new_state, goal, t)
        return obs

    # ----- VecEnv API -------------------------------------------------------------------------
    def reset(self):
        obs = self.venv.reset()
        return self._apply(np.arange(self.num_envs), obs)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        if np.any(dones):
            idx = np.flatnonzero(dones)
            if self.schedule.record([bool(infos[i].get("is_success", False)) for i in idx]) and self.verbose:
                sc = self.schedule
                print(f"VecStartCurriculum: stage {sc.stage} {list(sc.scales)} after {sc.episodes} training episodes", flush=True)
            obs = self._apply(idx, obs)
        return obs, rewards, dones, infos


def _base_env(venv: VecEnv) -> NativeVecEnv | DummyVecEnv:
    """The NativeVecEnv / DummyVecEnv under observation-preserving wrappers (else ValueError)."""
    from baselines.sb3.vec_wrappers import OBS_PRESERVING

    v = venv
    while True:
        if isinstance(v, (NativeVecEnv, DummyVecEnv)):
            return v
        if isinstance(v, VecMonitor) or type(v).__name__ in OBS_PRESERVING:
            v = v.venv
            continue
        raise ValueError(
            f"VecStartCurriculum must wrap the native adapter or a DummyVecEnv under VecMonitor and the training "
            f"wrappers {sorted(OBS_PRESERVING)}; found {type(v).__name__} (put it first in vec_env_wrapper, "
            "below VecNormalize)"
        )


def curriculum_of(venv: VecEnv) -> VecStartCurriculum | None:
    """The curriculum wrapper in a VecEnv chain, if any."""
    v: Any = venv
    while v is not None:
        if isinstance(v, VecStartCurriculum):
            return v
        v = getattr(v, "venv", None)
    return None
