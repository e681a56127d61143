"""Fused compiled transitions: the whole batched step of an env in one compiled call.

`NonholonomicEnv.transition` followed by `observe_error` is ~60 numpy calls per step; on a
batch of thousands of rows each is a full pass over memory, and the float64 sin/cos passes
(libm: no SIMD) dominate. For the envs RL users step by the million, a kernel compiled with
numba does the same arithmetic row by row: clip the action, the system's step (flow and
angle wrap), the task's error, success, out-of-bounds test, reward and error norm, and the
clipped float32 observation; a second kernel gives the observation, error and success of
the rows the vector env has just reset (its autoreset), which the numpy path computes with
some twenty calls on a handful of rows. The kernels are in `envs.fused_kernels`, imported on
first use.

Same results, not approximately. Each kernel performs the IEEE operations of the batched
numpy methods it replaces, in the same order (no fast-math: LLVM may not reassociate or
contract; vectorized IEEE operations round like scalar ones), and numba's
`math.sin`/`math.cos` are libm's, which numpy's float64 loops also call. tests/envs/test_fused.py
checks the fused step bitwise against `transition` + `observe_error` on random batches
(angles at the wrap, w = 0, out of bounds, at the goal), the reset rows against `error`,
`error_norm`, `is_success` and `observe_error`, and the vector env against single envs. A
row whose step is not finite (a numerical fault, see `NonholonomicEnv.transition`) makes
the kernel report failure, and the caller recomputes the whole batch with the numpy
methods, which handle it.

When it applies. `fused_step_for(env)` returns a kernel only when the env's arithmetic is
the one the kernel was written against: the registered system and task classes' own methods
(a subclass overriding any of them, or an instance attribute shadowing one, falls back to
numpy), order 1, no clock features, no goal conditioning, and numba importable. numba is a
dependency of the package; without it everything still runs on the numpy path.

Kernels so far: the unicycle (7.26) under `PointStabilization` (`Unicycle-v0`), the env
the single-env throughput target (benchmarks/RESULTS.md) is stated for.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nonholonomic_envs.jit import numba_available
from nonholonomic_envs.scalar import provided_by

__all__ = ["FusedStep", "fused_step_for"]


class FusedStep:
    """The compiled step of one prototype env (see `fused_step_for`)."""

    #: buckets of the mean heading in which the step kernel orders its libm calls
    BUCKETS = 128

    def __init__(self, step_kernel: Any, reset_kernel: Any, consts: np.ndarray) -> None:
        self._step, self._reset, self._consts = step_kernel, reset_kernel, consts
        self._scratch: dict[int, tuple[np.ndarray, ...]] = {}  # the step kernel's work arrays, per batch size

    def __call__(self, state: np.ndarray, goal: np.ndarray, a: np.ndarray) -> tuple[dict[str, Any], np.ndarray] | None:
        """(fields, obs): the `Transition` fields of `env.transition(state, goal, t,
        clip_action(a))` except t, and `env.observe_error(e)`, for the validated, *unclipped*
        actions a (N, m); None when a row needs the numpy path (not finite, or a heading far
        outside [-pi, pi): the numpy methods handle it, e.g. as a numerical fault)."""
        N = state.shape[0]
        scratch = self._scratch.get(N)
        if scratch is None:
            scratch = self._scratch[N] = (np.empty((7, N)), np.empty((2, N), dtype=np.intp), np.empty(self.BUCKETS + 1, dtype=np.intp))
        state_new = np.empty((N, 3))
        f = np.empty((2, N))
        b = np.empty((3, N), dtype=bool)
        obs = np.empty((N, 4), dtype=np.float32)
        ok = self._step(
            np.ascontiguousarray(state, dtype=float), np.ascontiguousarray(goal, dtype=float),
            np.ascontiguousarray(a, dtype=float), self._consts, state_new, f[0], f[1], b[0], b[1], b[2], obs, *scratch,
        )
        if not ok:
            return None
        zeros = np.zeros(N, dtype=bool)
        fields = {
            "state": state_new, "reward": f[0], "error": f[1], "success": b[0], "out_of_bounds": b[1], "terminated": b[2],
            "singular": zeros, "fault": zeros, "e": None,
        }
        return fields, obs

    def reset_rows(self, state: np.ndarray, goal: np.ndarray, idx: np.ndarray, error: np.ndarray, success: np.ndarray, obs: np.ndarray) -> bool:
        """Write error[i], success[i], obs[i] of the rows i in idx at their (reset) state and
        goal: `error_norm`, `is_success` of `error(state, goal)` and `observe_error` of it.
        False (nothing reliable written) when a row needs the numpy path."""
        return bool(self._reset(
            np.ascontiguousarray(state, dtype=float), np.ascontiguousarray(goal, dtype=float),
            np.asarray(idx, dtype=np.intp), self._consts, error, success, obs,
        ))


def fused_step_for(env: Any) -> FusedStep | None:
    """The fused step of this prototype env, or None (use the numpy path).

    `fused(state, goal, a)` steps the batched state (N, n) toward goal (N, n) under the
    validated, unclipped actions (N, m); `fused.reset_rows(...)` observes reset rows (see
    `FusedStep`)."""
    if not numba_available():
        return None
    from nonholonomic_envs.envs.core import NonholonomicEnv
    from nonholonomic_envs.envs.tasks import PointStabilization
    from nonholonomic_envs.systems.base import System
    from nonholonomic_envs.systems.unicycle import Unicycle

    system, task = getattr(env, "system", None), getattr(env, "task", None)
    if not isinstance(env, NonholonomicEnv) or type(system) is not Unicycle or task is None:
        return None
    if env.order != 1 or env.plant is not system or env.clock or getattr(env, "goal_mode", None) is not None:
        return None
    env_methods = {k: NonholonomicEnv for k in ("transition", "observe_error", "clip_action", "_clip_obs")}
    sys_methods = {"step": System, "singular": System, "flow": Unicycle, "wrap": Unicycle, "relative": Unicycle}
    task_methods = {k: PointStabilization for k in ("error", "observe_error", "is_success", "out_of_bounds", "reward", "error_norm")}
    expected = [(env, env_methods), (system, sys_methods), (task, task_methods)]
    if not all(provided_by(obj, name, cls) for obj, methods in expected for name, cls in methods.items()):
        return None
    lo, hi = env._obs_clip
    if not (lo[2] == -1.0 and hi[2] == 1.0 and lo[3] == -1.0 and hi[3] == 1.0):
        return None  # the kernel writes cos/sin unclipped (their clip is then the identity)
    u_lo, u_hi = env._u_lo, env._u_hi
    if any(-a != b for a, b in zip(u_lo, u_hi)):
        return None  # the reward normalizes by u_max = the upper bound
    w = [float(x) for x in task.error_weights]
    c = task.config
    consts = np.array([
        float(env.dt), u_lo[0], u_hi[0], u_lo[1], u_hi[1], w[0], w[1], w[2], float(c.input_weight),
        float(c.out_of_bounds_penalty), task.pos_tol, task.ang_tol, float(task.state_bound[0]), float(task.state_bound[1]),
        float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]), float(bool(env.terminate_on_success)),
    ])

    from nonholonomic_envs.envs import fused_kernels

    fused = FusedStep(fused_kernels.unicycle_step, fused_kernels.unicycle_reset_rows, consts)
    q0 = np.zeros((1, 3))
    # compile now (or load numba's on-disk cache), not in a user's step
    fused(q0, q0, np.zeros((1, 2)))
    fused.reset_rows(q0, q0, np.zeros(1, dtype=np.intp), np.empty(1), np.empty(1, dtype=bool), np.empty((1, 4), dtype=np.float32))
    return fused
