"""Goal-conditioned mode of every env: `gym.make(ID, goal_conditioned=True)`.

The observation becomes Gymnasium-Robotics' goal-env Dict

    {"observation": encode(q) [+ clock features], "achieved_goal": encode(q), "desired_goal": encode(q_f)}

where `encode` replaces every angle coordinate of a configuration by (cos, sin) (the
convention of `observation.encode_angles`), so that goal distances wrap correctly: a heading of
pi - 0.01 and one of -pi + 0.01 are 0.02 rad apart, not 2 pi - 0.02. The policy input is
goal-independent except for `desired_goal`, as Hindsight Experience Replay (HER) needs: a
relabelled transition (same observation, different desired goal) is still a valid one.

`compute_reward(achieved_goal, desired_goal, info)` decodes both goals back to
configurations (angles by atan2) and evaluates the *task's own* error, success test and
reward on them - the same functions the non-goal env uses - so it is exact, batched over
any leading shape ((g,) or (B, g), as SB3's `HerReplayBuffer` calls it), and the step reward
is, by construction, `compute_reward` of the step's own observation.

Options (env options, validated at `make` time):
    goal_conditioned (bool, default False): switch the mode on.
    reward_type ("dense" | "sparse", default "dense"):
        dense:  the task reward r = -dt (e^T W e + c_u |u / u_max|^2) - P [out of bounds]
                (see `tasks.PointStabilization`). The input term needs the applied input,
                read from `info["u"]` (the env puts it there); where an info has no "u"
                (SB3's HER passes empty infos unless `copy_info_dict=True`) the input term
                is 0, i.e. the relabelled reward is the goal-dependent part only.
        sparse: r = -1 while the task's success test fails, 0 when it holds (Fetch
                convention), minus P when the achieved configuration is out of bounds (P =
                `out_of_bounds_penalty`; out-of-bounds is a function of the achieved
                goal, so it survives relabelling). Keep P above the number of steps of an
                episode so that leaving the arena never beats staying in it.

Defaults that change in goal-conditioned mode (both documented in every env's spec):
    * goals are random: unless `goal`, or `goal_low`/`goal_high`, is given, the goal is
      drawn uniformly from the start box (`start_low`, `start_high`) at each reset;
    * `terminate_on_success` defaults to False (pass True to override): HER relabels the
      goal of stored transitions, so a termination that depends on the original goal would
      be wrong for the relabelled ones; episodes end on the time limit (or out of bounds,
      which does not depend on the goal), and `info["is_success"]` of the last step says
      whether the goal is held at the end.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
from gymnasium import spaces

from nonholonomic_envs.envs.observation import decode_angles, encode_angles, encoded_dim

if TYPE_CHECKING:  # pragma: no cover
    from nonholonomic_envs.envs.core import NonholonomicEnv

__all__ = ["GOAL_OPTIONS", "REWARD_TYPES", "GoalMode", "decode_angles", "split_goal_options"]

GOAL_OPTIONS = ("goal_conditioned", "reward_type")
REWARD_TYPES = ("dense", "sparse")


def split_goal_options(env_kw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(goal options, remaining env options) of an env-options dict."""
    goal_kw = {k: v for k, v in env_kw.items() if k in GOAL_OPTIONS}
    rest = {k: v for k, v in env_kw.items() if k not in GOAL_OPTIONS}
    return goal_kw, rest


class GoalMode:
    """The goal-conditioned observation and reward of one env (see module docstring)."""

    def __init__(self, reward_type: str = "dense") -> None:
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {list(REWARD_TYPES)}, got {reward_type!r}")
        self.reward_type = reward_type
        self.env: NonholonomicEnv | None = None

    @classmethod
    def from_options(cls, goal_kw: Mapping[str, Any]) -> "GoalMode | None":
        """A `GoalMode` if goal_conditioned=True, None otherwise (validating both options)."""
        on = goal_kw.get("goal_conditioned", False)
        if not isinstance(on, (bool, np.bool_)):
            raise ValueError(f"goal_conditioned must be True or False, got {on!r}")
        if "reward_type" in goal_kw and not on:
            raise ValueError(f"reward_type (one of {list(REWARD_TYPES)}) is allowed only with goal_conditioned=True, "
                             f"got reward_type={goal_kw['reward_type']!r} without it")
        return cls(goal_kw.get("reward_type", "dense")) if on else None

    # ----- defaults ----------------------------------------------------------------------
    @staticmethod
    def task_kwargs(task_kw: dict[str, Any], start_low: np.ndarray, start_high: np.ndarray) -> dict[str, Any]:
        """Random goals by default: goal box = start box unless a goal (box) was given."""
        if any(k in task_kw for k in ("goal", "goal_low", "goal_high")):
            return task_kw
        return {**task_kw, "goal_low": [float(v) for v in start_low], "goal_high": [float(v) for v in start_high]}

    @staticmethod
    def env_options(opts: dict[str, Any], env_kw: Mapping[str, Any]) -> dict[str, Any]:
        if "terminate_on_success" not in env_kw:
            opts = {**opts, "terminate_on_success": False}
        return opts

    # ----- spaces and observation ---------------------------------------------------------
    def attach(self, env: "NonholonomicEnv") -> spaces.Dict:
        """Bind to `env` and return its Dict observation space."""
        self.env = env
        task = env.task
        mask = task.angle_mask
        hi = []
        for i, a in enumerate(mask):
            # linear coordinates: the arena (state_bound), with a margin for the one step
            # that may overshoot it before the out-of-bounds termination
            hi.extend([1.0, 1.0] if a else [2.0 * float(task.state_bound[i])])
        with np.errstate(over="ignore"):  # a huge state_bound: +-inf in the Box
            hi = np.asarray(hi, dtype=np.float32)
        goal_box = spaces.Box(-hi, hi, dtype=np.float32)
        o_hi = hi
        if env.clock:
            o_hi = np.concatenate([hi, np.ones(2 * len(env.clock_frequencies), dtype=np.float32)])
        return spaces.Dict(
            {
                "observation": spaces.Box(-o_hi, o_hi, dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": spaces.Box(-hi, hi, dtype=np.float32),
            }
        )

    @property
    def goal_dim(self) -> int:
        return encoded_dim(self.env.task.angle_mask)

    def encode(self, q: np.ndarray) -> np.ndarray:
        return encode_angles(q, self.env.task.angle_mask)

    def decode(self, g: np.ndarray) -> np.ndarray:
        return decode_angles(g, self.env.task.angle_mask)

    def observe(self, state: np.ndarray, goal: np.ndarray, t: np.ndarray | float) -> dict[str, np.ndarray]:
        """Batched Dict observation: state, goal (..., n), t (...,) -> arrays (..., dim)."""
        env = self.env
        ag = self.encode(state)
        dg = np.broadcast_to(self.encode(goal), ag.shape)
        obs = ag
        if env.clock:
            obs = np.concatenate([ag, env.clock_features(np.broadcast_to(t, ag.shape[:-1]))], axis=-1)
        # clipped to the spaces, as the non-goal observation is: the step that leaves the
        # arena may overshoot it (out-of-bounds is still detected: the bound is 2 x the arena)
        sp = self.env.observation_space
        out = {"observation": obs, "achieved_goal": ag, "desired_goal": dg}
        return {k: np.clip(v, sp[k].low, sp[k].high).astype(np.float32) for k, v in out.items()}

    # ----- reward ---------------------------------------------------------------------------
    def _inputs_from_info(self, info: Any, batch_shape: tuple[int, ...]) -> np.ndarray:
        m = self.env.system.m
        u = np.zeros(batch_shape + (m,))
        if info is None:
            return u
        if isinstance(info, Mapping):
            if "u" in info:
                u[...] = np.asarray(info["u"], dtype=float)
            return u
        infos = np.asarray(info, dtype=object).reshape(-1)
        flat = u.reshape(-1, m)
        if len(infos) != flat.shape[0]:
            raise ValueError(f"info must be one dict or one dict per goal ({flat.shape[0]}), got {len(infos)}")
        for k, inf in enumerate(infos):
            if isinstance(inf, Mapping) and "u" in inf:
                flat[k] = np.asarray(inf["u"], dtype=float)
        return flat.reshape(u.shape)

    def goal_distance(self, achieved_goal: Any, desired_goal: Any) -> tuple[np.ndarray, np.ndarray]:
        """(|e|_2, success) of reaching `achieved_goal` when `desired_goal` was wanted, batched:
        the task's error norm and success test of the decoded configurations, as in
        `compute_reward` (for training-time shaping that must survive HER's relabelling)."""
        ag = np.asarray(achieved_goal, dtype=float)
        dg = np.asarray(desired_goal, dtype=float)
        if ag.shape != dg.shape:
            raise ValueError(f"achieved_goal and desired_goal must have the same shape, got {ag.shape} and {dg.shape}")
        task = self.env.task
        e = task.error(self.decode(ag), self.decode(dg))
        return np.asarray(task.error_norm(e), dtype=float), np.asarray(task.is_success(e), dtype=bool)

    def compute_reward(self, achieved_goal: Any, desired_goal: Any, info: Any) -> np.ndarray | float:
        """Reward of reaching `achieved_goal` when `desired_goal` was wanted, batched.

        achieved_goal, desired_goal: (..., goal_dim); info: a dict, or a sequence/array of
        dicts with one per goal (or None). Returns a float for a single goal pair, else an
        array of the leading shape.
        """
        env = self.env
        task = env.task
        ag = np.asarray(achieved_goal, dtype=float)
        dg = np.asarray(desired_goal, dtype=float)
        if ag.shape != dg.shape:
            raise ValueError(f"achieved_goal and desired_goal must have the same shape, got {ag.shape} and {dg.shape}")
        q = self.decode(ag)
        q_f = self.decode(dg)
        e = task.error(q, q_f)
        oob = np.asarray(task.out_of_bounds(q))
        if self.reward_type == "sparse":
            r = -(~np.asarray(task.is_success(e))).astype(float) - task.config.out_of_bounds_penalty * oob.astype(float)
        else:
            u = self._inputs_from_info(info, ag.shape[:-1])
            r = np.asarray(task.reward(e, u, env.u_max, env.dt, oob), dtype=float)
        return float(r) if r.ndim == 0 else r
