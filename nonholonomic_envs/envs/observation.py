"""The angle codec of the observations: every angle coordinate as (cos, sin).

The envs observe the goal-frame error e (and the goals of the goal-conditioned envs) with
each angle coordinate replaced by its (cos, sin), so the observation is continuous across
the wrap; `decode_angles` reads the coordinates back (angles by atan2). Agents decode their
observations with these functions, so the encoding has one definition.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["encode_angles", "decode_angles", "encoded_dim"]


def encoded_dim(angle_mask: Sequence[bool]) -> int:
    """Entries of the encoding of a vector with this angle mask (an angle counts twice)."""
    return sum(2 if a else 1 for a in angle_mask)


def encode_angles(e: np.ndarray, angle_mask: Sequence[bool]) -> np.ndarray:
    """Replace each angle coordinate of e (..., n) by (cos, sin); keep the others.

    The output order is the coordinate order, an angle contributing two entries.
    """
    e = np.asarray(e, dtype=float)
    out = np.empty(e.shape[:-1] + (encoded_dim(angle_mask),))
    j = 0
    for i, is_angle in enumerate(angle_mask):
        if is_angle:
            np.cos(e[..., i], out=out[..., j])
            np.sin(e[..., i], out=out[..., j + 1])
            j += 2
        else:
            out[..., j] = e[..., i]
            j += 1
    return out


def decode_angles(g: np.ndarray, angle_mask: Sequence[bool], *, trailing: bool = False) -> np.ndarray:
    """Inverse of `encode_angles`: (..., encoded_dim) -> (..., n), angles by atan2 in [-pi, pi].

    With `trailing=True` the last axis may hold more entries after the encoding (an
    observation's clock features, velocities or shape entries); they are ignored.
    """
    g = np.asarray(g, dtype=float)
    dim = encoded_dim(angle_mask)
    if g.ndim == 0 or g.shape[-1] < dim or (g.shape[-1] != dim and not trailing):
        more = " (or more)" if trailing else ""
        raise ValueError(f"encoded configurations (errors, goals) must have {dim} entries in the last axis{more}, got shape {g.shape}")
    cols = []
    j = 0
    for is_angle in angle_mask:
        if is_angle:
            cols.append(np.arctan2(g[..., j + 1], g[..., j]))
            j += 2
        else:
            cols.append(g[..., j])
            j += 1
    return np.stack(cols, axis=-1)
