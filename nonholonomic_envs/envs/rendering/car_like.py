"""Drawer of the car-like robot (7.27): body, rear axle with its wheels, steered front wheel.

The reference point (x, y) is the rear-axle midpoint (dot); the single front wheel of the
bicycle model sits at the front-axle midpoint, l ahead, turned by phi w.r.t. the body.
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors, rect_points, rotation

__all__ = ["draw", "trail_point", "draw_car"]


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return np.asarray(q[:2], dtype=float)


def draw_car(canvas: Canvas, x: float, y: float, th: float, ph: float, l: float, *, ghost: bool = False, color=None) -> None:
    """A car of wheelbase l with rear-axle midpoint (x, y), heading th and steering angle ph."""
    p = np.array([x, y])
    R = rotation(th)
    fwd = R @ np.array([1.0, 0.0])
    lat = R @ np.array([0.0, 1.0])
    body_color = Colors.goal if ghost else (color or Colors.body)
    edge = Colors.goal if ghost else Colors.body_edge
    wheel = Colors.goal if ghost else Colors.wheel
    half_w = 0.32 * l
    body = rect_points(p + fwd * 0.5 * l, th, 1.5 * l, 2 * half_w)
    canvas.polygon(body, body_color, 2 if ghost else 0)
    canvas.polygon(body, edge, 2)
    wl, ww = 0.32 * l, 0.11 * l
    # rear axle and its two wheels
    canvas.line(p + lat * half_w, p - lat * half_w, wheel, 3)
    for side in (1.0, -1.0):
        canvas.polygon(rect_points(p + side * lat * half_w, th, wl, ww), wheel)
    # steered front wheel at the front-axle midpoint
    pf = p + fwd * l
    canvas.line(p, pf, edge, 1)
    canvas.polygon(rect_points(pf, th + ph, wl * 1.2, ww * 1.2), Colors.accent if not ghost else wheel)
    canvas.dot(p, edge, 3)


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    x, y, th, ph = (float(v) for v in q[:4])
    draw_car(canvas, x, y, th, ph, float(system.params.l), ghost=ghost)
