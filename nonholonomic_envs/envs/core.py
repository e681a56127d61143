"""The one generic Gymnasium env of the suite: a `System` joined with a task.

Registered envs are thin subclasses that declare which system and task they use, their
defaults and their drawer, plus a docstring that is their specification (see
`envs/unicycle.py`). Nothing here is specific to a system.

Keyword arguments given to `gym.make(ID, **kwargs)` are split three ways: env options
(`ENV_OPTIONS` below), task parameters (`TaskConfig` fields) and system parameters (the
system's `Params` fields, and the plant's for dynamic envs). Unknown names raise
`ValueError` at `make` time, listing what is allowed.

Model order (the `plant` the env integrates; `env.unwrapped.plant`, `.order`):
    order=1 (default of the kinematic envs): the kinematic model qdot = f(q) + G(q) u of the
        `System`; the state is x = q and the action is the velocity input u (bound u_max).
    order=2: the second-order kinematic model (7.43) of section 7.6, qdot = G(q) v,
        vdot = a (`systems.second_order.SecondOrder`), available for EVERY kinematic env:
        the state is x = (q, v), v in R^m the reduced velocities (v_i is the order-1 input
        u_i), the action is the reduced acceleration a = vdot (bound a_max). Dynamic envs
        (e.g. UnicycleDynamic-v0) have a dynamic plant (`systems.dynamics.DynamicSystem`):
        x = (q, v) and the action is the generalized force tau (bound tau_max).
    At order 2 the task still sees the configuration q (error, success, bounds); the
    observation is the order-1 observation of the error followed by v (m entries, unbounded
    in the Box, as CartPole's velocities), then the clock features if any. Success further
    needs max_i |v_i| < vel_tol, and the reward adds -dt * velocity_weight * |v|^2 (task
    parameters used only at order 2). Episodes start at rest, v = 0; reset options
    `state` may be q (then v = 0) or the full x = (q, v). `env.unwrapped.state` is x,
    `env.unwrapped.q` its configuration, `env.unwrapped.system` the kinematic system.

Env options:
    dt (float in (0, 1] s): control period; inputs are held constant over it (zero-order hold).
    order (1 or 2): the model order, see above.
    u_max (m floats > 0, order 1): the action bounds; the action space is Box(-u_max, u_max)
        and out-of-bound actions are clipped to it (as Pendulum does).
    a_max (m floats > 0, order 2): bounds of the acceleration actions a, clipped likewise;
        default 2 * (the env's default u_max) per second (rest to the order-1 velocity
        bound in 0.5 s) unless the env documents another.
    tau_max (p floats > 0, dynamic envs): bounds of the force/torque actions tau.
    Whatever its name, the action bound is stored as `env.unwrapped.u_max`; giving the
    bound of another order (e.g. u_max with order=2) raises ValueError.
    clock (bool): append 2 * len(clock_frequencies) time features
        [sin(w t), cos(w t)] for w in clock_frequencies to the observation. Brockett's
        theorem (Theorem 4, Proposition 3 of section 7.8) rules out smooth static
        stabilizers u = alpha(q) for these systems; a smooth policy of the observation
        *with* clock features is a time-varying feedback u = alpha(q, t), which is not.
    clock_frequencies (floats > 0): the angular frequencies (rad/s) of the clock features.
    terminate_on_success (bool): end the episode when the success test holds.
    render_extent ((xmin, xmax, ymin, ymax)): world window shown by `render`.
    render_size ((width, height)): frame size in pixels.
    goal_conditioned (bool), reward_type ("dense" | "sparse"): the goal-env Dict observation
        {observation, achieved_goal, desired_goal} with `compute_reward` for HER; random
        goals and terminate_on_success=False by default in that mode (see `envs.goal`).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Mapping, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from nonholonomic_envs.envs.goal import GOAL_OPTIONS, GoalMode, split_goal_options
from nonholonomic_envs.envs.tasks import ORDER2_TASK_FIELDS, PointStabilization, TaskConfig
from nonholonomic_envs.kernels.binding import GENERATION, check_kernel_contract, env_step_kernel, kernel_unavailable, touched
from nonholonomic_envs.pickling import Rebuildable
from nonholonomic_envs.systems.base import System, check_positive, check_range, real_array
from nonholonomic_envs.systems.second_order import SecondOrder

#: Action dtypes the compiled step reads directly (others are converted by `validate_action` first).
_KERNEL_ACTION_DTYPES = frozenset(np.dtype(t) for t in (np.float64, np.float32, np.int64, np.int32))

#: Largest accepted control period dt [s].
MAX_DT = 1.0

__all__ = ["NonholonomicEnv", "ENV_OPTIONS", "Transition", "validate_action"]


class Transition(NamedTuple):
    """Result of `NonholonomicEnv.transition` for a batch (leading shape (...)).

    state (..., state_dim) (the plant state x), t, reward, error (= |e|_2), and boolean flags success, terminated,
    out_of_bounds, singular (the system's `singular_reason()`), fault (numerical fault).
    """

    state: np.ndarray
    t: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    error: np.ndarray
    success: np.ndarray
    out_of_bounds: np.ndarray
    singular: np.ndarray
    fault: np.ndarray
    #: the configuration error task.error(q, goal), reused by `observe_error`
    e: np.ndarray | None = None
    #: the observation of the new state (float32; goal-conditioned: the Dict of arrays), when
    #: the compiled step computed it
    obs: np.ndarray | dict[str, np.ndarray] | None = None

ENV_OPTIONS = (
    "dt",
    "order",
    "u_max",
    "a_max",
    "tau_max",
    "clock",
    "clock_frequencies",
    "terminate_on_success",
    "render_extent",
    "render_size",
    "compiled",
) + GOAL_OPTIONS


def validate_action(action: Any, m: int, batch_shape: tuple[int, ...] = ()) -> np.ndarray:
    """Return `action` as a float array of shape batch_shape + (m,), or raise ValueError.

    A scalar is accepted for m = 1. NaN/inf and wrongly shaped actions are rejected (the
    env never integrates them), naming the problem.
    """
    raw = np.asarray(action) if not isinstance(action, np.ndarray) else action
    # Only real integer/float actions: complex (silently truncated by numpy), bool, str and
    # object arrays are rejected rather than coerced.
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"action must be a real numeric array of shape {batch_shape + (m,)}, got dtype {raw.dtype} ({action!r})")
    a = raw.astype(float, copy=False)
    expected = batch_shape + (m,)
    if a.shape != expected:
        if m == 1 and a.shape == batch_shape:
            a = a[..., None]
        else:
            raise ValueError(f"action must have shape {expected}, got shape {a.shape}")
    # a finite sum has finite terms (one reduction); otherwise test every entry
    if not math.isfinite(np.add.reduce(a, axis=None)) and not np.all(np.isfinite(a)):
        raise ValueError(f"action must be finite (no NaN/inf), got {a.tolist()}")
    return a


def _nonfinite_rows(x: np.ndarray) -> np.ndarray:
    """~np.all(np.isfinite(x), axis=-1): one reduction when every entry is finite (a finite
    sum has finite terms; a sum that overflows falls back to the row test)."""
    x = np.asarray(x)
    if math.isfinite(np.add.reduce(x, axis=None)):
        return np.zeros(x.shape[:-1], dtype=bool)
    return ~np.all(np.isfinite(x), axis=-1)


def _as_bool(name: str, value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")


class NonholonomicEnv(Rebuildable, gym.Env):
    """Generic env: state x of a plant (a `System` or its order-2 lift), goal and reward from a task.

    See the module docstring.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    #: Set by subclasses.
    system_cls: ClassVar[type[System]]
    task_cls: ClassVar[type[PointStabilization]] = PointStabilization
    #: Env-option defaults (dt, u_max, ...).
    env_defaults: ClassVar[dict[str, Any]] = {}
    #: Extra keyword names the subclass's `make_system` understands (beyond Params fields).
    system_kwargs: ClassVar[tuple[str, ...]] = ()
    #: The drawer module/object with `draw(canvas, system, q, ghost=False)` and `trail_point(system, q)`;
    #: None: the generic view (`rendering.generic`: the configuration as a point and as numbers).
    drawer: ClassVar[Any] = None
    #: A dynamic plant class (`systems.dynamics.DynamicSystem`), or None for the kinematic
    #: model and its order-2 lift `SecondOrder(system)`.
    plant_cls: ClassVar[type[System] | None] = None
    #: The model orders this env supports; the first is the default.
    orders: ClassVar[tuple[int, ...]] = (1, 2)
    #: Run the compiled step (`nonholonomic_envs.kernels`); a subclass that overrides the
    #: numpy methods in Python without describing the change to the kernel sets it False
    #: (see `kernels.binding`). The env option `compiled=False` does the same for one env.
    compiled: ClassVar[bool] = True
    #: Left out of a pickle or deep copy (`pickling.Rebuildable`) and rebuilt: the compiled
    #: step (a handle into a generated module) and the renderer's pygame objects.
    _derived: ClassVar[tuple[str, ...]] = ("_kernel", "_canvas", "_window", "_clock_obj")

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        super().__init__()
        env_kw, task_kw, sys_kw = self._split_kwargs(kwargs)
        goal_kw, env_kw = split_goal_options(env_kw)
        #: None, or the goal-conditioned mode (Dict observation + compute_reward), `envs.goal`
        self.goal_mode: GoalMode | None = GoalMode.from_options(goal_kw)
        if self.goal_mode is not None:
            if 1 not in self.orders:
                raise ValueError(f"goal_conditioned=True is not allowed for {type(self).__name__} (order {list(self.orders)} only): "
                                 "goal-conditioned mode supports order=1 envs only; allowed: goal_conditioned=False")
            self.orders = (1,)  # the goal is a configuration (see below)
        self.order: int = self._parse_order(env_kw.get("order", self.env_defaults.get("order", self.orders[0])))
        if self.order == 1:
            given = sorted(set(task_kw) & set(ORDER2_TASK_FIELDS))
            if given:
                raise ValueError(f"{given} apply only with order=2 (velocity states); this env has order=1, where they are not allowed")
        elif self.goal_mode is not None:
            raise ValueError("goal_conditioned=True supports order=1 only (the goal is a configuration; at order 2 "
                             "success also needs the velocities at rest, which a goal vector does not carry)")
        plant_names = set(self.plant_cls.Params.field_names()) if self.plant_cls is not None else set()
        plant_kw = {k: v for k, v in sys_kw.items() if k in plant_names}
        sys_kw = {k: v for k, v in sys_kw.items() if k not in plant_names}
        self.system: System = self.make_system(**sys_kw)
        self.plant: System = self.make_plant(self.system, self.order, **plant_kw)
        self.task = self.make_task(self.system, **task_kw)
        if self.goal_mode is not None:
            task_kw = GoalMode.task_kwargs(task_kw, self.task.start_low, self.task.start_high)
            self.task = self.make_task(self.system, **task_kw)
        opts = {
            "dt": 0.05,
            "u_max": np.ones(self.system.m),
            "clock": False,
            "clock_frequencies": (1.0, 2.0),
            "terminate_on_success": True,
            "render_extent": (-4.0, 4.0, -4.0, 4.0),
            "render_size": (512, 512),
            "compiled": True,
            **self.env_defaults,
            **env_kw,
        }
        if self.goal_mode is not None:
            opts = GoalMode.env_options(opts, env_kw)
        # order 2: reach the env's default velocity bound from rest in 0.5 s
        opts.setdefault("a_max", 2.0 * np.asarray(self.env_defaults.get("u_max", np.ones(self.system.m)), dtype=float))
        opts.setdefault("tau_max", np.ones(self.plant.m))
        self._configure(opts, explicit=set(env_kw))
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode

        m = self.plant.m
        self.action_space = spaces.Box(-self.u_max.astype(np.float32), self.u_max.astype(np.float32), (m,), np.float32)
        lo, hi = self.task.obs_bounds()
        if self.order == 2:
            k = self.system.m  # the reduced velocities v, unbounded (cf. CartPole)
            lo, hi = np.concatenate([lo, np.full(k, -np.inf)]), np.concatenate([hi, np.full(k, np.inf)])
        if self.clock:
            k = 2 * len(self.clock_frequencies)
            lo, hi = np.concatenate([lo, -np.ones(k)]), np.concatenate([hi, np.ones(k)])
        with np.errstate(over="ignore"):  # bounds beyond float32 (a huge state_bound) are +-inf in the Box
            self.observation_space = spaces.Box(lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32)
        # observations are clipped to the space: a step that leaves the arena (and ends the
        # episode out of bounds) may overshoot the bounds, and no value may overflow float32
        f32 = float(np.finfo(np.float32).max)
        self._obs_clip = (np.maximum(lo, -f32), np.minimum(hi, f32))
        if self.goal_mode is not None:
            self.observation_space = self.goal_mode.attach(self)
            # an instance attribute, so that only goal-conditioned envs look like goal envs
            # to SB3 (which tests hasattr(env.unwrapped, "compute_reward"))
            self.compute_reward = self.goal_mode.compute_reward
            self.goal_distance = self.goal_mode.goal_distance

        self.state: np.ndarray = np.zeros(self.plant.state_dim)
        self.goal: np.ndarray = self.task.goal.copy()
        self.t: float = 0.0
        self._trail: list[np.ndarray] = []
        self._canvas = None
        self._window = None
        self._clock_obj = None
        self._action_shape = (m,)
        #: why this env runs the numpy methods, or None: it runs the compiled step
        self.kernel_unavailable: str | None = kernel_unavailable(self)
        if self.kernel_unavailable is None:
            check_kernel_contract(self)
        self._kernel = None
        self._kernel_key: tuple = ()
        self._kernel_gen = -1

    def _rebuild(self) -> None:
        """After unpickling (or a deep copy): the compiled step is fetched again on the next
        step (from the same generated module); a new window and canvas on the next `render`."""
        self._canvas = self._window = self._clock_obj = None
        self._kernel = None
        self._kernel_key = ()
        self._kernel_gen = -1

    # ----- construction hooks ----------------------------------------------------------
    @classmethod
    def make_system(cls, **kwargs: Any) -> System:
        return cls.system_cls(**kwargs)

    @classmethod
    def make_plant(cls, system: System, order: int, **kwargs: Any) -> System:
        """The model the env integrates: the system (order 1), SecondOrder(system) (7.43),
        or `plant_cls(system=system, **kwargs)` for dynamic envs."""
        if cls.plant_cls is not None:
            return cls.plant_cls(system=system, **kwargs)
        return system if order == 1 else SecondOrder(system)

    @classmethod
    def make_task(cls, system: System, **kwargs: Any) -> PointStabilization:
        return cls.task_cls(system, **kwargs)

    @classmethod
    def _plant_param_names(cls) -> tuple[str, ...]:
        return cls.plant_cls.Params.field_names() if cls.plant_cls is not None else ()

    @classmethod
    def allowed_kwargs(cls) -> tuple[str, ...]:
        return ENV_OPTIONS + TaskConfig.field_names() + cls.system_cls.Params.field_names() + cls._plant_param_names() + cls.system_kwargs

    @classmethod
    def _parse_order(cls, order: Any) -> int:
        ok = isinstance(order, (int, np.integer)) and not isinstance(order, (bool, np.bool_)) and int(order) in cls.orders
        if not ok:
            raise ValueError(f"order must be one of {list(cls.orders)} for {cls.__name__} (1: kinematic, 2: second-order/dynamic), got {order!r}")
        return int(order)

    @classmethod
    def _split_kwargs(cls, kwargs: dict[str, Any]) -> tuple[dict, dict, dict]:
        env_kw, task_kw, sys_kw = {}, {}, {}
        sys_names = set(cls.system_cls.Params.field_names()) | set(cls._plant_param_names()) | set(cls.system_kwargs)
        unknown = []
        for k, v in kwargs.items():
            if k in ENV_OPTIONS:
                env_kw[k] = v
            elif k in TaskConfig.field_names():
                task_kw[k] = v
            elif k in sys_names:
                sys_kw[k] = v
            else:
                unknown.append(k)
        if unknown:
            raise ValueError(f"unknown keyword argument(s) {sorted(unknown)} for {cls.__name__}; allowed: {sorted(cls.allowed_kwargs())}")
        return env_kw, task_kw, sys_kw

    def _configure(self, opts: dict[str, Any], explicit: set[str] = frozenset()) -> None:
        # An upper bound keeps a typo (dt=1e9) from turning one step into an endless
        # integration (substepped RK4, pymunk substeps).
        check_range("dt", opts["dt"], 0.0, MAX_DT, closed=(False, True))
        self.dt = float(opts["dt"])
        max_dt = float(getattr(self.plant, "max_dt", math.inf))  # e.g. a substepped physics twin
        if self.dt > max_dt:
            raise ValueError(f"dt must be in (0, {max_dt:g}] for {type(self.plant).__name__}, got {opts['dt']!r}")
        m = self.plant.m
        name = self.plant.action_bound_name
        for other in ("u_max", "a_max", "tau_max"):
            if other != name and other in explicit:
                meaning = {"u_max": "velocity inputs u (order=1)", "a_max": "accelerations a (order=2)", "tau_max": "forces/torques tau (dynamic envs)"}
                raise ValueError(f"{other} bounds the {meaning[other]}; this env's actions are bounded by {name} "
                                 f"(order={self.order}), the only action bound allowed here")
        try:
            u_max = real_array(opts[name])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name} must be {m} positive numbers, got {opts[name]!r}") from exc
        if u_max.ndim == 0:
            u_max = np.full(m, float(u_max))
        # the bound must be representable in the float32 action space (else Box(-inf, inf))
        f32 = float(np.finfo(np.float32).max)
        if u_max.shape != (m,) or not np.all(np.isfinite(u_max)) or np.any(u_max <= 0) or np.any(u_max > f32):
            raise ValueError(f"{name} must be {m} finite numbers in (0, {f32:.4g}], got {np.asarray(opts[name]).tolist()}")
        #: the action bound, whatever its kwarg name (u_max, a_max or tau_max)
        self.u_max = u_max
        self.clock = _as_bool("clock", opts["clock"])
        freqs = tuple(opts["clock_frequencies"]) if np.ndim(opts["clock_frequencies"]) else (opts["clock_frequencies"],)
        if len(freqs) == 0:
            raise ValueError("clock_frequencies must contain at least one frequency")
        for w in freqs:
            check_positive("clock_frequencies", w)
        self.clock_frequencies = tuple(float(w) for w in freqs)
        self.terminate_on_success = _as_bool("terminate_on_success", opts["terminate_on_success"])
        #: False: this env runs the numpy methods, not the compiled step (the reference path)
        self.compiled = _as_bool("compiled", opts["compiled"])
        try:
            ext = tuple(float(v) for v in opts["render_extent"])
        except (TypeError, ValueError):
            ext = ()
        if len(ext) != 4 or not all(math.isfinite(v) for v in ext) or ext[1] <= ext[0] or ext[3] <= ext[2]:
            raise ValueError(f"render_extent must be (xmin, xmax, ymin, ymax) with xmin < xmax, ymin < ymax, got {opts['render_extent']!r}")
        self.render_extent = ext
        try:
            size = tuple(int(v) for v in opts["render_size"])
        except (TypeError, ValueError):
            size = ()
        if len(size) != 2 or min(size) < 16:
            raise ValueError(f"render_size must be (width, height) of at least 16 pixels, got {opts['render_size']!r}")
        self.render_size = size

    # ----- batched transition (shared by the single env and the native vector env) -----
    @property
    def q(self) -> np.ndarray:
        """The current configuration q (the first system.n entries of the state x)."""
        return self.plant.configuration(self.state)

    def observe(self, state: np.ndarray, goal: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        """Observation of a batch: state (..., state_dim), goal (..., n), t (...,) -> float32 (..., obs_dim).

        In goal-conditioned mode: a dict of such batched arrays (`GoalMode.observe`).
        """
        if self.goal_mode is not None:
            return self.goal_mode.observe(self.plant.configuration(state), goal, t)
        obs = self.task.observe(self.plant.configuration(state), goal)
        if self.order == 2:
            obs = np.concatenate([obs, self.plant.velocity(state)], axis=-1)
        if self.clock:
            obs = np.concatenate([obs, self.clock_features(np.broadcast_to(t, obs.shape[:-1]))], axis=-1)
        return self._clip_obs(obs)

    def observe_error(self, e: np.ndarray, t: np.ndarray | float, q: np.ndarray | None = None) -> np.ndarray:
        """`observe` at order 1 given the error e = task.error(q, goal) already computed (as by
        `transition`) and the configuration q; used by the vector env when `observe` is not
        overridden."""
        if self.order != 1:
            raise ValueError("observe_error needs the velocities at order 2; use observe(state, goal, t)")
        obs = self.task.observe_error(e, q)
        if self.clock:
            obs = np.concatenate([obs, self.clock_features(np.broadcast_to(t, obs.shape[:-1]))], axis=-1)
        return self._clip_obs(obs)

    def clock_features(self, t: float | np.ndarray) -> np.ndarray:
        """[sin(w t), cos(w t)] for each clock frequency w, shape (..., 2k)."""
        t = np.asarray(t, dtype=float)[..., None]
        w = np.asarray(self.clock_frequencies)
        return np.concatenate([np.sin(w * t), np.cos(w * t)], axis=-1)

    def transition(self, state: np.ndarray, goal: np.ndarray, t: np.ndarray | float, u: np.ndarray) -> Transition:
        """One control period for a batch: pure function of (state, goal, t, u), u already clipped.

        A non-finite integration result, or a finite one whose cost overflows (a runaway step
        under huge action bounds), is a numerical fault: the previous state is kept and the
        episode ends, so no NaN/inf ever reaches an observation or a reward. Runs the compiled
        step (`kernels.step`) unless `kernel_unavailable` says why not; then, and for the
        tests, `transition_reference` (the numpy methods of the plant and task).
        """
        kernel = self.step_kernel()
        if kernel is None:
            return self.transition_reference(state, goal, t, u)
        return self._kernel_transition(kernel, state, goal, t, u, clip=False)

    def step_kernel(self):
        """The compiled step of this env's current configuration, or None (`kernel_unavailable`).

        Fetched on first use and again when the configuration it was built from changes
        (dt, the bounds, the task, the system or its parameters rebound)."""
        if self._kernel_gen == GENERATION[0]:
            return self._kernel
        if self.kernel_unavailable is not None:
            return None
        task = self.task
        # the instance dicts' sizes: a new attribute may shadow a method the kernel reproduces
        key = (self.dt, self.terminate_on_success, self.clock, id(self.u_max), id(task), id(self.system), id(self.system.params),
               task.pos_tol, task.ang_tol, id(task.error_weights), id(task.state_bound), id(task.config), self.clock_frequencies,
               len(self.__dict__), len(task.__dict__), len(self.system.__dict__))
        if self._kernel is None or key != self._kernel_key:
            check_kernel_contract(self)
            self._kernel = env_step_kernel(self)
            self._kernel_key = key
        self._kernel_gen = GENERATION[0]
        return self._kernel

    #: attributes rebound every step or reset (the episode state, generators, caches): setting
    #: them does not change the configuration the kernel was built from
    _STEP_ATTRS: ClassVar[frozenset[str]] = frozenset({
        "state", "goal", "t", "_trail", "_kernel", "_kernel_key", "_kernel_gen", "_np_random", "_np_random_seed",
        "_canvas", "_window", "_clock_obj", "render_mode", "spec",
    })

    def __setattr__(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)
        if name not in self._STEP_ATTRS:
            touched()

    def _kernel_transition(self, kernel, state, goal, t, a, *, clip: bool) -> Transition:
        state = np.asarray(state, dtype=float)
        batch = state.shape[:-1]
        n = state.shape[-1]
        goal = np.broadcast_to(np.asarray(goal, dtype=float), batch + (self.system.n,))
        a = np.broadcast_to(np.asarray(a, dtype=float), batch + (self.plant.m,))
        t = np.asarray(t, dtype=float)
        tb = np.broadcast_to(t, batch)
        f = kernel(np.ascontiguousarray(state.reshape(-1, n)), np.ascontiguousarray(goal.reshape(-1, self.system.n)),
                   np.ascontiguousarray(tb.reshape(-1)), np.ascontiguousarray(a.reshape(-1, a.shape[-1])), clip=clip)
        if batch != (f["state"].shape[0],):
            f = {k: v.reshape(batch + v.shape[1:]) for k, v in f.items()}
        if self.goal_mode is not None:
            f["obs"] = kernel.split_goal_obs(f["obs"])
        return Transition(t=t + self.dt, **f)

    def goal_transition(self, kernel, state: np.ndarray, goal: np.ndarray, t: np.ndarray, u: np.ndarray) -> tuple[Transition, np.ndarray]:
        """A goal-conditioned batch (B, n) through the compiled step, u clipped: the transition
        (its obs the Dict) and the step's reward compute_reward(obs, {"u": u}) (B,)."""
        f = kernel(state, goal, t, u, clip=False)
        flat = f["obs"]
        f["obs"] = kernel.split_goal_obs(flat)
        return Transition(t=t + self.dt, **f), self._goal_reward(kernel, flat, f["obs"], u)

    def transition_reference(self, state: np.ndarray, goal: np.ndarray, t: np.ndarray | float, u: np.ndarray) -> Transition:
        """`transition` by the numpy methods of the plant and task (the reference of the kernel)."""
        state_new = self.plant.step(state, u, self.dt)
        fault = _nonfinite_rows(state_new)
        for _ in range(2):
            if fault.any():
                state_new = np.where(fault[..., None], state, state_new)
            q_new = self.plant.configuration(state_new)
            e = self.task.error(q_new, goal)
            oob = np.asarray(self.task.out_of_bounds(q_new))
            singular = np.asarray(self.plant.singular(state_new))
            success = np.asarray(self.task.is_success(e))
            reward = np.asarray(self.task.reward(e, u, self.u_max, self.dt, oob), dtype=float)
            if self.order == 2:
                v_new = self.plant.velocity(state_new)
                success = success & np.asarray(self.task.velocity_settled(v_new))
                reward = reward - self.dt * np.asarray(self.task.velocity_cost(v_new), dtype=float)
            error = np.asarray(self.task.error_norm(e))
            if math.isfinite(np.add.reduce(reward, axis=None) + np.add.reduce(error, axis=None)):
                break  # a finite sum has finite terms: no overflow anywhere (the common case)
            overflow = ~(np.isfinite(reward) & np.isfinite(error)) & ~fault
            if not np.any(overflow):
                break
            fault = fault | overflow
        t_new = np.asarray(t, dtype=float) + self.dt
        terminated = oob | singular | fault
        if self.terminate_on_success:
            terminated = terminated | success
        return Transition(
            state=state_new,
            t=t_new,
            reward=reward,
            terminated=terminated,
            error=error,
            success=success,
            out_of_bounds=oob,
            singular=singular,
            fault=fault,
            e=e,
        )

    def clip_action(self, a: np.ndarray) -> np.ndarray:
        """Clip validated actions to the action bounds (documented behaviour)."""
        a = np.asarray(a, dtype=float)
        if a.ndim < 2:
            return np.clip(a, -self.u_max, self.u_max)
        # column by column with scalar bounds: the same values as np.clip(a, -u_max, u_max),
        # without numpy iterating an inner loop of length m per row
        out = np.empty_like(a)
        for i, hi in enumerate(self.u_max.tolist()):
            # = np.clip(a_i, -hi, hi) for the finite validated actions, without np.clip's overhead
            np.minimum(np.maximum(a[..., i], -hi), hi, out=out[..., i])
        return out

    def _clip_obs(self, obs: np.ndarray) -> np.ndarray:
        """np.clip(obs, *self._obs_clip).astype(float32): the observation within its Box."""
        lo, hi = self._obs_clip
        return np.minimum(np.maximum(obs, lo), hi).astype(np.float32)

    @property
    def active_drawer(self) -> Any:
        """The env's drawer, or the generic view (`rendering.generic`) if it declares none."""
        if self.drawer is not None:
            return self.drawer
        from nonholonomic_envs.envs.rendering import generic

        return generic

    def _after_step(self) -> None:
        if self.render_mode is not None:
            self._trail.append(self.active_drawer.trail_point(self.system, self.q))
            if len(self._trail) > 2000:
                del self._trail[:1000]
        if self.render_mode == "human":
            self.render()

    def _is_success(self, state: np.ndarray, e: np.ndarray) -> np.ndarray:
        ok = np.asarray(self.task.is_success(e))
        if self.order == 2:
            ok = ok & np.asarray(self.task.velocity_settled(self.plant.velocity(state)))
        return ok

    def _info(self, e: np.ndarray, success: bool) -> dict[str, Any]:
        return {"error": float(self.task.error_norm(e)), "is_success": bool(success), "t": self.t}

    # ----- gym API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.goal, self.state = self.sample_reset(self.np_random, options)
        self.t = 0.0
        self._trail = [self.active_drawer.trail_point(self.system, self.q)]
        e = self.task.error(self.q, self.goal)
        info = self._info(e, bool(self._is_success(self.state, e)))
        if self.render_mode == "human":
            self.render()
        return self.observe(self.state, self.goal, self.t), info

    def sample_reset(self, rng: np.random.Generator, options: dict[str, Any] | None) -> tuple[np.ndarray, np.ndarray]:
        """(goal, start state x) for a new episode: from `options` if given, else sampled with rng.

        At order 2 the sampled start is at rest (v = 0); `options["state"]` may be q (v = 0)
        or the full state x = (q, v).
        """
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a dict with the allowed keys ['goal', 'state'] (or None), got {options!r}")
        if not options:  # the common case (every autoreset)
            goal = self.task.sample_goal(rng)
            return np.asarray(goal, dtype=float), np.asarray(self._lift(self.task.sample_start(rng, goal)), dtype=float)
        options = dict(options)
        unknown = set(options) - {"state", "goal"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: ['goal', 'state']")
        has_state = options.get("state") is not None
        x0 = self._validate_start(options["state"]) if has_state else None
        if options.get("goal") is not None:
            goal = self.task.validate_state(options["goal"], "goal")
        elif has_state:
            # a task whose goal depends on the start (PPR-v0's reconfiguration) derives it
            goal = self.task.sample_goal_given_start(rng, self.plant.configuration(x0))
        else:
            goal = self.task.sample_goal(rng)
        if x0 is None:
            x0 = self._lift(self.task.sample_start(rng, goal))
        return np.asarray(goal, dtype=float), np.asarray(x0, dtype=float)

    def _lift(self, q: np.ndarray) -> np.ndarray:
        """The plant state at rest at configuration q (order 1: q itself)."""
        return np.asarray(q, dtype=float) if self.order == 1 else self.plant.join(q)

    def _validate_start(self, state: Any) -> np.ndarray:
        n = self.system.n
        if self.order == 2:
            try:
                arr = real_array(state)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"state must be q ({n} numbers) or (q, v) ({self.plant.state_dim} numbers), got {state!r}") from exc
            if arr.shape == (self.plant.state_dim,):
                v = arr[n:]
                if not np.all(np.isfinite(v)):
                    raise ValueError(f"state: the velocities v must be finite, got {v.tolist()}")
                return self.plant.join(self.task.validate_state(arr[:n], "state"), v)
            if arr.shape != (n,):
                raise ValueError(f"state must have shape ({n},) (q, v = 0) or ({self.plant.state_dim},) (q, v), got shape {arr.shape}")
        return self._lift(self.task.validate_state(state, "state"))

    def step(self, action: Any):
        kernel = self.step_kernel()
        if kernel is not None:
            return self._step_compiled(kernel, action) if self.goal_mode is None else self._step_compiled_goal(kernel, action)
        u = self.clip_action(validate_action(action, self.plant.m))
        tr = self.transition(self.state, self.goal, self.t, u)
        self.state = tr.state
        self.t = float(tr.t)
        info = {"error": float(tr.error), "is_success": bool(tr.success), "t": self.t, "out_of_bounds": bool(tr.out_of_bounds)}
        if tr.singular:
            info[self.plant.singular_reason()] = True
        if tr.fault:
            info["numerical_fault"] = True
        self._after_step()
        obs = self.observe(self.state, self.goal, self.t)
        reward = float(tr.reward)
        if self.goal_mode is not None:
            # the reward *is* compute_reward of this observation (HER and SB3's check_env rely on it)
            info["u"] = u.copy()
            reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], info))
        return obs, reward, bool(tr.terminated), False, info

    def _step_compiled(self, kernel, action: Any):
        """`step` through the compiled step, which clips the action itself (one call)."""
        if type(action) is np.ndarray and action.shape == self._action_shape and action.dtype in _KERNEL_ACTION_DTYPES:
            a = action  # the kernel reads these dtypes itself and reports a non-finite entry
        else:
            a = validate_action(action, self.plant.m)
        state, obs, (reward, error, success, oob, singular, fault, terminated) = kernel.step_one(self.state, self.goal, self.t, a)
        if reward != reward:  # NaN: a non-finite action, refused with the standard message
            validate_action(action, self.plant.m)
        return obs, reward, terminated, False, self._commit_step(state, error, success, oob, singular, fault)

    def _step_compiled_goal(self, kernel, action: Any):
        """`step` of a goal-conditioned env through the compiled step: the Dict observation from
        the kernel, the reward compute_reward of it with the applied input u (`_goal_reward`)."""
        u = self.clip_action(validate_action(action, self.plant.m))
        state, flat, (_, error, success, oob, singular, fault, terminated) = kernel.step_one(self.state, self.goal, self.t, u)
        info = self._commit_step(state, error, success, oob, singular, fault)
        info["u"] = u.copy()
        obs = kernel.split_goal_obs(flat)
        reward = float(self._goal_reward(kernel, flat[None], {k: v[None] for k, v in obs.items()}, u[None])[0])
        return obs, reward, terminated, False, info

    def _commit_step(self, state: np.ndarray, error: float, success: bool, oob: bool, singular: bool, fault: bool) -> dict[str, Any]:
        """Take the compiled step's new state, advance t, and return the step's info."""
        self.state = state
        self.t = self.t + self.dt
        info = {"error": error, "is_success": success, "t": self.t, "out_of_bounds": oob}
        if singular:
            info[self.plant.singular_reason()] = True
        if fault:
            info["numerical_fault"] = True
        if self.render_mode is not None:
            self._after_step()
        return info

    def _goal_reward(self, kernel, flat: np.ndarray, obs: dict[str, np.ndarray], u: np.ndarray) -> np.ndarray:
        """compute_reward(achieved_goal, desired_goal, {"u": u}) of the kernel's goal-conditioned
        rows: flat (B, obs_dim), their Dict obs, the applied inputs u (B, m). Compiled where it is
        bitwise compute_reward (`StepKernel.goal_reward_exact`), else compute_reward itself."""
        if kernel.goal_reward_exact:
            return kernel.goal_reward(flat, u)
        return np.asarray(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], {"u": u}), dtype=np.float64)

    # ----- rendering ---------------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human' to gym.make")
            return None
        from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors

        if self._canvas is None:
            self._canvas = Canvas(self.render_size, self.render_extent)
        c = self._canvas
        c.clear()
        c.grid(1.0)
        drawer = self.active_drawer
        drawer.draw(c, self.system, self.goal, ghost=True)
        if len(self._trail) >= 2:
            c.polyline(np.asarray(self._trail), Colors.trail, 2)
        drawer.draw(c, self.system, self.q, ghost=False)
        c.scale_bar(1.0)
        e = self.task.error(self.q, self.goal)
        speed = f"  |v| = {float(np.linalg.norm(self.plant.velocity(self.state))):.2f}" if self.order == 2 else ""
        c.text(f"{self.spec.id if self.spec else type(self).__name__}  t = {self.t:5.2f} s  |e| = {float(self.task.error_norm(e)):.3f}{speed}", (8, 6))
        if self.render_mode == "rgb_array":
            return c.to_array()
        pg = c.pg
        if self._window is None:
            pg.display.init()
            self._window = pg.display.set_mode(self.render_size)
            self._clock_obj = pg.time.Clock()
        self._window.blit(c.surface, (0, 0))
        pg.event.pump()
        pg.display.flip()
        self._clock_obj.tick(self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._window is not None:
            import pygame

            pygame.display.quit()
            self._window = None
        self._canvas = None
