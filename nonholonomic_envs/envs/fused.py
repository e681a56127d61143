"""Fused compiled transitions: the whole batched step of an env in one loop over the rows.

`NonholonomicEnv.transition` followed by `observe_error` is ~60 numpy calls per step; on a
batch of thousands of rows each is a full pass over memory, and the float64 sin/cos passes
(libm: no SIMD) dominate. For the envs RL users step by the million, a kernel compiled with
numba does the same arithmetic row by row in one pass: clip the action, the system's step
(flow and angle wrap), the task's error, success, out-of-bounds test, reward and error norm,
and the clipped float32 observation.

Same results, not approximately. Each kernel performs the IEEE operations of the batched
numpy methods it replaces, in the same order (no fast-math: LLVM may not reassociate or
contract), and numba's `math.sin`/`math.cos` are libm's, which numpy's float64 loops also
call; tests/test_fused.py checks the fused step bitwise against `transition` + `observe_error`
on random batches (angles at the wrap, w = 0, out of bounds, at the goal) and the vector env
against single envs. A row whose step is not finite (a numerical fault, see
`NonholonomicEnv.transition`) makes the kernel report failure, and the caller recomputes the
whole batch with the numpy methods, which handle it.

When it applies. `fused_step_for(env)` returns a kernel only when the env's arithmetic is
the one the kernel was written against: the registered system and task classes' own methods
(a subclass overriding any of them, or an instance attribute shadowing one, falls back to
numpy), order 1, no clock features, no goal conditioning, and numba importable. numba is a
dependency of the package; without it everything still runs on the numpy path.

Kernels so far: the unicycle (7.26) under `PointStabilization` (`Unicycle-v0`), the env
issue 9's throughput target is stated for.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from nonholonomic_envs.jit import compiled, numba_available
from nonholonomic_envs.scalar import provided_by

__all__ = ["fused_step_for"]


PI = math.pi
TWO_PI = 2.0 * math.pi


def _unicycle_kernel(q, goal, a, c, state, reward, error, success, oob, terminated, obs, trig):  # pragma: no cover - compiled
    """One control period of `UnicycleEnv` for every row; False if a row needs the numpy path.

    Row i, with the operations of (in order) `NonholonomicEnv.clip_action`,
    `integrators.unicycle_flow` (the exact ZOH flow of (7.26)), `Unicycle.wrap`,
    `se2_relative`, `PointStabilization.{is_success, out_of_bounds, reward, error_norm}`,
    `encode_angles` and `NonholonomicEnv._clip_obs`.

    Two loops, because the first holds every libm call (sin of the half turn, sin/cos of the
    mean heading and of the goal heading, which LLVM pairs into one `sincos`) and a loop
    with calls cannot be vectorized; the second is call- and branch-free, so LLVM runs it
    4 rows per instruction. Vector IEEE add/mul/div/sqrt round exactly like the scalar ones
    (no fast-math, no FMA contraction), so this changes no bit. To stay branch-free the
    second loop wraps angles by one +-2 pi, which equals Python's/numpy's `%` when the angle
    lies in [-2 pi, 4 pi) (fmod is exact there, and x - 2 pi is exact by Sterbenz's lemma);
    a row outside that range (a user-assigned heading far from [-pi, pi)) or not finite (a
    numerical fault, see `NonholonomicEnv.transition`) makes the kernel return False, and the
    caller recomputes the batch with the numpy methods, which handle it. Arrays are indexed
    flat (row-major offsets with constant strides) so that LLVM sees the rows' independence.
    """
    dt, lo0, hi0, lo1, hi1, w0, w1, w2, iw, pen, pos_tol, ang_tol = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11]
    b0, b1, olo0, ohi0, olo1, ohi1 = c[12], c[13], c[14], c[15], c[16], c[17]
    stop_on_success = c[18] != 0.0
    n = q.shape[0]
    qf, gf, af, sf, of = q.reshape(-1), goal.reshape(-1), a.reshape(-1), state.reshape(-1), obs.reshape(-1)
    SH, CM, SM, CH, CG, SG = trig[0], trig[1], trig[2], trig[3], trig[4], trig[5]
    g_last = math.nan
    cg = sg = math.nan
    for i in range(n):
        w = af[2 * i + 1]
        w = hi1 if w > hi1 else (lo1 if w < lo1 else w)
        half = 0.5 * w * dt
        SH[i] = math.sin(half)
        mid = qf[3 * i + 2] + half
        CM[i] = math.cos(mid)
        SM[i] = math.sin(mid)
        if abs(half) > 1.5:
            CH[i] = math.cos(half)
        # the goal heading is usually the task's fixed one: its cos/sin once (same bits,
        # also for the sign of a zero)
        gth = gf[3 * i + 2]
        if gth != g_last or math.copysign(1.0, gth) != math.copysign(1.0, g_last):
            cg = math.cos(gth)
            sg = math.sin(gth)
            g_last = gth
        CG[i] = cg
        SG[i] = sg
    slow = 0
    for i in range(n):
        v = af[2 * i]
        v = hi0 if v > hi0 else (lo0 if v < lo0 else v)
        w = af[2 * i + 1]
        w = hi1 if w > hi1 else (lo1 if w < lo1 else w)
        th = qf[3 * i + 2]
        half = 0.5 * w * dt
        sh = SH[i]
        s = sh / half if half != 0.0 else 1.0
        chord = v * dt * s
        cm = CM[i]
        sm = SM[i]
        x = qf[3 * i] + chord * cm
        y = qf[3 * i + 1] + chord * sm
        xw = th + w * dt + PI
        far = not (xw >= -TWO_PI and xw < 2.0 * TWO_PI)
        xw = xw + TWO_PI if xw < 0.0 else (xw - TWO_PI if xw >= TWO_PI else xw)
        th1 = xw - PI
        sf[3 * i] = x
        sf[3 * i + 1] = y
        sf[3 * i + 2] = th1
        dx = x - gf[3 * i]
        dy = y - gf[3 * i + 1]
        cs = CG[i]
        sn = SG[i]
        # cos/sin of the new heading theta + w dt = mid + half from the flow's own values
        # (angle addition; cos(half) >= 0 for |half| <= pi/2), then rotated by the goal heading
        ch = math.sqrt(1.0 - sh * sh) if abs(half) <= 1.5 else CH[i]
        c1 = cm * ch - sm * sh
        s1 = sm * ch + cm * sh
        ex = cs * dx + sn * dy
        ey = -sn * dx + cs * dy
        xw = th1 - gf[3 * i + 2] + PI
        far = far or not (xw >= -TWO_PI and xw < 2.0 * TWO_PI)
        xw = xw + TWO_PI if xw < 0.0 else (xw - TWO_PI if xw >= TWO_PI else xw)
        et = xw - PI
        x2 = ex * ex
        y2 = ey * ey
        t2 = et * et
        lin = x2 + y2
        ok = math.sqrt(lin) < pos_tol and abs(et) < ang_tol
        out = abs(x) > b0 or abs(y) > b1
        cost = w0 * x2
        cost += w1 * y2
        cost += w2 * t2
        p = v / hi0
        r = w / hi1
        uc = p * p
        uc += r * r
        cost = cost + iw * uc
        rew = -dt * cost - pen * (1.0 if out else 0.0)
        err = math.sqrt(lin + t2)
        finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(th1) and math.isfinite(rew) and math.isfinite(err)
        slow += 1 if far or not finite else 0
        reward[i] = rew
        error[i] = err
        success[i] = ok
        oob[i] = out
        terminated[i] = out or (stop_on_success and ok)
        of[4 * i] = min(max(ex, olo0), ohi0)
        of[4 * i + 1] = min(max(ey, olo1), ohi1)
        of[4 * i + 2] = c1 * cs + s1 * sn
        of[4 * i + 3] = s1 * cs - c1 * sn
    return slow == 0


def fused_step_for(env: Any) -> Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[dict[str, np.ndarray], np.ndarray] | None] | None:
    """A fused `step(state, goal, a)` for this prototype env, or None (use the numpy path).

    The returned function takes the batched state (N, n), goal (N, n) and the validated,
    *unclipped* actions (N, m) and returns (fields, obs): the `Transition` fields of
    `env.transition(state, goal, t, clip_action(a))` except t (dict of arrays) and
    `env.observe_error(e)`; or None when a row is not finite (then the caller runs the numpy
    methods, which turn it into a numerical fault)."""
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
    kernel = compiled(_unicycle_kernel)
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

    trig: dict[int, np.ndarray] = {}  # the kernel's scratch rows, per batch size

    def step(state: np.ndarray, goal: np.ndarray, a: np.ndarray):
        N = state.shape[0]
        scratch = trig.get(N)
        if scratch is None:
            scratch = trig[N] = np.empty((6, N))
        state_new = np.empty((N, 3))
        f = np.empty((2, N))
        b = np.empty((3, N), dtype=bool)
        obs = np.empty((N, 4), dtype=np.float32)
        ok = kernel(
            np.ascontiguousarray(state, dtype=float), np.ascontiguousarray(goal, dtype=float),
            np.ascontiguousarray(a, dtype=float), consts, state_new, f[0], f[1], b[0], b[1], b[2], obs, scratch,
        )
        if not ok:
            return None
        zeros = np.zeros(N, dtype=bool)
        fields = {
            "state": state_new, "reward": f[0], "error": f[1], "success": b[0], "out_of_bounds": b[1], "terminated": b[2],
            "singular": zeros, "fault": zeros, "e": None,
        }
        return fields, obs

    q0 = np.zeros((1, 3))
    step(q0, q0, np.zeros((1, 2)))  # compile now (or load numba's on-disk cache), not in a user's step
    return step
