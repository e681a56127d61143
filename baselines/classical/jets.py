"""Truncated Taylor series ("jets") in one variable, batched, for the N-trailer chart.

A jet of order K is an array (..., K + 1) of Taylor coefficients a_0 + a_1 s + ... + a_K s^K.
Only what `trailer.TrailerChart` needs: products (and single product coefficients, for
order-by-order Taylor-mode integration), reciprocals, real powers and d/ds. All are exact
series operations (no finite differences), so derivatives of any order up to K are exact up
to rounding.
"""

from __future__ import annotations

import numpy as np

__all__ = ["mul", "recip", "div", "power", "sqrt", "deriv", "coef"]


_FOLD: dict[int, np.ndarray] = {}


def _fold(K1: int) -> np.ndarray:
    """(K1 * K1, K1) 0/1 matrix summing the outer product a_i b_j into coefficient i + j."""
    m = _FOLD.get(K1)
    if m is None:
        i = np.arange(K1)
        m = (np.add.outer(i, i).reshape(-1)[:, None] == i[None, :]).astype(float)
        _FOLD[K1] = m
    return m


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cauchy product, truncated to the common order."""
    K = min(a.shape[-1], b.shape[-1])
    outer = a[..., :K, None] * b[..., None, :K]
    return outer.reshape(outer.shape[:-2] + (K * K,)) @ _fold(K)


def recip(a: np.ndarray) -> np.ndarray:
    """1 / a (a_0 != 0), by Newton's iteration c <- c (2 - a c), exact order 2^j after j steps."""
    c = np.zeros(a.shape)
    c[..., 0] = 1.0 / a[..., 0]
    good = 1
    while good < a.shape[-1]:
        r = -mul(a, c)
        r[..., 0] += 2.0
        c = mul(c, r)
        good *= 2
    return c


def div(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return mul(a, recip(b))


def power(a: np.ndarray, p: float) -> np.ndarray:
    """a^p (a_0 > 0): a_0^p (1 + d)^p, d = a / a_0 - 1 nilpotent (binomial series)."""
    return _power_series(a, lambda k: _binom(p, k), a[..., 0] ** p)


def sqrt(a: np.ndarray) -> np.ndarray:
    return power(a, 0.5)


def _binom(p: float, k: int) -> float:
    """The binomial coefficient (p choose k)."""
    out = 1.0
    for j in range(k):
        out *= (p - j) / (j + 1)
    return out


def _power_series(a: np.ndarray, coef, scale: np.ndarray) -> np.ndarray:
    """scale * sum_k coef(k) d^k with d = a / a_0 - 1 (d has no constant term: finite sum)."""
    d = a / a[..., :1]
    d[..., 0] = 0.0
    out = np.zeros(a.shape)
    out[..., 0] = 1.0
    p = out.copy()
    for k in range(1, a.shape[-1]):
        p = mul(p, d)
        out = out + coef(k) * p
    return out * scale[..., None]


def coef(a: np.ndarray, b: np.ndarray, k: int) -> np.ndarray:
    """Coefficient k of the product a b (needs a_0..a_k, b_0..b_k): for order-by-order recurrences."""
    return np.einsum("...i,...i->...", a[..., : k + 1], b[..., k::-1])


def deriv(a: np.ndarray) -> np.ndarray:
    """d/ds: order drops by one."""
    K = a.shape[-1] - 1
    return a[..., 1:] * np.arange(1, K + 1)
