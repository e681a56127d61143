"""Tasks: goal, start distribution, reward, success and termination (no dynamics).

A task knows nothing about integration; it sees configurations q (..., n), goals (..., n)
and inputs u (..., m). The generic env (`envs.core`) joins a task with a system. A new
task on an old system is a subclass that overrides only what differs (reward, success,
goal or start distribution, defaults), in the spirit of highway-env.

Conventions shared by every env of the suite:
* error e = system.relative(q, goal): the configuration error in the goal frame (for the
  wheeled robots, the pose in the goal frame; angles wrapped to [-pi, pi));
* observation of the error: every angle coordinate of e is encoded as (cos, sin) so the
  observation is continuous across the wrap;
* info["error"] = |e|_2 (angles in rad, lengths in m);
* success: |linear part of e|_2 < pos_tol and max |angular part of e| < ang_tol;
* at order 2 (state x = (q, v), see `envs.core`) the task still sees q; the env adds the
  velocity terms `velocity_settled(v)` (max_i |v_i| < vel_tol) to success and
  `velocity_cost(v)` (velocity_weight |v|^2) to the running cost.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Sequence

import numpy as np

from nonholonomic_envs.batch import sum_last, sum_sq_last
from nonholonomic_envs.envs.observation import encode_angles, encoded_dim
from nonholonomic_envs.kernels.binding import touched
from nonholonomic_envs.pickling import Rebuildable
from nonholonomic_envs.systems.base import System, check_positive, is_real, real_array

__all__ = ["TaskConfig", "PointStabilization", "encode_angles", "encoded_dim", "uniform", "ORDER2_TASK_FIELDS"]

#: TaskConfig fields that only make sense with velocity states (order 2); giving them to an
#: order-1 env is a ValueError (nothing is silently ignored).
ORDER2_TASK_FIELDS = ("vel_tol", "velocity_weight")


def uniform(rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Exactly `rng.uniform(low, high)` for arrays of equal shape, ~10x cheaper.

    numpy's Generator.uniform computes low + (high - low) * next_double() per element, in
    element order (random_uniform in numpy/random/src/distributions); this is the same
    arithmetic on the same stream without the argument broadcasting and checks
    (tests/envs/test_vector.py::test_uniform_is_generator_uniform).
    """
    return low + (high - low) * rng.random(np.shape(low))


def _as_vector(name: str, value: Any, n: int) -> np.ndarray:
    try:
        arr = real_array(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a sequence of {n} numbers, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def _check_nonnegative(name: str, value: Any) -> None:
    try:
        ok = is_real(value) and math.isfinite(float(value)) and float(value) >= 0.0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class TaskConfig:
    """Task parameters (all validated by the task against the system's dimension).

    start_low, start_high: box of the uniform start distribution (world coordinates).
    goal: fixed goal configuration (default: the origin).
    goal_low, goal_high: if both given, goals are drawn uniformly in this box instead.
    pos_tol: success tolerance on the Euclidean norm of the non-angle error coordinates.
    ang_tol: success tolerance on each angle error coordinate (rad).
    state_bound: |q_i| beyond this (non-angle coordinates) ends the episode out of bounds.
    error_weights: diagonal weights W of the quadratic cost e^T W e.
    input_weight: weight c_u of the normalized input cost |u / u_max|^2.
    out_of_bounds_penalty: reward subtracted once when the state leaves the bounds.
    vel_tol: (order 2 only) success also needs max_i |v_i| < vel_tol (units of v).
    velocity_weight: (order 2 only) weight c_v of the velocity cost |v|^2.
    """

    start_low: Sequence[float] | None = None
    start_high: Sequence[float] | None = None
    goal: Sequence[float] | None = None
    goal_low: Sequence[float] | None = None
    goal_high: Sequence[float] | None = None
    pos_tol: float = 0.05
    ang_tol: float = 0.1
    state_bound: float | Sequence[float] = 10.0
    error_weights: Sequence[float] | None = None
    input_weight: float = 0.01
    out_of_bounds_penalty: float = 1000.0
    vel_tol: float = 0.1
    velocity_weight: float = 0.1

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


class PointStabilization(Rebuildable):
    """Drive the configuration q to a goal configuration q_f (section 7.8's regulation problem).

    Reward per step: r = -dt * (e^T W e + c_u |u / u_max|^2), a discretized integral cost, so
    returns are comparable across dt. An out-of-bounds state adds -out_of_bounds_penalty once
    (the episode then terminates), so leaving the arena never pays.
    """

    #: Defaults a subclass may override (merged under the user's kwargs).
    defaults: dict[str, Any] = {}

    def __setattr__(self, name: str, value: Any) -> None:
        # rebinding an attribute may change what a compiled step was built from (`kernels.binding`)
        object.__setattr__(self, name, value)
        touched()

    def __init__(self, system: System, config: TaskConfig | None = None, **kwargs: Any) -> None:
        self.system = system
        merged = {**self.defaults_for(system), **kwargs}
        if config is None:
            unknown = set(merged) - set(TaskConfig.field_names())
            if unknown:
                raise ValueError(f"unknown task parameter(s) {sorted(unknown)}; allowed: {list(TaskConfig.field_names())}")
            config = TaskConfig(**merged)
        self.config = config
        n = system.n
        mask = np.asarray(system.angle_mask, dtype=bool)
        self.angle_mask = mask
        c = config
        default_half = np.where(mask, np.pi, 2.0)
        self.start_low = _as_vector("start_low", c.start_low, n) if c.start_low is not None else -default_half
        self.start_high = _as_vector("start_high", c.start_high, n) if c.start_high is not None else default_half
        if np.any(self.start_low > self.start_high):
            raise ValueError("start_low must be <= start_high componentwise")
        self.goal = _as_vector("goal", c.goal, n) if c.goal is not None else np.zeros(n)
        if (c.goal_low is None) != (c.goal_high is None):
            raise ValueError("goal_low and goal_high must be given together")
        self.goal_low = _as_vector("goal_low", c.goal_low, n) if c.goal_low is not None else None
        self.goal_high = _as_vector("goal_high", c.goal_high, n) if c.goal_high is not None else None
        if self.goal_low is not None and np.any(self.goal_low > self.goal_high):
            raise ValueError("goal_low must be <= goal_high componentwise")
        check_positive("pos_tol", c.pos_tol)
        check_positive("ang_tol", c.ang_tol)
        self.state_bound = _as_vector("state_bound", c.state_bound, n)
        if np.any(self.state_bound <= 0):
            raise ValueError(f"state_bound must be > 0, got {self.state_bound.tolist()}")
        w = c.error_weights if c.error_weights is not None else np.where(mask, 0.5, 1.0)
        self.error_weights = _as_vector("error_weights", w, n)
        if np.any(self.error_weights < 0):
            raise ValueError("error_weights must be >= 0")
        _check_nonnegative("input_weight", c.input_weight)
        _check_nonnegative("out_of_bounds_penalty", c.out_of_bounds_penalty)
        check_positive("vel_tol", c.vel_tol)
        _check_nonnegative("velocity_weight", c.velocity_weight)
        self.vel_tol = float(c.vel_tol)
        self.pos_tol = float(c.pos_tol)
        self.ang_tol = float(c.ang_tol)
        self._check_goal_in_bounds(self.goal, "goal")
        if self.goal_low is not None:
            for v, nm in ((self.goal_low, "goal_low"), (self.goal_high, "goal_high")):
                self._check_goal_in_bounds(v, nm)
        self._check_start_box()
        # the linear and angle coordinates (success, bounds), and the bounds of the linear ones
        self._lin_idx = tuple(i for i, a in enumerate(mask) if not a)
        self._ang_idx = tuple(i for i, a in enumerate(mask) if a)
        self._lin_arr = np.array(self._lin_idx, dtype=np.intp)
        self._bound_lin = tuple(float(self.state_bound[i]) for i in self._lin_idx)
        self._w_t = tuple(float(w) for w in self.error_weights)

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        """Task defaults for this system (subclasses may depend on the system's size)."""
        return dict(cls.defaults)

    def _check_goal_in_bounds(self, goal: np.ndarray, name: str) -> None:
        lin = ~self.angle_mask
        if np.any(np.abs(goal[lin]) >= self.state_bound[lin]):
            raise ValueError(f"{name} must lie inside state_bound={self.state_bound.tolist()}, got {goal.tolist()}")

    def _check_start_box(self) -> None:
        """Sampled starts must lie in the arena (else an episode would begin out of bounds)."""
        lin = ~self.angle_mask
        for v, nm in ((self.start_low, "start_low"), (self.start_high, "start_high")):
            if np.any(np.abs(v[lin]) > self.state_bound[lin]):
                raise ValueError(f"{nm} must lie inside state_bound={self.state_bound.tolist()} (|q_i| <= state_bound), got {v.tolist()}")

    # ----- distributions --------------------------------------------------------------
    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        if self.goal_low is None:
            return self.goal.copy()
        return self.system.wrap(uniform(rng, self.goal_low, self.goal_high))

    def sample_start(self, rng: np.random.Generator, goal: np.ndarray) -> np.ndarray:
        return self.system.wrap(uniform(rng, self.start_low, self.start_high))

    def sample_goal_given_start(self, rng: np.random.Generator, start: np.ndarray) -> np.ndarray:
        """The goal when reset is given a start state but no goal (default: as `sample_goal`)."""
        return self.sample_goal(rng)

    def validate_state(self, q: Any, name: str) -> np.ndarray:
        """Check a user-supplied configuration (reset options) and return it wrapped."""
        n = self.system.n
        q = _as_vector(name, q, n)
        if np.any(self.system.singular(q)):
            cond = self.system.singular_condition()
            where = f"{self.system.singular_reason()}: {cond}" if cond else self.system.singular_reason()
            raise ValueError(f"{name}={q.tolist()} is at a singularity of {self.system.name} ({where}); a state must lie outside that set")
        lin = ~self.angle_mask
        if np.any(np.abs(q[lin]) > self.state_bound[lin]):
            raise ValueError(f"{name}={q.tolist()} is outside state_bound={self.state_bound.tolist()} (|q_i| <= state_bound required)")
        return self.system.wrap(q)

    # ----- error, observation, reward ----------------------------------------------------
    def error(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        return self.system.relative(q, goal)

    @property
    def obs_dim(self) -> int:
        return encoded_dim(self.angle_mask)

    def observe(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The observation of the configuration error (angles as cos/sin), (..., obs_dim)."""
        return self.observe_error(self.error(q, goal), q)

    def observe_error(self, e: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """`observe` given e = error(q, goal) already computed.

        q (the configuration itself) is unused here; a task whose observation also carries
        absolute coordinates (e.g. the space robot's shape angles) overrides this method,
        so that `observe` and the vector env share one definition (the compiled step's is
        `kernel_shape_expr`)."""
        return encode_angles(e, self.angle_mask)

    def obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of `observe` (for the Box space): linear errors within twice the arena."""
        hi = []
        for i, a in enumerate(self.angle_mask):
            hi.extend([1.0, 1.0] if a else [2.0 * float(np.sqrt(self.system.n)) * self.state_bound[i]])
        hi = np.asarray(hi)
        return -hi, hi

    def error_norm(self, e: np.ndarray) -> np.ndarray:
        return np.sqrt(sum_sq_last(e))

    def is_success(self, e: np.ndarray) -> np.ndarray:
        # column-wise (see nonholonomic_envs.batch): same values as reducing over the last axis
        e = np.asarray(e)
        lin_ok = np.sqrt(sum_sq_last(e[..., self._lin_arr])) < self.pos_tol
        for i in self._ang_idx:  # max_i |e_i| < tol  <=>  every |e_i| < tol
            lin_ok &= np.abs(e[..., i]) < self.ang_tol
        return lin_ok

    def out_of_bounds(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q)
        oob = np.zeros(q.shape[:-1], dtype=bool)
        for i, b in zip(self._lin_idx, self._bound_lin):
            oob |= np.abs(q[..., i]) > b
        return oob

    def reward(self, e: np.ndarray, u: np.ndarray, u_max: np.ndarray, dt: float, out_of_bounds: np.ndarray) -> np.ndarray:
        e, u = np.asarray(e), np.asarray(u)
        if e.ndim >= 2 and e.shape[-1] < 8 and u.shape[-1] < 8:
            # column by column (numpy's left-to-right order below 8 terms): the same values
            # as sum(W * e^2, -1) without numpy's per-row inner loop of length n
            cost = self._w_t[0] * np.square(e[..., 0])
            for i in range(1, e.shape[-1]):
                cost += self._w_t[i] * np.square(e[..., i])
            u_max = np.broadcast_to(u_max, u.shape[-1:])
            uc = np.square(u[..., 0] / u_max[0])
            for i in range(1, u.shape[-1]):
                uc += np.square(u[..., i] / u_max[i])
        else:
            cost = sum_last(self.error_weights * np.square(e))
            uc = sum_sq_last(u / u_max)
        cost = cost + self.config.input_weight * uc
        return -dt * cost - self.config.out_of_bounds_penalty * np.asarray(out_of_bounds, dtype=float)

    # ----- velocity terms (order 2: the env's state carries the reduced velocities v) -----
    def velocity_cost(self, v: np.ndarray) -> np.ndarray:
        """Running cost of the velocities, c_v |v|^2, shape (...,)."""
        return self.config.velocity_weight * np.sum(np.square(v), axis=-1)

    def velocity_settled(self, v: np.ndarray) -> np.ndarray:
        """True where max_i |v_i| < vel_tol (the system is at rest), shape (...,)."""
        return np.max(np.abs(v), axis=-1) < self.vel_tol

    # ----- the compiled step's view of the observation (nonholonomic_envs.kernels) -----------
    def kernel_shape_expr(self, q: Sequence[Any]) -> list[Any]:
        """The angles `observe_error` appends after the encoded error, as sympy expressions of
        the configuration q (each observed as cos, sin); none here. A task whose observation
        carries more (the steering angle, a robot's shape) overrides this with `observe`."""
        return []
