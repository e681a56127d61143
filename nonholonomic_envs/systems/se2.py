"""SE(2) helpers shared by the wheeled systems whose first three coordinates are a pose.

The wheeled models of section 7.5.1 are invariant under planar rigid motions of (x, y, theta),
so the error with respect to a goal pose is the pose expressed in the goal frame; the remaining
coordinates (steering angle, trailer angles relative to the world) are handled by the caller.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.batch import cos_sin
from nonholonomic_envs.systems.base import wrap_angle

__all__ = ["se2_relative", "se2_relative_expr", "se2_compose"]


def se2_relative(q: np.ndarray, goal: np.ndarray, heading_index: int = 2, wrapped: tuple[int, ...] = ()) -> np.ndarray:
    """Express q in the frame of `goal`.

    Coordinates 0, 1 are (x, y); `heading_index` is the body heading; every other
    coordinate is differenced, and those listed in `wrapped` (further angles such as trailer
    headings or a steering angle) are wrapped to [-pi, pi). Shapes (..., n).
    """
    q = np.asarray(q, dtype=float)
    goal = np.asarray(goal, dtype=float)
    e = q - goal  # a new array of the broadcast shape
    c, s = cos_sin(goal[..., heading_index])
    dx, dy = e[..., 0], e[..., 1]
    ex = c * dx + s * dy
    ey = -s * dx + c * dy
    e[..., 0] = ex
    e[..., 1] = ey
    e[..., heading_index] = wrap_angle(q[..., heading_index] - goal[..., heading_index])
    for i in wrapped:
        e[..., i] = wrap_angle(q[..., i] - goal[..., i])
    return e


def se2_relative_expr(q: Sequence[Any], goal: Sequence[Any], heading_index: int = 2, wrapped: tuple[int, ...] = ()) -> list[Any]:
    """`se2_relative` as sympy expressions (for the compiled step, `kernels`)."""
    from nonholonomic_envs.kernels.codegen import Wrap

    h = heading_index
    c, s = sp.cos(goal[h]), sp.sin(goal[h])
    dx, dy = q[0] - goal[0], q[1] - goal[1]
    e = [a - b for a, b in zip(q, goal)]
    e[0] = c * dx + s * dy
    e[1] = -s * dx + c * dy
    e[h] = Wrap(q[h] - goal[h])
    for i in wrapped:
        e[i] = Wrap(q[i] - goal[i])
    return e


def se2_compose(goal: np.ndarray, e: np.ndarray, heading_index: int = 2, wrapped: tuple[int, ...] = ()) -> np.ndarray:
    """Inverse of `se2_relative`: the world configuration whose goal-frame error is e."""
    goal = np.asarray(goal, dtype=float)
    e = np.asarray(e, dtype=float)
    c = np.cos(goal[..., heading_index])
    s = np.sin(goal[..., heading_index])
    q = np.array(np.broadcast_to(goal + e, np.broadcast_shapes(goal.shape, e.shape)), copy=True)
    q[..., 0] = goal[..., 0] + c * e[..., 0] - s * e[..., 1]
    q[..., 1] = goal[..., 1] + s * e[..., 0] + c * e[..., 1]
    q[..., heading_index] = wrap_angle(goal[..., heading_index] + e[..., heading_index])
    for i in wrapped:
        q[..., i] = wrap_angle(goal[..., i] + e[..., i])
    return q
