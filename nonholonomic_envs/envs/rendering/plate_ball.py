"""Drawer of the plate-ball system: the ball seen from above, plus an enlarged top-view inset.

From above, the ball is a disc of radius r centred over the contact point (x, y). Its
orientation R is shown by body-fixed points: the tip of the body axis R e_k on the surface
projects to (x, y) + r (R e_k)_xy, drawn filled on the upper hemisphere ((R e_k)_z >= 0) and
hollow on the lower one, since only the upper half is visible from above. The main view marks
the body x and z axes; the inset (top right) shows the ball enlarged with all three body axes
as spokes (x red, y blue, z dark) and the goal's axes in the goal colour, so that the
orientation error is readable at a glance.
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors

__all__ = ["draw", "trail_point"]

#: The colour of the body x, y and z axes.
AXIS_COLORS = (Colors.accent, Colors.body, Colors.body_edge)
#: A light fill of the ball, so that the axis markers on it stand out.
BALL_FILL = (205, 220, 240)


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return np.asarray(q[:2], dtype=float)


def _marker(canvas: Canvas, p: np.ndarray, d: np.ndarray, radius: float, color, size: int) -> None:
    tip = p + radius * d[:2]
    canvas.dot(tip, color, size)
    if d[2] < 0:  # lower hemisphere, hidden from above: hollow
        canvas.dot(tip, Colors.background, max(1, size - 2))


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    q = np.asarray(q, dtype=float)
    R = system.rotation(q[:5])
    r = float(system.params.r)
    p = q[:2]
    edge = Colors.goal if ghost else Colors.body_edge
    if ghost:
        canvas.circle(p, r, Colors.goal, 2)
    else:
        canvas.circle(p, r, BALL_FILL)
        canvas.circle(p, r, edge, 2)
    canvas.dot(p, edge, 2)
    for k in (0, 2):
        _marker(canvas, p, R[:, k], r, Colors.goal if ghost else AXIS_COLORS[k], 4)
    # inset: the ball enlarged, seen from above, its three body axes as spokes
    c, rad = canvas.inset()
    if ghost:
        for k in range(3):
            canvas.line(c, c + rad * R[:2, k], Colors.goal, 3)
            _marker(canvas, c, R[:, k], rad, Colors.goal, 5)
        return
    canvas.circle(c, rad, Colors.body_edge, 2)  # outline only: keeps the goal's axes visible
    for k in range(3):
        canvas.line(c, c + rad * R[:2, k], AXIS_COLORS[k], 2)
        _marker(canvas, c, R[:, k], rad, AXIS_COLORS[k], 5)
    canvas.text("top view: body axes", canvas.px((c[0] - 1.1 * rad, c[1] - 1.35 * rad)), size=14)
