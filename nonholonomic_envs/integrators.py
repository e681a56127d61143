"""Integrators for zero-order-hold inputs.

* `rk4_step`: classical fourth-order Runge-Kutta with substeps, batched over leading axes.
* `unicycle_flow`: the exact solution of the unicycle (7.26) under constant (v, w),
  written with a sinc so that it is numerically exact as w -> 0.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

__all__ = ["rk4_step", "unicycle_flow", "unicycle_flow_scalar", "sinc", "sinc_scalar"]


def rk4_step(rhs: Callable[[np.ndarray], np.ndarray], x: np.ndarray, dt: float, substeps: int = 1) -> np.ndarray:
    """Integrate xdot = rhs(x) over dt with `substeps` RK4 steps. x: (..., n)."""
    h = dt / substeps
    for _ in range(substeps):
        k1 = rhs(x)
        k2 = rhs(x + 0.5 * h * k1)
        k3 = rhs(x + 0.5 * h * k2)
        k4 = rhs(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def sinc(x: np.ndarray) -> np.ndarray:
    """sin(x)/x with the removable singularity at 0 filled (unnormalized sinc).

    Computed as sin(x) / x directly (np.sinc(x / pi) would round-trip through pi and costs
    a `where` and several temporaries); 1 at x == 0, where sin(x)/x -> 1 is exact in floats
    for |x| < 1e-8 anyway.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        return np.float64(sinc_scalar(float(x)))
    zero = x == 0.0
    if not zero.any():
        return np.sin(x) / x
    out = np.sin(x) / np.where(zero, 1.0, x)
    out[zero] = 1.0
    return out


def sinc_scalar(x: float) -> float:
    """Scalar twin of `sinc`."""
    return math.sin(x) / x if x != 0.0 else 1.0


def unicycle_flow_scalar(q: list[float], v: float, w: float, dt: float) -> list[float]:
    """Scalar twin of `unicycle_flow` (same operations, same order)."""
    half = 0.5 * w * dt
    chord = v * dt * sinc_scalar(half)
    mid = q[2] + half
    return [q[0] + chord * math.cos(mid), q[1] + chord * math.sin(mid), q[2] + w * dt]


def unicycle_flow(q: np.ndarray, v: np.ndarray, w: np.ndarray, dt: float) -> np.ndarray:
    """Exact flow of xdot = v cos(theta), ydot = v sin(theta), thetadot = w over dt.

    With constant inputs the heading is theta + w t and the position moves along a circular
    arc (a straight segment when w = 0). The chord has length v dt sinc(w dt / 2) and points
    along the mean heading theta + w dt / 2, which avoids the v/w cancellation near w = 0.
    q: (..., 3) rows (x, y, theta); v, w broadcastable to q[..., 0]. Angles are not wrapped.
    """
    q = np.asarray(q, dtype=float)
    half = 0.5 * w * dt
    chord = v * dt * sinc(half)
    mid = q[..., 2] + half
    out = np.empty(np.broadcast_shapes(q.shape, np.shape(chord) + (3,)))
    if out.ndim == 1:
        out[0] = q[0] + chord * np.cos(mid)
        out[1] = q[1] + chord * np.sin(mid)
        out[2] = q[2] + w * dt
        return out
    # the same operations written into the output columns (no temporaries)
    tmp = np.cos(mid)
    tmp *= chord
    np.add(q[..., 0], tmp, out=out[..., 0])
    np.sin(mid, out=tmp)
    tmp *= chord
    np.add(q[..., 1], tmp, out=out[..., 1])
    np.multiply(w, dt, out=tmp)
    np.add(q[..., 2], tmp, out=out[..., 2])
    return out
