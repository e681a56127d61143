"""Drawer of the planar space robot (section 7.5.2, Fig. 7.6): the chain about its fixed CoM.

Body 1 (the satellite) is drawn as a wide box, the links as bars, joints as circles, each
body's centre of mass as a dot and the system centre of mass (the fixed origin) as a cross.
Works for every system whose state starts with (theta_1, phi) and that provides
`joint_positions(q)` (the kinematic `SpaceRobot` and the dynamic models, whose state
appends the joint velocities).
"""

from __future__ import annotations

import numpy as np

from nonholonomic_envs.envs.rendering.canvas import Canvas, Colors, rect_points

__all__ = ["draw", "trail_point"]

_SATELLITE = (70, 80, 95)
_LINK = Colors.body
_JOINT = (235, 235, 230)


def _chain(system):
    return getattr(system, "chain", system)


def _config(system, q: np.ndarray) -> np.ndarray:
    """The configuration (theta_1, phi) of a state (..., n) (dynamic states append velocities)."""
    return np.asarray(q, dtype=float)[..., : _chain(system).n_bodies]


def trail_point(system, q: np.ndarray) -> np.ndarray:
    """The far end of the last body (the manipulator tip), (2,); a batch of states (..., n)
    gives (..., 2) (the leaderboard's path lengths)."""
    return _chain(system).joint_positions(_config(system, q))[..., -1, :]


def draw(canvas: Canvas, system, q: np.ndarray, *, ghost: bool = False) -> None:
    chain = _chain(system)
    qc = _config(system, q)
    pts = chain.joint_positions(qc)
    coms = chain.com_positions(qc)
    th = chain.theta(qc)
    lmax = float(np.max(chain.lengths))
    for i in range(chain.n_bodies):
        a, b = pts[i], pts[i + 1]
        centre = 0.5 * (a + b)
        width = (0.32 if i == 0 else 0.12) * lmax
        poly = rect_points(centre, float(th[i]), float(chain.lengths[i]), width)
        if ghost:
            canvas.polygon(poly, Colors.goal, 2)
        else:
            canvas.polygon(poly, _SATELLITE if i == 0 else _LINK)
            canvas.polygon(poly, Colors.body_edge, 2)
    for i in range(1, chain.n_bodies):
        r = 0.07 * lmax
        if ghost:
            canvas.circle(pts[i], r, Colors.goal, 2)
        else:
            canvas.circle(pts[i], r, _JOINT)
            canvas.circle(pts[i], r, Colors.body_edge, 2)
    if not ghost:
        for c in coms:
            canvas.dot(c, Colors.accent, 3)
        # tip marker and the fixed system centre of mass
        canvas.dot(pts[-1], Colors.body_edge, 4)
        s = 0.12 * lmax
        canvas.line((-s, 0.0), (s, 0.0), Colors.accent, 2)
        canvas.line((0.0, -s), (0.0, s), Colors.accent, 2)
