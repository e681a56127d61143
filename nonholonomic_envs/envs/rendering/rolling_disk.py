"""Drawer of the rolling disk (7.4)-(7.5): the disk seen from above, plus a side-view inset.

From above, the vertical disk is a thin bar of length 2 rho along its heading theta. The
rotation marker is a point on the rim at angle phi from the upward vertical (phi grows as the
disk rolls forward): seen from above it sits rho sin(phi) ahead of the contact point, drawn
filled on the upper half of the disk (cos(phi) >= 0) and hollow on the lower half. The inset
(top right) shows the disk from its side with the marked radius at angle phi, so the rolling
angle is readable at a glance; the goal's radius is drawn in the goal colour.
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors, rect_points, rotation

__all__ = ["draw", "trail_point"]


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return np.asarray(q[:2], dtype=float)


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    x, y, th, ph = (float(v) for v in q[:4])
    rho = float(system.params.rho)
    p = np.array([x, y])
    body = Colors.goal if ghost else Colors.body
    edge = Colors.goal if ghost else Colors.body_edge
    heading = rotation(th) @ np.array([1.0, 0.0])
    canvas.polygon(rect_points(p, th, 2.0 * rho, 0.35 * rho), body, 2 if ghost else 0)
    canvas.polygon(rect_points(p, th, 2.0 * rho, 0.35 * rho), edge, 2)
    tip = p + heading * (rho + 0.25)
    canvas.line(p + heading * rho, tip, edge, 2)
    left = tip + rotation(th) @ np.array([-0.09, 0.05])
    right = tip + rotation(th) @ np.array([-0.09, -0.05])
    canvas.polygon(np.array([tip, left, right]), edge)
    marker = p + heading * rho * np.sin(ph)
    marker_color = Colors.ghost if ghost else Colors.accent
    canvas.dot(marker, marker_color, 5)
    if np.cos(ph) < 0:  # lower half of the disk: hollow marker
        canvas.dot(marker, Colors.background, 2)
    canvas.dot(p, edge, 3)
    # side view: +x of the inset is the disk's forward direction
    c, r = canvas.inset()
    spoke = c + r * np.array([np.sin(ph), np.cos(ph)])
    if ghost:
        canvas.line(c, spoke, Colors.goal, 3)
        return
    canvas.circle(c, r, Colors.body_edge, 2)  # outline only: keeps the goal's radius visible
    canvas.line(c, spoke, Colors.accent, 3)
    canvas.dot(spoke, Colors.accent, 4)
    canvas.text("side view: phi", canvas.px((c[0] - r, c[1] - 1.35 * r)), size=14)
