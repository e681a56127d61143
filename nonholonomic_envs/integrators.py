"""Integrators for zero-order-hold inputs.

* `rk4_step`: classical fourth-order Runge-Kutta with substeps, batched over leading axes.
* `unicycle_flow`: the exact solution of the unicycle (7.26) under constant (v, w),
  written with a sinc so that it is numerically exact as w -> 0.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

__all__ = ["rk4_step", "unicycle_flow", "sinc", "sinc_poly", "SINC_POLY_MAX", "SINC_COEFFS"]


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


#: |x| below which `sinc` is its Taylor polynomial (and above which it is sin(x) / x)
SINC_POLY_MAX = 0.25
#: Taylor coefficients (-1)^k / (2k + 1)! of x^2k in sin(x)/x, k = 1..6: the next term is
#: below 1e-17 relative for |x| < SINC_POLY_MAX
SINC_COEFFS = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(1, 7))


def sinc(x: np.ndarray) -> np.ndarray:
    """sin(x)/x with the removable singularity at 0 filled (unnormalized sinc).

    For |x| < SINC_POLY_MAX (every step of the default envs: |w dt / 2| <= 0.1) it is the
    Taylor polynomial in x^2 to x^12 by Horner's rule (`sinc_poly`), else sin(x) / x. The
    polynomial is the more accurate of the two: against 200-bit mpmath over |x| < 0.25 both
    err by at most 1 ulp, the polynomial by 0.003 ulp on average and sin(x) / x by 0.34
    (tests/systems/test_unicycle.py). It also needs no libm call, so a compiled kernel vectorizes it
    (`kernels.runtime.sinc`), and it is 1 at x = 0 without a special case. np.sinc(x / pi)
    would round-trip through pi.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 0:
        return sinc(x[None])[0]
    small = np.abs(x) < SINC_POLY_MAX
    if small.all():
        return sinc_poly(x)
    out = np.empty(x.shape)
    big = ~small  # also NaN (sin(nan)/nan is nan); |x| >= SINC_POLY_MAX > 0 there
    out[big] = np.sin(x[big]) / x[big]
    out[small] = sinc_poly(x[small])
    return out


def sinc_poly(x: np.ndarray) -> np.ndarray:
    """The Taylor polynomial of `sinc` (for |x| < SINC_POLY_MAX), batched, by Horner's rule
    (the operations of the compiled `kernels.runtime.sinc`, in the same order)."""
    x2 = x * x
    a1, a2, a3, a4, a5, a6 = SINC_COEFFS
    t = x2 * a6
    for a in (a5, a4, a3, a2, a1):
        t += a
        t *= x2
    t += 1.0
    return t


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
