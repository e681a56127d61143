"""Native numpy vector env: N copies of a registered env stepped as one batch.

`NonholonomicVectorEnv` holds one *prototype* single env (the same class `gym.make` builds,
constructed with the same kwargs) and batched arrays: state (N, n), goal (N, .), t (N,), the
step counters and one random generator per sub-env. Every step is a single call of the
prototype's batched pure methods, the same code the single env runs (principle 3):

    actions -> validate_action(a, m, (N,)) -> clip_action -> transition(state, goal, t, u)
            -> observe(state, goal, t)

and every (auto)reset calls the prototype's `sample_reset(rng_i, options)` with sub-env i's
own generator. Nothing here is specific to a system, a task or an order: a state x = (q, v)
or a Dict observation is whatever the prototype's methods return.

Compiled step. The prototype's `step_kernel()` (`nonholonomic_envs.kernels`) clips, steps
and observes all rows in one numba call, the one the single env makes for one row; the
autoreset rows' first observation, error and success come from the numpy methods. Made with
`compiled=False`, the prototype runs the numpy methods throughout. The autoreset draws of all
rows are one compiled call for every env (`envs.draws.RowDraws`: each sub-env's own
generator, the values of `rng.random`).

Equivalence with single envs. `reset(seed=s)` seeds sub-env i with s + i (gymnasium's
convention for vector envs), or with seed[i] when a list is given. Sub-env i then produces
exactly the sequence of `gym.make(ID, **kwargs)` reset with seed s + i and stepped with the
same actions, with the single env reset by hand after each episode end, bitwise
(tests/envs/test_vector.py: both run the same compiled step, or the same numpy methods, per row).

Autoreset. `metadata["autoreset_mode"]` is NEXT_STEP by default, like gymnasium's native
vector envs (`CartPoleVectorEnv`): the step that ends an episode returns its last
observation; the next `step` call resets that sub-env (its action is ignored, reward 0,
terminated = truncated = False) and returns the first observation of the new episode.
`autoreset_mode=AutoresetMode.SAME_STEP` (used by the SB3 adapter) resets in the same step
and puts the last observation and info in `info["final_obs"]` / `info["final_info"]`; as in
gymnasium's SyncVectorEnv, the info entries of a sub-env reset in that step are then those
of its reset (`error`, `is_success`, `t`), the step's others (`out_of_bounds`, `u`, ...)
being in `final_info` only. `DISABLED` never resets by itself (use
`reset(options={"reset_mask": mask})`).

Truncation: `max_episode_steps` (`gym.make_vec` passes the registered value), counted per
sub-env, truncated = steps >= max_episode_steps as gymnasium's `TimeLimit` does.

Infos: dicts of arrays with gymnasium's `_key` masks: `error`, `is_success`, `t` for every
sub-env, `out_of_bounds` for the sub-envs that stepped, and the singular reason (e.g.
`jackknife`) / `numerical_fault` only where they fired, as in the single env's info;
goal-conditioned envs add the applied input `u` (N, m) for the sub-envs that stepped. They
are exactly what gymnasium's `SyncVectorEnv` / `AsyncVectorEnv` build from the single envs'
infos (`_add_info`): a key exists only if some sub-env reported it, and the entries behind a
False mask are zero (tests/envs/test_vector_equivalence.py, every registered variant, NEXT_STEP
and SAME_STEP, `data_equivalence(..., exact=True)`).

Rendering: `render_mode="rgb_array"` renders sub-env 0 (its goal, pose and trail), a frame of
the prototype's `render_size`: the frames of the first sub-env of SyncVectorEnv (a new
episode's trail starts with its reset point only, in either autoreset mode).

Registration: every row of the registry gets `vector_entry_point =
"nonholonomic_envs.envs.vector:<ID>"` (this module resolves any registered ID to a factory),
so `gym.make_vec(ID, num_envs=N)` returns this class. The pymunk twin `SpaceRobotPhysics-v0`
batches too (its plant keeps one pymunk simulation per row and continues it while the row's
state is the one it returned; tests/envs/test_vector.py checks it against single envs). An env
class that cannot be batched may declare `native_vector = False`: its factory then returns
gymnasium's `SyncVectorEnv` over `gym.make` copies with the same autoreset mode (no
registered env needs it today).

Goal-conditioned envs (`goal_conditioned=True`, the `*Goal-v0` IDs; `envs.goal`) batch
natively too. Observations are the batched Dict of the prototype's `GoalMode.observe`
({observation, achieved_goal, desired_goal}, float32 arrays (N, dim)), and
`observation_space` is `batch_space` of the single Dict space. As in the single env, the
reward of a step *is* `compute_reward(achieved_goal, desired_goal, info)` of the step's own
observation, computed for the whole batch in one call with the applied (clipped) inputs
`info["u"]` (N, m) (the dense reward's input term; the sparse reward ignores them), so HER's
relabelling (`env.compute_reward` of the prototype on stacked goals with a list of infos)
reproduces it. Each autoreset draws a new random goal (and start) from the sub-env's own
generator, exactly as the single env's `reset`; SAME_STEP's `final_obs[i]` is sub-env i's
last observation as a Dict (gymnasium's SyncVectorEnv convention). tests/envs/test_vector_goal.py
compares every goal-conditioned variant with gymnasium's SyncVectorEnv over `gym.make`
copies in all three autoreset modes.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import load_env_creator
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from nonholonomic_envs.envs.core import _KERNEL_ACTION_DTYPES, NonholonomicEnv, Transition, validate_action
from nonholonomic_envs.envs.draws import RowDraws
from nonholonomic_envs.envs.tasks import PointStabilization
from nonholonomic_envs.pickling import Rebuildable

__all__ = ["NonholonomicVectorEnv", "make_vector_env", "vector_entry_point"]

_PER_ENV_OPTIONS = ("state", "goal")


def vector_entry_point(env_id: str) -> str:
    """The `vector_entry_point` string registered for `env_id` (the same factory for all)."""
    return f"{__name__}:{env_id}"


def __getattr__(name: str):
    """Resolve `nonholonomic_envs.envs.vector:<ID>` (gymnasium's `load_env_creator`)."""
    if name.startswith("__"):
        raise AttributeError(name)
    import nonholonomic_envs  # noqa: F401  (registers the IDs)

    if name not in gym.registry:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r} (not a registered env ID)")

    def factory(num_envs: int = 1, **kwargs: Any) -> VectorEnv:
        return make_vector_env(name, num_envs=num_envs, **kwargs)

    factory.__name__ = factory.__qualname__ = f"make_vector_env[{name}]"
    return factory


def _env_class(spec) -> Any:
    """The env class (or creator) a registered spec points at."""
    return load_env_creator(spec.entry_point) if isinstance(spec.entry_point, str) else spec.entry_point


def make_vector_env(
    env_id: str,
    num_envs: int = 1,
    *,
    max_episode_steps: int | None = None,
    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    render_mode: str | None = None,
    **kwargs: Any,
) -> VectorEnv:
    """`NonholonomicVectorEnv` for `env_id` (Box and goal-conditioned Dict observations alike),
    or the documented SyncVectorEnv fallback for an env class that declares
    `native_vector = False` or lacks the batched methods."""
    spec = gym.spec(env_id)
    env_cls = _env_class(spec)
    if getattr(env_cls, "native_vector", True) and _is_batched(env_cls):
        return NonholonomicVectorEnv(
            env_id, num_envs, max_episode_steps=max_episode_steps, autoreset_mode=autoreset_mode,
            render_mode=render_mode, **kwargs,
        )
    kw = {**spec.kwargs, **kwargs}

    def make_one() -> gym.Env:
        return gym.make(env_id, max_episode_steps=max_episode_steps, render_mode=render_mode, **kw)

    return CheckedSyncVectorEnv([make_one] * _check_num_envs(num_envs), autoreset_mode=AutoresetMode(autoreset_mode))


class CheckedSyncVectorEnv(gym.vector.SyncVectorEnv):
    """gymnasium's SyncVectorEnv, validating the action batch first: a wrongly shaped batch
    raises the suite's ValueError naming the action (SyncVectorEnv's own zip would fail with
    an unrelated message, or silently drop extra rows), before any sub-env moves."""

    def step(self, actions: Any):
        m = int(np.prod(self.single_action_space.shape))
        validate_action(actions, m, (self.num_envs,))
        return super().step(actions)


def _is_batched(env_cls: Any) -> bool:
    return all(callable(getattr(env_cls, name, None)) for name in ("transition", "observe", "sample_reset", "clip_action"))


def _check_num_envs(num_envs: Any) -> int:
    if isinstance(num_envs, (bool, np.bool_)) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    return int(num_envs)


def _rows(obs: Any, index: Any) -> Any:
    """A copy of obs[index] for an array or a dict of arrays (Dict observations)."""
    if isinstance(obs, dict):
        return {k: _rows(v, index) for k, v in obs.items()}
    return np.array(obs[index])


def _set_rows(obs: Any, mask: np.ndarray, value: Any) -> None:
    """obs[mask] = value for an array or a dict of arrays (value: the rows of mask, a boolean
    mask or an index array)."""
    if isinstance(obs, dict):
        for k in obs:
            _set_rows(obs[k], mask, value[k])
    else:
        obs[mask] = value


#: the info keys of a reset (`NonholonomicEnv.reset`'s info), which every sub-env reports
_RESET_INFO_KEYS = ("error", "is_success", "t")


def _masked(value: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """A copy of the info array `value` (N, ...) with the entries outside `mask` zero, as
    gymnasium's `_add_info` leaves the sub-envs that did not report the key."""
    out = np.array(value)
    out[~mask] = 0
    return out


def _add_key(info: dict[str, Any], key: str, value: np.ndarray, mask: np.ndarray) -> None:
    """info[key], info[_key] for the sub-envs in mask; no key when mask is all False (a key
    exists only if some sub-env reported it, as in gymnasium's `_add_info`)."""
    if mask.any():
        info[key] = value if mask.all() else _masked(value, mask)
        info["_" + key] = mask.copy()


def _masked_info(info: dict[str, Any], keep: np.ndarray) -> dict[str, Any]:
    """The entries of a vector info for the sub-envs in `keep`: each `_key` mask and-ed with
    keep, the other entries zero, keys left with no sub-env dropped (exactly what gymnasium's
    `_add_info` builds from those sub-envs' infos)."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        if not k.startswith("_"):
            _add_key(out, k, v, info["_" + k] & keep)
    return out


class NonholonomicVectorEnv(Rebuildable, VectorEnv):
    """N sub-envs of one registered env in numpy arrays; see the module docstring."""


    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        env_id: str,
        num_envs: int = 1,
        *,
        max_episode_steps: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        spec = gym.spec(env_id)
        env_cls = _env_class(spec)
        self.num_envs = _check_num_envs(num_envs)
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)) or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be an integer >= 1 or None, got {max_episode_steps!r}")
        self.max_episode_steps = None if max_episode_steps is None else int(max_episode_steps)
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError as exc:
            raise ValueError(f"autoreset_mode must be one of {[m.value for m in AutoresetMode]}, got {autoreset_mode!r}") from exc
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode

        #: The prototype single env: its batched methods are the whole step.
        self.env = env_cls(render_mode=render_mode, **{**spec.kwargs, **kwargs})
        self.env.spec = spec  # as gym.make would set it (the renderer prints the ID)
        self.metadata["render_fps"] = self.env.metadata.get("render_fps", 20)
        self.single_observation_space = self.env.observation_space
        self.single_action_space = self.env.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._m = int(self.single_action_space.shape[0])

        N = self.num_envs
        self.state: np.ndarray | None = None
        self.goal: np.ndarray | None = None
        self.t = np.zeros(N)
        self.steps = np.zeros(N, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * N
        self._autoreset = np.zeros(N, dtype=bool)
        plant = getattr(self.env, "plant", getattr(self.env, "system", None))
        self._singular_key = plant.singular_reason() if plant is not None else "singular"
        self._trail: list[np.ndarray] = []
        # observe from the transition's error when neither env nor task overrides `observe`
        task = getattr(self.env, "task", None)
        self._obs_from_error = (
            task is not None and getattr(self.env, "order", 1) == 1 and getattr(self.env, "goal_mode", None) is None
            and type(self.env).observe is NonholonomicEnv.observe and type(self.env).observe_error is NonholonomicEnv.observe_error
            and type(task).observe is PointStabilization.observe  # observe = observe_error(error(q, goal), q)
            and not {"observe", "observe_error"} & (set(vars(self.env)) | set(vars(task)))
        )
        self._all_seeded = False
        self._draws = RowDraws(N)
        # resets sampled for all rows at once when the env and task use the base distributions
        env_cls, task_cls = type(self.env), type(task) if task is not None else None
        self._batched_reset = (
            task is not None and getattr(self.env, "order", 1) == 1 and getattr(self.env, "goal_mode", None) is None
            and env_cls.sample_reset is NonholonomicEnv.sample_reset and env_cls._lift is NonholonomicEnv._lift
            and task_cls.sample_goal is PointStabilization.sample_goal and task_cls.sample_start is PointStabilization.sample_start
            and not {"sample_reset", "_lift"} & set(vars(self.env)) and not {"sample_goal", "sample_start"} & set(vars(task))
        )
        # the compiled step (`kernels`): compiled, or loaded from numba's disk cache, now, not in the first step
        step_kernel = getattr(self.env, "step_kernel", None)
        if step_kernel is not None:
            step_kernel()
        # read-only all-True mask shared by the info entries every sub-env has
        self._all_true = np.ones(N, dtype=bool)
        self._all_true.flags.writeable = False

    # ----- random generators ---------------------------------------------------------------
    @property
    def np_randoms(self) -> list[np.random.Generator]:
        """The sub-envs' generators (created unseeded on first use, like `Env.np_random`)."""
        if not self._all_seeded:
            for i, r in enumerate(self._rngs):
                if r is None:
                    self._rngs[i], _ = seeding.np_random()
            self._all_seeded = True
        return self._rngs  # type: ignore[return-value]

    def _seeds(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        N = self.num_envs
        if seed is None:
            return [None] * N
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(N)]
        seeds = list(seed)
        if len(seeds) != N:
            raise ValueError(f"seed must be an int, None, or a list of {N} ints/None, got length {len(seeds)}")
        return seeds

    # ----- gym.vector API -------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict[str, Any] | None = None):
        """Reset all sub-envs, or those in `options["reset_mask"]`.

        options: "state"/"goal" of shape (n,) (every sub-env) or (N, n) (one row each), and
        "reset_mask" (bool array (N,)) as in gymnasium's vector envs.
        """
        N = self.num_envs
        seeds = self._seeds(seed)
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(N, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (N,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({N},) with a True entry, got {mask!r}")
            if self.state is None and not mask.all():
                raise ValueError("the first reset must reset every sub-env (no reset_mask)")
        for i, s in enumerate(seeds):
            if s is not None and mask[i]:
                self._rngs[i], _ = seeding.np_random(s)
        self._reset_rows(np.flatnonzero(mask), options)
        obs = self.env.observe(self.state, self.goal, self.t)
        return obs, self._reset_info(mask)

    def _reset_rows(self, idx: np.ndarray, options: dict[str, Any]) -> None:
        per_env = {}
        for k, v in options.items():
            if k in _PER_ENV_OPTIONS and v is not None and np.ndim(v) == 2:
                if np.shape(v)[0] != self.num_envs:
                    raise ValueError(f"reset option {k!r} must have shape (n,) or ({self.num_envs}, n), got {np.shape(v)}")
                per_env[k] = np.asarray(v)
        rngs = self.np_randoms
        if not options and self.state is not None and self._batched_reset:
            self._sample_rows(idx, rngs)
        else:
            self._sample_rows_one_by_one(idx, rngs, options, per_env)
        self.t[idx] = 0.0
        self.steps[idx] = 0
        self._autoreset[idx] = False
        if self.render_mode is not None and 0 in idx:
            self._trail = [self._trail_point()]

    def _sample_rows(self, idx: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """`sample_reset(rng_i, None)` of the base env and task for the rows idx, batched.

        Each row draws from its own generator exactly as the single env does (goal box
        first, if any, then the start box: `uniform` = lo + (hi - lo) * rng.random(n)); the
        affine map and the wrap are elementwise, so doing them on the stacked draws gives the
        same values (tests/envs/test_vector.py compares with single envs). The draws of all rows
        are made in one compiled call (`envs.draws.RowDraws`: the same values, and the
        generators advance as `random` advances them)."""
        task = self.env.task
        n = task.start_low.shape[0]
        if task.goal_low is None:
            self.goal[idx] = task.goal
            draws = self._draws.random(rngs, idx, n)
        else:
            both = self._draws.random(rngs, idx, 2 * n)  # per row: the goal's n draws, then the start's
            self.goal[idx] = task.system.wrap(task.goal_low + (task.goal_high - task.goal_low) * both[:, :n])
            draws = both[:, n:]
        self.state[idx] = task.system.wrap(task.start_low + (task.start_high - task.start_low) * draws)

    def _sample_rows_one_by_one(self, idx: np.ndarray, rngs: list, options: dict[str, Any], per_env: dict[str, Any]) -> None:
        sample = self.env.sample_reset
        for i in idx:
            opts = options if not per_env else {**options, **{k: v[i] for k, v in per_env.items()}}
            goal, q0 = sample(rngs[i], opts or None)
            if self.state is None:
                self.state = np.zeros((self.num_envs,) + np.shape(q0))
                self.goal = np.zeros((self.num_envs,) + np.shape(goal))
            self.state[i] = q0
            self.goal[i] = goal

    def _config(self, state: np.ndarray) -> np.ndarray:
        """The configurations q of plant states x (x itself at order 1)."""
        plant = getattr(self.env, "plant", None)
        return state if plant is None else plant.configuration(state)

    def _success(self, state: np.ndarray, e: np.ndarray) -> np.ndarray:
        """The single env's success test at reset (order 2: also at rest)."""
        f = getattr(self.env, "_is_success", None)
        return np.asarray(f(state, e) if f is not None else self.env.task.is_success(e), dtype=bool)

    def _reset_info(self, mask: np.ndarray) -> dict[str, Any]:
        task = self.env.task
        e = task.error(self._config(self.state), self.goal)
        info: dict[str, Any] = {}
        _add_key(info, "error", np.asarray(task.error_norm(e), dtype=float), mask)
        _add_key(info, "is_success", self._success(self.state, e), mask)
        _add_key(info, "t", self.t.copy(), mask)
        return info

    def step(self, actions: Any):
        if self.state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        N = self.num_envs
        env = self.env
        kernel = env.step_kernel() if hasattr(env, "step_kernel") else None
        goal_mode = getattr(env, "goal_mode", None)
        goal_reward = None
        if kernel is not None and goal_mode is None:
            tr = self._kernel_step(kernel, actions)
        elif kernel is not None:  # goal envs report u and reward compute_reward(obs)
            u = env.clip_action(validate_action(actions, self._m, (N,)))
            tr, goal_reward = env.goal_transition(kernel, self.state, self.goal, self.t, u)
        else:
            a = validate_action(actions, self._m, (N,))
            u = env.clip_action(a)
            tr = env.transition(self.state, self.goal, self.t, u)
        self.state = tr.state
        self.t = tr.t
        self.steps += 1
        # transition returns fresh arrays: no copies needed before the autoreset rows change them
        terminated = np.asarray(tr.terminated, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = self.steps >= self.max_episode_steps
        else:
            truncated = np.zeros(N, dtype=bool)
        reward = np.asarray(tr.reward, dtype=np.float64)
        error = np.asarray(tr.error, dtype=float)
        success = np.asarray(tr.success, dtype=bool)
        stepped = self._all_true
        any_reset = self.autoreset_mode is AutoresetMode.NEXT_STEP and self._autoreset.any()
        #: sub-env 0 started a new episode in this call: its trail is the reset's one point
        trail_reset = bool(any_reset and self._autoreset[0])
        if any_reset:
            stepped = ~self._autoreset
            # sub-envs whose episode ended at the previous step start a new one instead
            idx = np.flatnonzero(self._autoreset)
            self._reset_rows(idx, {})
            reward[idx] = 0.0
            terminated[idx] = False
            truncated[idx] = False
            # their first observation, error and success
            first = self._first_observation(kernel, idx)
            if first is not None:
                e_new, error[idx], success[idx], obs_new = first
            else:
                e_new = env.task.error(self._config(self.state[idx]), self.goal[idx])
                error[idx] = env.task.error_norm(e_new)
                success[idx] = self._success(self.state[idx], e_new)
                obs_new = None

        if tr.obs is not None:
            obs = tr.obs  # fresh arrays (a Dict for goal envs): the reset rows get their first observation
            if any_reset:
                if obs_new is None:
                    # observe = observe_error(error(q, goal), q) here: the rows' error is e_new already
                    obs_new = (env.observe_error(e_new, self.t[idx], self.state[idx]) if self._obs_from_error
                               else env.observe(self.state[idx], self.goal[idx], self.t[idx]))
                _set_rows(obs, idx, obs_new)
        elif self._obs_from_error and tr.e is not None:
            e = tr.e
            if any_reset:  # rows reset in this call: their new error (tr.e is ours to change)
                e[idx] = e_new
            obs = env.observe_error(e, self.t, self.state)
        else:
            obs = env.observe(self.state, self.goal, self.t)
        all_true = self._all_true
        oob = np.asarray(tr.out_of_bounds, dtype=bool)
        # the keys of the single env's info, each for the sub-envs that reported it (a reset
        # sub-env reports error, is_success, t only), other entries zero (gymnasium's _add_info)
        info: dict[str, Any] = {
            "error": error, "_error": all_true,
            "is_success": success, "_is_success": all_true,
            "t": self.t.copy(), "_t": all_true,
        }
        _add_key(info, "out_of_bounds", oob & stepped if any_reset else oob, stepped)
        if getattr(env, "goal_mode", None) is not None:
            # goal-conditioned envs (envs.goal): as in the single env's step, the reward *is*
            # compute_reward of the step's own observation, with the applied input u (which
            # the info reports) for the dense reward's input term; one batched call
            if goal_reward is not None:  # compute_reward of the kernel's obs (not reset rows: replaced below)
                r = goal_reward
            else:
                r = np.asarray(env.compute_reward(obs["achieved_goal"], obs["desired_goal"], {"u": u}), dtype=np.float64)
            reward = np.where(stepped, r, 0.0) if any_reset else r
            _add_key(info, "u", u, stepped)
        singular = np.asarray(tr.singular, dtype=bool)
        if singular.any():
            singular = singular & stepped
            _add_key(info, self._singular_key, singular, singular)
        fault = np.asarray(tr.fault, dtype=bool)
        if fault.any():
            fault = fault & stepped
            _add_key(info, "numerical_fault", fault, fault)

        done = terminated | truncated
        if self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._autoreset = done
        elif self.autoreset_mode is AutoresetMode.SAME_STEP and done.any():
            idx = np.flatnonzero(done)
            final_obs = np.full(N, None, dtype=object)
            for i in idx:
                final_obs[i] = _rows(obs, i)
            final_info = _masked_info(info, done)
            trail_reset = trail_reset or bool(done[0])
            self._reset_rows(idx, {})
            _set_rows(obs, done, env.observe(self.state[idx], self.goal[idx], self.t[idx]))
            # as in gymnasium's SyncVectorEnv, a sub-env reset in this step reports its reset
            # info only (its step's u, out_of_bounds, ... are in final_info)
            info = {**_masked_info(info, ~done), **self._reset_info_rows(idx, done, info)}
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()

        if self.render_mode is not None and not trail_reset:
            self._trail.append(self._trail_point())
            if len(self._trail) > 2000:
                del self._trail[:1000]
        return obs, reward, terminated, truncated, info

    def _kernel_step(self, kernel, actions: Any) -> Transition:
        """The compiled step of every row; it clips the actions itself. Float and integer
        actions of the right shape go to the kernel as they are: it reports a non-finite entry
        by a NaN reward, and `validate_action` then raises its standard error before any
        state changes; other actions are validated (and converted) first."""
        N, m = self.num_envs, self._m
        if type(actions) is np.ndarray and actions.shape == (N, m) and actions.dtype in _KERNEL_ACTION_DTYPES and actions.flags.c_contiguous:
            f = kernel(self.state, self.goal, self.t, actions, clip=True)
            if not math.isfinite(np.add.reduce(f["reward"])) and np.isnan(f["reward"]).any():
                validate_action(actions, m, (N,))
        else:
            f = kernel(self.state, self.goal, self.t, validate_action(actions, m, (N,)), clip=True)
        return Transition(t=self.t + self.env.dt, **f)

    def _first_observation(self, kernel, idx: np.ndarray):
        """(e, error, success, obs) of the rows idx that start an episode, by the compiled
        `observe_rows` when it equals the numpy methods bitwise (`StepKernel.observe_exact`),
        else None (the caller uses the numpy methods)."""
        if kernel is None or not kernel.observe_exact:
            return None
        f = kernel.observe(self.state[idx], self.goal[idx], self.t[idx])
        obs = kernel.split_goal_obs(f["obs"]) if kernel.goal_dim is not None else f["obs"]
        return f["e"], f["error"], f["success"], obs

    def _reset_info_rows(self, idx: np.ndarray, mask: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        """The info entries of the sub-envs reset in this step (SAME_STEP): reset values."""
        task = self.env.task
        e = task.error(self._config(self.state[idx]), self.goal[idx])
        out = {k: info[k].copy() for k in _RESET_INFO_KEYS}
        out["error"][idx] = task.error_norm(e)
        out["is_success"][idx] = self._success(self.state[idx], e)
        out["t"][idx] = self.t[idx]
        for k in _RESET_INFO_KEYS:
            out["_" + k] = info["_" + k] | mask
        return out

    # ----- rendering ------------------------------------------------------------------------
    def _trail_point(self) -> np.ndarray | None:
        drawer = getattr(self.env, "active_drawer", None)
        if drawer is None:
            return None
        plant = getattr(self.env, "plant", None)
        q = plant.configuration(self.state[0]) if plant is not None else self.state[0]
        return drawer.trail_point(self.env.system, q)

    def render(self) -> np.ndarray | None:
        """Frame (H, W, 3) uint8 of sub-env 0, drawn by the prototype's renderer."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' to gym.make_vec")
            return None
        return self.render_sub_env(0)

    def render_sub_env(self, i: int) -> np.ndarray | None:
        """Frame of sub-env i (its trail is drawn for sub-env 0 only)."""
        if self.state is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        env = self.env
        env.state, env.goal, env.t = self.state[i].copy(), self.goal[i].copy(), float(self.t[i])
        env._trail = [p for p in self._trail if p is not None] if i == 0 else []
        return env.render()

    def close_extras(self, **kwargs: Any) -> None:
        self.env.close()

    # ----- per-sub-env views (used by the SB3 adapter's get_attr) ---------------------------
    def sub_env_attr(self, name: str, i: int) -> Any:
        """Attribute `name` of sub-env i: the batched per-env quantities, else the prototype's."""
        if name in ("state", "goal"):
            return getattr(self, name)[i].copy()
        if name == "t":
            return float(self.t[i])
        if name == "np_random":
            return self.np_randoms[i]
        if name == "elapsed_steps":
            return int(self.steps[i])
        return getattr(self.env, name)
