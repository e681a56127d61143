"""The view of an env without a drawer of its own: the configuration as numbers and a point.

The first two coordinates of q are drawn as a point in the window (with a heading tick when
the third coordinate is an angle), the goal as a ghost, the trail through it; every
coordinate is also printed, with its name and the goal's value. Any system of the suite can
be rendered this way; a drawer module (`draw`, `trail_point`) gives a better picture.
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors, rotation

__all__ = ["draw", "trail_point"]


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return np.asarray(q[:2], dtype=float)


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    q = np.asarray(q, dtype=float)
    p = q[:2] if q.shape[0] >= 2 else np.array([q[0], 0.0])
    color = Colors.goal if ghost else Colors.body_edge
    canvas.circle(p, 0.12, Colors.ghost if ghost else Colors.body, 0)
    canvas.circle(p, 0.12, color, 2)
    if q.shape[0] >= 3 and system.angle_mask[2]:
        canvas.line(p, p + rotation(float(q[2])) @ np.array([0.35, 0.0]), color, 3)
    # the numbers: one line per coordinate, the current state in the body colour, the goal beside it
    x0 = 8 if not ghost else 150
    for i, name in enumerate(system.state_names):
        canvas.text(f"{name} = {q[i]: .3f}" if not ghost else f"(goal {q[i]: .3f})", (x0, 28 + 18 * i), color, 15)
