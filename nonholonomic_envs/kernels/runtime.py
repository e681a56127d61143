"""Scalar helpers the generated kernels call (compiled by numba, inlined into the kernels)."""

from __future__ import annotations

import math

import numba

from nonholonomic_envs.integrators import SINC_COEFFS, SINC_POLY_MAX

__all__ = ["KERNEL", "INLINE", "wrap", "sinc", "PI", "TWO_PI"]

#: numba options of every kernel: on-disk cache, no GIL, numpy's error model (x / 0 is inf or
#: nan as in numpy, not a ZeroDivisionError check). No fast-math: the IEEE operations as written.
KERNEL = dict(cache=True, nogil=True, error_model="numpy")
INLINE = dict(KERNEL, inline="always")

PI = math.pi
TWO_PI = 2.0 * math.pi
A1, A2, A3, A4, A5, A6 = SINC_COEFFS


@numba.njit(**INLINE)
def wrap(a: float) -> float:  # pragma: no cover - compiled
    """`systems.base.wrap_angle`: (a + pi) mod 2 pi - pi, with Python's/numpy's floor-mod
    semantics (the result of % takes the sign of the divisor), computed only out of range."""
    x = a + PI
    if x < 0.0 or x >= TWO_PI:
        x = x % TWO_PI
    return x - PI


@numba.njit(**INLINE)
def sinc(x: float) -> float:  # pragma: no cover - compiled
    """`integrators.sinc`: the Taylor polynomial below SINC_POLY_MAX, else sin(x) / x."""
    if abs(x) < SINC_POLY_MAX:
        x2 = x * x
        t = x2 * A6
        t += A5
        t *= x2
        t += A4
        t *= x2
        t += A3
        t *= x2
        t += A2
        t *= x2
        t += A1
        t *= x2
        t += 1.0
        return t
    return math.sin(x) / x
