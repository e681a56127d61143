"""Which envs run the compiled step, and the numbers they hand it.

An env runs `kernels.step` when its env, task, system and plant classes (the plant: the
kinematic system itself, its order-2 lift or a dynamic model) describe every method the
kernel reproduces. A class that
overrides one of those methods in Python must either describe the change to the kernel too
(override the paired description: `_build_symbolic` / `flow_expr` for the flow,
`relative_expr` for the goal-frame error, `singular_expr`, `kernel_shape_expr` for the
observation) or declare `compiled = False`, which selects the numpy methods. Anything else
raises `TypeError` when the env is made: nothing falls back silently. `gym.make(ID,
compiled=False)` selects the numpy methods for one env (the reference the tests compare with).
"""

from __future__ import annotations

from typing import Any

__all__ = ["kernel_unavailable", "check_kernel_contract", "env_step_kernel", "GENERATION", "touched"]

#: bumped whenever an attribute of an env (other than its per-step state), task or system is
#: rebound: an env re-reads its configuration for the kernel only then (`NonholonomicEnv.step_kernel`)
GENERATION = [0]


def touched() -> None:
    GENERATION[0] += 1

#: method the kernel reproduces -> the kernel description a subclass must override with it
#: (None: the kernel has the base class's formula only; a Python override needs compiled = False)
SYSTEM_CONTRACT: dict[str, tuple[str, ...]] = {
    # an overridden flow is a closed form or a special integration: `_build_symbolic` alone
    # (which the kernel would integrate with RK4) does not describe it
    "step": ("flow_expr", "steering_stop"),
    "flow": ("flow_expr", "steering_stop"),
    "qdot": ("_build_symbolic",),
    "wrap": ("angle_mask",),
    "relative": ("relative_expr",),
    "singular": ("singular_expr",),
}
TASK_CONTRACT: dict[str, tuple[str, ...]] = {
    "error": (),
    "error_norm": (),
    "is_success": (),
    "out_of_bounds": (),
    "reward": (),
    "observe": ("kernel_shape_expr",),
    "observe_error": ("kernel_shape_expr",),
    "shape": ("kernel_shape_expr",),
}
ENV_CONTRACT: dict[str, tuple[str, ...]] = {
    "transition": (),
    "transition_reference": (),
    "clip_action": (),
    "observe": (),
    "observe_error": (),
    "clock_features": (),
}


def _owner(cls: type, name: str) -> type | None:
    for c in cls.__mro__:
        if name in c.__dict__:
            return c
    return None


def _check(obj: Any, contract: dict[str, tuple[str, ...]], base: type, what: str) -> None:
    cls = type(obj)
    for name, described_by in contract.items():
        if name in getattr(obj, "__dict__", {}):
            raise TypeError(f"{what} {cls.__name__} has an instance attribute {name!r} shadowing the method the compiled step reproduces; "
                            "make the env with compiled=False to run the numpy methods")
        owner = _owner(cls, name)
        if owner is None or owner is base or not issubclass(owner, base):
            continue
        described = [d for d in described_by if (o := _owner(cls, d)) is not None and issubclass(o, owner)]
        if not described:
            hint = f"override {' or '.join(described_by)} with it, or " if described_by else ""
            raise TypeError(f"{owner.__qualname__}.{name} overrides {base.__name__}.{name} in Python, and the compiled step does not know it: "
                            f"{hint}set `compiled = False` on {owner.__name__} (the numpy methods), or make the env with compiled=False")


def kernel_unavailable(env: Any) -> str | None:
    """Why this env runs the numpy methods, or None if it runs the compiled step."""
    from nonholonomic_envs.jit import numba_available

    if not env.compiled:
        return "made with compiled=False"
    for obj in (type(env), type(env.task), type(env.system), type(env.plant)):
        if getattr(obj, "compiled", True) is False:
            return f"{obj.__name__} declares compiled = False"
    plant = env.plant
    if plant is not env.system and env.system.steering_stop() is not None:
        # at order 2 the stop acts on the velocity state: the numpy lift zeroes the steering
        # rate at the stop (`apply_steering_stop` in qdot), a switch the printed G v lacks
        return f"the steering stop of {type(env.system).__name__} at order 2 is a state-dependent switch the kernel does not generate"
    if len(plant.angle_mask) != plant.n or len(env.system.angle_mask) != env.system.n:
        return "angle mask and state dimension disagree"
    if not numba_available():
        return "numba is not installed"
    return None


def check_kernel_contract(env: Any) -> None:
    """Raise TypeError if a class overrides what the kernel reproduces without saying so."""
    from nonholonomic_envs.envs.core import NonholonomicEnv
    from nonholonomic_envs.envs.tasks import PointStabilization
    from nonholonomic_envs.systems.base import System

    _check(env.system, SYSTEM_CONTRACT, System, "system")
    if env.plant is not env.system:
        _check(env.plant, SYSTEM_CONTRACT, System, "plant")
    _check(env.task, TASK_CONTRACT, PointStabilization, "task")
    _check(env, ENV_CONTRACT, NonholonomicEnv, "env")


def env_step_kernel(env: Any):
    """The `StepKernel` of this env's current configuration (compiled on first use per structure)."""
    import numpy as np
    import sympy as sp

    from nonholonomic_envs.kernels.step import StepKernel, TaskLayout, obs_dim

    km = _model(env.system, env.plant)
    task = env.task
    shape = tuple(sp.sympify(s) for s in task.kernel_shape_expr(km.q))
    goal_mode = env.goal_mode
    layout = TaskLayout(lin=tuple(int(i) for i in task._lin_idx), ang=tuple(int(i) for i in task._ang_idx), shape=shape,
                        n_clock=len(env.clock_frequencies) if env.clock else 0,
                        goal_reward=None if goal_mode is None else goal_mode.reward_type)
    if goal_mode is None:
        lo, hi = env._obs_clip
    else:  # the Dict's "observation" then its "desired_goal", each clipped to its space
        if tuple(task.angle_mask) != tuple(km.angle_mask[: km.nq]):
            raise ValueError("the goal-conditioned kernel encodes the configuration with the system's angle mask, the task's differs")
        space = env.observation_space
        lo = np.concatenate([space["observation"].low, space["desired_goal"].low]).astype(float)
        hi = np.concatenate([space["observation"].high, space["desired_goal"].high]).astype(float)
    if len(lo) != obs_dim(km, layout):
        raise ValueError(f"the observation of {type(env).__name__} has {len(lo)} entries, the kernel's layout {obs_dim(km, layout)}: "
                         "describe its extra entries in kernel_shape_expr")
    consts = {
        "scal": [env.dt, task.pos_tol, task.ang_tol, task.config.input_weight, task.config.out_of_bounds_penalty, float(env.terminate_on_success),
                 task.config.velocity_weight, task.vel_tol],
        "p": km.params_array(),
        "u_max": env.u_max,
        "w": task.error_weights,
        "bound": [task.state_bound[i] for i in task._lin_idx],
        "obs_lo": lo,
        "obs_hi": hi,
        "freqs": env.clock_frequencies if env.clock else (),
    }
    return StepKernel(km, layout, consts)


def _model(system: Any, plant: Any):
    """The plant's `KernelModel`, memoised per structure and parameter values (at most
    `_MODELS_MAX` of them: a parameter sweep does not grow the memo without bound)."""
    from nonholonomic_envs.kernels.model import kernel_model

    key = (tuple(system.kernel_structure()), system.params) if plant is system else (
        tuple(plant.kernel_structure()), plant.params, tuple(system.kernel_structure()), system.params)
    km = _MODELS.get(key)
    if km is None:
        if len(_MODELS) >= _MODELS_MAX:
            _MODELS.pop(next(iter(_MODELS)))
        km = _MODELS[key] = kernel_model(system, plant)
    return km


_MODELS_MAX = 256


_MODELS: dict[Any, Any] = {}
