"""Drawer of the N-trailer robot (7.28): the towing car, then each trailer with its hitch.

With zero hooking, trailer i is hinged at the axle midpoint of body i-1 (the hitch, a dot) and
its own axle midpoint lies l_i behind it along theta_i; a tow bar joins the two. Trailers are
drawn red when the configuration is jackknifed (`system.singular`).
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors, rect_points, rotation
from nonholonomic_envs.envs.rendering.car_like import draw_car

__all__ = ["draw", "trail_point"]

_TRAILER = (110, 140, 190)


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return np.asarray(q[:2], dtype=float)


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    q = np.asarray(q, dtype=float)
    pts = system.axle_points(q)
    jack = bool(system.singular(q))
    edge = Colors.goal if ghost else Colors.body_edge
    fill = Colors.goal if ghost else (Colors.accent if jack else _TRAILER)
    wheel = Colors.goal if ghost else Colors.wheel
    for i in range(1, system.n_trailers + 1):
        th = float(q[3 + i])
        li = float(system.lengths[i - 1])
        hitch, axle = pts[i - 1], pts[i]
        fwd = rotation(th) @ np.array([1.0, 0.0])
        lat = rotation(th) @ np.array([0.0, 1.0])
        box = rect_points(axle + fwd * 0.12 * li, th, 0.62 * li, 0.5 * li)
        canvas.polygon(box, fill, 2 if ghost else 0)
        canvas.polygon(box, edge, 2)
        canvas.line(axle + fwd * 0.43 * li, hitch, edge, 3)
        half_w = 0.25 * li
        canvas.line(axle + lat * half_w, axle - lat * half_w, wheel, 3)
        for side in (1.0, -1.0):
            canvas.polygon(rect_points(axle + side * lat * half_w, th, 0.3 * li, 0.1 * li), wheel)
        canvas.dot(axle, edge, 2)
        canvas.dot(hitch, Colors.accent if not ghost else Colors.goal, 4)
    draw_car(canvas, float(q[0]), float(q[1]), float(q[3]), float(q[2]), float(system.params.l), ghost=ghost)
