"""Chebyshev (Lobatto) interpolation, cumulative integration and evaluation on an interval.

The open-loop planners of section 7.8.1 produce inputs that are analytic on each plan segment
(constants, polynomials, sinusoids), so the chained trajectory of (7.45), z_k = z_k(0) +
int z_{k-1} v1 dt, and the physical inputs u(z, v) of a chart are analytic there as well.
A function f on [a, b] sampled at the N Chebyshev-Lobatto points is represented by its
interpolant p of degree N - 1; for analytic f the coefficients of p decay geometrically, and
once the last quarter of them is below the tolerance the interpolant (and the integral of it)
is accurate to about that tolerance (Trefethen, *Approximation Theory and Approximation
Practice*, ch. 8 and 19). `resolved` is that test, `cumulative` integrates the interpolant
exactly (values of int_a^x p at the nodes) and `anti` gives the Chebyshev coefficients of
int_a^x p, to evaluate anywhere (numpy.polynomial.chebyshev.chebval).

Everything is a small dense matrix computed once per N (`lobatto`).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.polynomial import chebyshev as C

__all__ = ["Lobatto", "lobatto", "resolved", "resolved_each", "vander_t"]


class Lobatto:
    """Nodes and matrices for N Chebyshev-Lobatto points on [-1, 1] (increasing order).

    x: (N,) nodes; coef: (N, N) values -> Chebyshev coefficients (a DCT-I);
    cum: (N, N) values -> int_{-1}^{x_i} p dx at the nodes; anti: (N+1, N) values ->
    Chebyshev coefficients of int_{-1}^x p dx (degree N); halves: (2, N, N) values -> p at
    the nodes of [-1, 0] and of [0, 1].
    """

    def __init__(self, N: int) -> None:
        if N < 4:
            raise ValueError(f"N must be >= 4 Chebyshev-Lobatto points, got {N}")
        self.N = N
        j = np.arange(N)
        self.x = -np.cos(np.pi * j / (N - 1))
        # c_k = 2/(N-1) sum''_j f_j T_k(x_j), halved for k = 0 and k = N-1 (DCT-I)
        T = np.cos(np.pi * np.outer(j, j) / (N - 1)) * ((-1.0) ** j)[:, None]  # T_k(x_j) = (-1)^k cos(pi j k/(N-1))
        w = np.full(N, 2.0 / (N - 1))
        w[[0, -1]] *= 0.5
        coef = T * w[None, :]
        coef[[0, -1]] *= 0.5
        self.coef = coef
        integ = np.stack([C.chebint(np.eye(N)[k], lbnd=-1.0) for k in range(N)], axis=-1)  # (N+1, N)
        self.anti = integ @ coef
        self.cum = C.chebvander(self.x, N) @ self.anti
        # values at the nodes of the left / right half of the interval, from values at the nodes
        self.halves = np.stack([C.chebvander(0.5 * (self.x + side), N - 1) @ coef for side in (-1.0, 1.0)])
        for a in (self.x, self.coef, self.anti, self.cum, self.halves):
            a.flags.writeable = False


@functools.lru_cache(maxsize=8)
def lobatto(N: int) -> Lobatto:
    return Lobatto(N)


#: Relative size of the last quarter of the Chebyshev coefficients below which a function
#: counts as resolved (relative to max(1, max |f|) per column).
TAIL_TOL = 1e-13
#: ... or below which it counts as resolved to rounding when the coefficients have stopped
#: decaying (a plateau: the last quarter is not 4x below the third one). Values computed with
#: cancellation (a chart far from its origin, |z| ~ 1e3) carry noise of ~1e-13 relative that
#: no bisection removes; accepting the plateau bounds the error by ~1e-11 relative instead
#: of bisecting to the limit.
PLATEAU_TOL = 1e-11


def resolved(L: Lobatto, F: np.ndarray, tol: float = TAIL_TOL, plateau: float = PLATEAU_TOL) -> bool:
    """Whether every column of F (values at the nodes, (N, ...)) is resolved by the interpolant.

    Non-finite values count as resolved: refining cannot repair them, and the caller checks
    finiteness of its final result."""
    return bool(resolved_each(L, F.reshape(1, L.N, -1), tol, plateau)[0])


def resolved_each(L: Lobatto, F: np.ndarray, tol: float = TAIL_TOL, plateau: float = PLATEAU_TOL) -> np.ndarray:
    """`resolved` for each of P functions at once: F (P, N, k) -> (P,) bool."""
    c = np.abs(L.coef @ F)
    q = L.N // 4
    tail = c[:, -q:].max(axis=1)
    third = c[:, -2 * q:-q].max(axis=1)
    scale = np.maximum(1.0, np.abs(F).max(axis=1))
    ok = (tail <= tol * scale) | ((tail <= plateau * scale) & (4.0 * tail >= third))
    return ok.all(axis=1) | ~np.isfinite(tail).all(axis=1)  # non-finite spreads to every coefficient


def vander_t(x: np.ndarray, K: int) -> np.ndarray:
    """(K+1, len(x)) T_k(x_j) by the three-term recurrence (chebvander transposed: rows are
    contiguous, which is what makes it fast for many points)."""
    V = np.empty((K + 1, x.shape[0]))
    V[0] = 1.0
    if K >= 1:
        V[1] = x
    x2 = 2.0 * x
    for k in range(2, K + 1):
        np.multiply(x2, V[k - 1], out=V[k])
        V[k] -= V[k - 2]
    return V
