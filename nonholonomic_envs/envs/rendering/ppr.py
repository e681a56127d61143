"""Drawer of the planar PPR robot (Fig. 7.8): two prismatic joints, the link, the end effector.

Joint 1 slides a carriage along a horizontal rail (q1, along x); joint 2 slides the link base
along a vertical rail carried by it (q2, along y); joint 3 turns the link of length l
(q3). The env's trail is the end-effector path k(q(t)), which closes for the reconfiguration
task (7.48).
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors, rect_points

__all__ = ["draw", "trail_point"]


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return system.end_effector(np.asarray(q, dtype=float))


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    q1, q2, q3 = (float(v) for v in q[:3])
    xmin, xmax, ymin, ymax = canvas.extent
    base = np.array([q1, q2])
    ee = system.end_effector(np.asarray(q, dtype=float))
    y_rail = ymin + 0.75  # above the scale bar
    edge = Colors.goal if ghost else Colors.body_edge
    link = Colors.ghost if ghost else Colors.body
    if not ghost:
        canvas.line((xmin + 0.1, y_rail), (xmax - 0.1, y_rail), Colors.text, 4)
        canvas.polygon(rect_points((q1, y_rail), 0.0, 0.5, 0.22), Colors.wheel)
        canvas.line((q1, y_rail), (q1, ymax - 0.2), (120, 120, 115), 3)
    else:
        canvas.line((q1, y_rail), (q1, ymax - 0.2), Colors.ghost, 1)
    canvas.polygon(rect_points(base, np.pi / 2, 0.36, 0.22), edge, 2 if ghost else 0)
    canvas.line(base, ee, link, 7 if not ghost else 4)
    canvas.circle(base, 0.08, Colors.background)
    canvas.circle(base, 0.08, edge, 2)
    canvas.dot(ee, Colors.goal if ghost else Colors.accent, 5)
