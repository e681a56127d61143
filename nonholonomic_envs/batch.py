"""Batched reductions over a short last axis, in numpy's summation order but much faster.

`np.sum(x, axis=-1)` on an (N, n) array with small n runs numpy's reduction machinery once
per row (~40 ns per row here); adding the n columns as whole-array operations costs a few
vector adds. numpy sums fewer than 8 terms left to right, which is exactly what the column
loop does, so results are bitwise unchanged (tests/envs/test_vector.py); n >= 8 uses np.sum.
"""

from __future__ import annotations

import numpy as np

__all__ = ["sum_last", "sum_sq_last", "any_last", "cos_sin"]


def sum_last(x: np.ndarray) -> np.ndarray:
    """np.sum(x, axis=-1), same rounding."""
    x = np.asarray(x)
    n = x.shape[-1]
    if n == 0 or n >= 8 or x.ndim < 2:
        return np.sum(x, axis=-1)
    r = x[..., 0].copy()
    for i in range(1, n):
        r += x[..., i]
    return r


def sum_sq_last(x: np.ndarray) -> np.ndarray:
    """np.sum(np.square(x), axis=-1), same rounding."""
    return sum_last(np.square(x))


def any_last(x: np.ndarray) -> np.ndarray:
    """np.any(x, axis=-1) for a boolean array."""
    x = np.asarray(x, dtype=bool)
    n = x.shape[-1]
    if n == 0 or n >= 8 or x.ndim < 2:
        return np.any(x, axis=-1)
    r = x[..., 0].copy()
    for i in range(1, n):
        r |= x[..., i]
    return r


def cos_sin(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cos x, sin x); computed once and broadcast when every entry of x is the same value.

    A batch of sub-envs with the task's fixed goal has one goal heading in every row, and
    the two transcendental calls per row are the dearest operations of the goal-frame
    error. The values are those of np.cos/np.sin of the entries (bitwise).
    """
    x = np.asarray(x)
    if x.ndim >= 1 and x.size > 16:
        x0 = x.flat[0]
        if (x == x0).all():
            return np.full(x.shape, np.cos(x0)), np.full(x.shape, np.sin(x0))
    return np.cos(x), np.sin(x)
