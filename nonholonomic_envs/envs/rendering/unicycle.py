"""Drawer of the unicycle (7.26): a wheel seen from above with a heading arrow."""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors, rect_points, rotation

__all__ = ["draw", "trail_point"]


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return np.asarray(q[:2], dtype=float)


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    """Body disc, wheel (oriented rectangle) and heading arrow at pose q = (x, y, theta)."""
    x, y, th = (float(v) for v in q[:3])
    body = Colors.ghost if ghost else Colors.body
    edge = Colors.goal if ghost else Colors.body_edge
    r = 0.22
    canvas.circle((x, y), r, body, 0 if not ghost else 2)
    canvas.circle((x, y), r, edge, 2)
    canvas.polygon(rect_points((x, y), th, 0.30, 0.08), Colors.goal if ghost else Colors.wheel)
    tip = np.array([x, y]) + rotation(th) @ np.array([0.42, 0.0])
    canvas.line((x, y), tip, edge, 3)
    left = tip + rotation(th) @ np.array([-0.10, 0.06])
    right = tip + rotation(th) @ np.array([-0.10, -0.06])
    canvas.polygon(np.array([tip, left, right]), edge)
