"""Drawer of the chained form (7.45): the base variables as a point, the chain as bars.

Left: the point (z1, z2) in the plane of the base variables (world units; the env's trail is
its path). Right: one bar per chained coordinate z3..zn, from the zero line, clipped to the
panel (a clipped bar gets an arrow head); the goal's values are green ticks.
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors

__all__ = ["draw", "trail_point"]

PANEL_WIDTH = 2.0  # world units reserved on the right for the bars


def trail_point(system, q: np.ndarray) -> np.ndarray:
    return np.asarray(q[:2], dtype=float)


def _panel(canvas: Canvas):
    xmin, xmax, ymin, ymax = canvas.extent
    x0 = xmax - PANEL_WIDTH
    return x0, xmax, ymin, ymax


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    q = np.asarray(q, dtype=float)
    n = system.n
    x0, x1, ymin, ymax = _panel(canvas)
    h = 0.45 * (ymax - ymin) - 0.3
    slot = (x1 - x0 - 0.2) / max(n - 2, 1)
    if not ghost:
        canvas.line((x0, ymin), (x0, ymax), Colors.axis, 2)
        canvas.line((x0 + 0.1, 0.0), (x1 - 0.1, 0.0), Colors.text, 1)
    for k in range(3, n + 1):
        cx = x0 + 0.1 + (k - 2.5) * slot
        v = float(q[k - 1])
        top = float(np.clip(v, -h, h))
        if ghost:
            canvas.line((cx - 0.4 * slot, top), (cx + 0.4 * slot, top), Colors.goal, 3)
            continue
        bar = np.array([[cx - 0.3 * slot, 0.0], [cx + 0.3 * slot, 0.0], [cx + 0.3 * slot, top], [cx - 0.3 * slot, top]])
        if abs(top) > 1e-3:
            canvas.polygon(bar, Colors.body)
        if abs(v) > h:  # clipped: arrow head
            s = np.sign(v)
            canvas.polygon(np.array([[cx - 0.35 * slot, top], [cx + 0.35 * slot, top], [cx, top + s * 0.25]]), Colors.accent)
        lx, ly = canvas.px((cx - 0.25 * slot, -h - 0.15))
        canvas.text(f"z{k}", (lx, ly), size=14)
    p = q[:2]
    if ghost:
        canvas.circle(p, 0.12, Colors.goal, 2)
        canvas.line(p - np.array([0.18, 0]), p + np.array([0.18, 0]), Colors.goal, 1)
        canvas.line(p - np.array([0, 0.18]), p + np.array([0, 0.18]), Colors.goal, 1)
    else:
        canvas.circle(p, 0.1, Colors.body)
        canvas.circle(p, 0.1, Colors.body_edge, 2)
        lx, ly = canvas.px((x0 - 1.1, ymin + 0.25))
        canvas.text("(z1, z2)", (lx, ly), size=14)
