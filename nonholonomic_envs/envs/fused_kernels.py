"""Compiled kernels of `envs.fused` (imported lazily by it: this module imports numba).

`unicycle_step` is one control period of `Unicycle-v0` for every row of a batch;
`unicycle_reset_rows` is the observation, error and success of freshly reset rows (the
vector env's autoreset). Both do the IEEE operations of the numpy methods they reproduce, in
the same order (see `envs.fused` for the contract and the tests); the goal-frame error they
share is written once, in helpers numba inlines into both (`inline="always"`: numba IR
inlining, so the step's second loop stays call-free and vectorizable).
"""

from __future__ import annotations

import math

import numba

from nonholonomic_envs.integrators import SINC_COEFFS, SINC_POLY_MAX
from nonholonomic_envs.jit import INLINE_OPTIONS, KERNEL_OPTIONS

__all__ = ["unicycle_step", "unicycle_reset_rows"]

PI = math.pi
TWO_PI = 2.0 * math.pi
A1, A2, A3, A4, A5, A6 = SINC_COEFFS


@numba.njit(**INLINE_OPTIONS)
def _wrap_near(xw: float) -> tuple[float, bool]:  # pragma: no cover - compiled
    """(x % 2 pi, far) without a branch: one +-2 pi, equal to Python's/numpy's `%` for x in
    [-2 pi, 4 pi) (there fmod is exact and x - 2 pi is exact by Sterbenz's lemma); far says
    x is outside that range (the caller then hands the batch to numpy)."""
    far = not (xw >= -TWO_PI and xw < 2.0 * TWO_PI)
    return (xw + TWO_PI if xw < 0.0 else (xw - TWO_PI if xw >= TWO_PI else xw)), far


@numba.njit(**INLINE_OPTIONS)
def _goal_error(x, y, th, gx, gy, gth, cs, sn, pos_tol, ang_tol):  # pragma: no cover - compiled
    """`se2_relative` (cs, sn = cos, sin of the goal heading), `is_success` and the squares
    `error_norm` sums: (ex, ey, et, lin = ex^2 + ey^2, et^2, success, far)."""
    dx = x - gx
    dy = y - gy
    ex = cs * dx + sn * dy
    ey = -sn * dx + cs * dy
    xw, far = _wrap_near(th - gth + PI)
    et = xw - PI
    x2 = ex * ex
    y2 = ey * ey
    lin = x2 + y2
    ok = math.sqrt(lin) < pos_tol and abs(et) < ang_tol
    return ex, ey, et, x2, y2, lin, et * et, ok, far


@numba.njit(**KERNEL_OPTIONS)
def unicycle_step(q, goal, a, c, state, reward, error, success, oob, terminated, obs, trig, ibuf, counts):  # pragma: no cover - compiled
    """One control period of `UnicycleEnv` for every row; False if a row needs the numpy path.

    Row i, with the operations of (in order) `NonholonomicEnv.clip_action`,
    `integrators.unicycle_flow` (the exact ZOH flow of (7.26)), `Unicycle.wrap`,
    `se2_relative`, `PointStabilization.{is_success, out_of_bounds, reward, error_norm}`,
    `encode_angles` and `NonholonomicEnv._clip_obs`.

    Two loops, because the first holds every libm call (sin/cos of the mean heading and of
    the goal heading, which LLVM pairs into one `sincos`; sin of the half turn only where
    `integrators.sinc` uses it, |w dt / 2| >= SINC_POLY_MAX) and a loop
    with calls cannot be vectorized; the second is call- and branch-free, so LLVM runs it
    4 rows per instruction. Vector IEEE add/mul/div/sqrt round exactly like the scalar ones
    (no fast-math, no FMA contraction), so this changes no bit. To stay branch-free the
    second loop wraps angles with `_wrap_near`; a row outside its range (a user-assigned
    heading far from [-pi, pi)) or not finite (a numerical fault, see
    `NonholonomicEnv.transition`) makes the kernel return False, and the caller recomputes
    the batch with the numpy methods, which handle it. Arrays are indexed
    flat (row-major offsets with constant strides) so that LLVM sees the rows' independence.
    """
    dt, lo0, hi0, lo1, hi1, w0, w1, w2, iw, pen, pos_tol, ang_tol = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11]
    b0, b1, olo0, ohi0, olo1, ohi1 = c[12], c[13], c[14], c[15], c[16], c[17]
    stop_on_success = c[18] != 0.0
    n = q.shape[0]
    qf, gf, af, sf, of = q.reshape(-1), goal.reshape(-1), a.reshape(-1), state.reshape(-1), obs.reshape(-1)
    SH, CM, SM, CH, CG, SG, MID = trig[0], trig[1], trig[2], trig[3], trig[4], trig[5], trig[6]
    KEY, ORDER = ibuf[0], ibuf[1]
    nb = counts.shape[0] - 1
    scale = nb / TWO_PI
    for b in range(nb + 1):
        counts[b] = 0
    g_last = math.nan
    cg = sg = math.nan
    for i in range(n):
        w = af[2 * i + 1]
        w = hi1 if w > hi1 else (lo1 if w < lo1 else w)
        half = 0.5 * w * dt
        if not abs(half) < SINC_POLY_MAX:
            SH[i] = math.sin(half)
        if abs(half) > 1.5:
            CH[i] = math.cos(half)
        mid = qf[3 * i + 2] + half
        MID[i] = mid
        # the mean heading's bucket of width 2 pi / nb (NaN and far angles: an end bucket)
        t = (mid + PI) * scale
        k = int(t) if (t >= 0.0 and t < nb) else (nb - 1 if t >= nb else 0)
        KEY[i] = k
        counts[k + 1] += 1
        # the goal heading is usually the task's fixed one: its cos/sin once (same bits,
        # also for the sign of a zero)
        gth = gf[3 * i + 2]
        if gth != g_last or math.copysign(1.0, gth) != math.copysign(1.0, g_last):
            cg = math.cos(gth)
            sg = math.sin(gth)
            g_last = gth
        CG[i] = cg
        SG[i] = sg
    # libm's sin/cos branch on the argument's range (and octant): in row order those branches
    # are unpredictable and cost as much as the arithmetic, so the calls are made in the order
    # of the mean heading's bucket (a counting sort). The same call per row, other order.
    for b in range(nb):
        counts[b + 1] += counts[b]
    for i in range(n):
        k = KEY[i]
        ORDER[counts[k]] = i
        counts[k] += 1
    for j in range(n):
        i = ORDER[j]
        mid = MID[i]
        CM[i] = math.cos(mid)
        SM[i] = math.sin(mid)
    slow = 0
    for i in range(n):
        v = af[2 * i]
        v = hi0 if v > hi0 else (lo0 if v < lo0 else v)
        w = af[2 * i + 1]
        w = hi1 if w > hi1 else (lo1 if w < lo1 else w)
        th = qf[3 * i + 2]
        half = 0.5 * w * dt
        # integrators.sinc: its Taylor polynomial (sinc_scalar's operations), else sin / x
        x2 = half * half
        poly = (((((x2 * A6 + A5) * x2 + A4) * x2 + A3) * x2 + A2) * x2 + A1) * x2 + 1.0
        small = abs(half) < SINC_POLY_MAX
        s = poly if small else SH[i] / half
        sh = half * poly if small else SH[i]  # sin(half) to an ulp, for the observation only
        chord = v * dt * s
        cm = CM[i]
        sm = SM[i]
        x = qf[3 * i] + chord * cm
        y = qf[3 * i + 1] + chord * sm
        xw, far = _wrap_near(th + w * dt + PI)
        th1 = xw - PI
        sf[3 * i] = x
        sf[3 * i + 1] = y
        sf[3 * i + 2] = th1
        cs = CG[i]
        sn = SG[i]
        ex, ey, et, x2, y2, lin, t2, ok, far_e = _goal_error(x, y, th1, gf[3 * i], gf[3 * i + 1], gf[3 * i + 2], cs, sn, pos_tol, ang_tol)
        far = far or far_e
        # cos/sin of the new heading theta + w dt = mid + half from the flow's own values
        # (angle addition; cos(half) >= 0 for |half| <= pi/2), then rotated by the goal heading
        ch = math.sqrt(1.0 - sh * sh) if abs(half) <= 1.5 else CH[i]
        c1 = cm * ch - sm * sh
        s1 = sm * ch + cm * sh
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


@numba.njit(**KERNEL_OPTIONS)
def unicycle_reset_rows(q, goal, idx, c, error, success, obs):  # pragma: no cover - compiled
    """Rows idx just reset: error[i], success[i], obs[i] of pose q[i] and goal[i] without a
    step (`PointStabilization.{error, error_norm, is_success}`, `observe_error` with the
    libm cos/sin of the heading error, `_clip_obs`). False if a row needs the numpy path."""
    pos_tol, ang_tol, olo0, ohi0, olo1, ohi1 = c[10], c[11], c[14], c[15], c[16], c[17]
    qf, gf, of = q.reshape(-1), goal.reshape(-1), obs.reshape(-1)
    for j in range(idx.shape[0]):
        i = idx[j]
        gth = gf[3 * i + 2]
        ex, ey, et, x2, y2, lin, t2, ok, far = _goal_error(
            qf[3 * i], qf[3 * i + 1], qf[3 * i + 2], gf[3 * i], gf[3 * i + 1], gth, math.cos(gth), math.sin(gth), pos_tol, ang_tol
        )
        err = math.sqrt(lin + t2)
        if far or not math.isfinite(err):
            return False
        error[i] = err
        success[i] = ok
        of[4 * i] = min(max(ex, olo0), ohi0)
        of[4 * i + 1] = min(max(ey, olo1), ohi1)
        of[4 * i + 2] = math.cos(et)
        of[4 * i + 3] = math.sin(et)
    return True
