"""Compiled (numba) twin of `car_like.flow_with_steering_stop` for the car-like robot (7.27).

`CarLike.flow` integrates the ZOH step with RK4 substeps, in two pieces when the steering
angle phi reaches the stop |phi| = phi_max during the step (phi is affine in t: the hitting
time is exact). The numpy version evaluates ~15 array operations per right-hand side, and a
step needs 16 or 32 of them: for the batches the leaderboard and the vector env step (tens
to thousands of rows) that overhead, not the arithmetic, is the cost. This kernel does the
same arithmetic row by row in one compiled loop: the same operations in the same order (no
fast-math; libm's sin/cos/tan as numpy's float64 loops), so its results equal the numpy
flow's (tests/systems/test_car_like_kernels.py compares them bitwise, and test_systems.py compares
`CarLike.flow` with solve_ivp). numba is a dependency; without it `CarLike.flow` uses numpy.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from nonholonomic_envs.jit import compiled

__all__ = ["car_flow"]


def _rhs_py(th, ph, u1, u2, l, rear):
    """(xdot, ydot, thetadot, phidot) = G(q) u of (7.27) (rear drive) or the front-drive model,
    the operations of `CarLike.free_qdot`."""
    if rear:
        return u1 * math.cos(th), u1 * math.sin(th), u1 * math.tan(ph) / l, u2
    cph = math.cos(ph)
    return u1 * math.cos(th) * cph, u1 * math.sin(th) * cph, u1 * math.sin(ph) / l, u2


_rhs = _rhs_py  # replaced by its compiled version before `_kernel` is compiled


def _kernel(q, u, dt, l, phi_max, substeps, rear, out):  # pragma: no cover - compiled
    """out[i] = flow_with_steering_stop(free_qdot, q[i], u[i], dt, 3, phi_max, substeps).

    The numpy version's operations per row: t_hit and t1 = clip(t_hit, 0, dt); RK4 over t1
    (`rk4_variable`: h = t1 / substeps; x + 0.5 h k1, ...; x + (h / 6)(k1 + 2 k2 + 2 k3 + k4));
    where the stop is hit (t1 < dt), phi = sign(u2) phi_max and RK4 over dt - t1 with u2 = 0.
    (The numpy version also runs the second piece, of length 0, on the other rows: adding
    0 * k leaves them unchanged.)"""
    n = q.shape[0]
    for i in range(n):
        u1 = u[i, 0]
        u2 = u[i, 1]
        x0 = q[i, 0]
        x1 = q[i, 1]
        x2 = q[i, 2]
        x3 = q[i, 3]
        if u2 > 0:
            t_hit = (phi_max - x3) / u2
        elif u2 < 0:
            t_hit = (-phi_max - x3) / u2
        else:
            t_hit = math.inf
        t1 = min(max(t_hit, 0.0), dt)
        hit = t1 < dt
        for piece in range(2 if hit else 1):
            if piece == 0:
                h = t1 / substeps
                w = u2
            else:
                x3 = (1.0 if u2 > 0 else -1.0) * phi_max  # exactly on the stop
                h = (dt - t1) / substeps
                w = 0.0
            a = 0.5 * h
            c = h / 6.0
            for _ in range(substeps):
                a0, a1, a2, a3 = _rhs(x2, x3, u1, w, l, rear)
                b0, b1, b2, b3 = _rhs(x2 + a * a2, x3 + a * a3, u1, w, l, rear)
                c0, c1, c2, c3 = _rhs(x2 + a * b2, x3 + a * b3, u1, w, l, rear)
                d0, d1, d2, d3 = _rhs(x2 + h * c2, x3 + h * c3, u1, w, l, rear)
                x0 = x0 + c * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
                x1 = x1 + c * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
                x2 = x2 + c * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
                x3 = x3 + c * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        out[i, 0] = x0
        out[i, 1] = x1
        out[i, 2] = x2
        out[i, 3] = x3


def _compiled() -> Callable[..., None]:
    global _rhs
    if _rhs is _rhs_py:  # the kernel is compiled against the compiled (inlined) right-hand side
        import numba

        _rhs = numba.njit(cache=True, inline="always")(_rhs_py)
    return compiled(_kernel)


def car_flow(q: np.ndarray, u: np.ndarray, dt: float, l: float, phi_max: float, substeps: int, rear: bool) -> np.ndarray:
    """`flow_with_steering_stop(free_qdot, q, u, dt, 3, phi_max, substeps)`, compiled; q (..., 4),
    u (..., 2) broadcast against each other."""
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    batch = np.broadcast_shapes(q.shape[:-1], u.shape[:-1])
    qb = np.ascontiguousarray(np.broadcast_to(q, batch + (4,)).reshape(-1, 4))
    ub = np.ascontiguousarray(np.broadcast_to(u, batch + (2,)).reshape(-1, 2))
    out = np.empty(qb.shape)
    _compiled()(qb, ub, float(dt), float(l), float(phi_max), int(substeps), bool(rear), out)
    return out.reshape(batch + (4,))
