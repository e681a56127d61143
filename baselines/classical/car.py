"""Rear-wheel-drive car (CarLike-v0, drive="rear") through the chained chart of section 7.8.1.

The chapter's example (section 7.8.1) rescales the driving input of (7.27) so that it enters
xdot directly, u~1 = u1 cos(theta) (xdot = cos(theta) u1 = u~1), and then takes

    z1 = x,  z2 = sec^3(theta) tan(phi) / l,  z3 = tan(theta),  z4 = y,
    u~1 = v1,
    u2  = -3 sin(theta) sin^2(phi) / (l cos^2(theta)) v1 + l cos^3(theta) cos^2(phi) v2,

which gives the 4-dim chained form (7.45): z1dot = v1, z2dot = v2, z3dot = z2 v1,
z4dot = z3 v1 (`tests/classical/test_classical_car.py::test_chart_is_the_chained_form` redoes this in
sympy from the env's own G(q)). In the car's physical input the driving velocity is
therefore u1 = v1 / cos(theta).

The car's kinematics are SE(2)-invariant, so the chart is applied to the goal-frame pose error
(x_e, y_e, theta_e) of the observation together with the *absolute* steering angle phi (the
last observation pair; it is what enters G(q)). The chart origin z = 0 is the goal pose with the
wheels straight (phi = 0): the agents park at (x_f, y_f, theta_f) with phi = 0, which is the
env's default goal; a goal with phi_f != 0 is not reached in phi (phi_e -> -phi_f).

Validity (the chart is local): |theta_e| < pi/2 (theta is measured from the goal heading:
tan(theta_e) and sec(theta_e) blow up at +-pi/2) and |phi| < pi/2; the env adds the steering
stop |phi| <= phi_max (default pi/4), i.e. |z2| <= sec^3(theta_e) tan(phi_max) / l, which the
chained-form laws do not know about: where a law asks for more steering the stop holds phi and
the closed loop leaves the chained model. The agents are tested (and meant) for starts with
|theta_e| <= 0.5 rad and small |phi|; from |theta_e| near pi/2 the inputs grow like sec^3.
Outside the chart (|theta_e| >= pi/2, half of the env's default start distribution) tan and
sec fold theta_e back and the agents do not park (measured: the open-loop plans succeed from
1 of 6 default seeded starts within 30 s, samson from none); actions stay finite.
The open-loop plans need z1 = x_e to change: when |x_e| is small they go through the
intermediate point of section 7.8.1 (`chained._linear_plan`); sinusoidal steering moves z1 in
its first phase anyway.
"""

from __future__ import annotations

import numpy as np

from baselines.agents import EnvConstants
from baselines.classical.base import decode_error, wrap
from baselines.classical.chained_feedback import ChainedSamsonAgent
from baselines.classical.openloop import OpenLoopAgent
from baselines.classical.trailer import TrailerChart
from nonholonomic_envs.envs.observation import decode_angles, encoded_dim

__all__ = ["CarChart", "car_decode", "CarSamsonAgent", "CarOpenLoopAgent", "is_kinematic_rear_car"]


def is_kinematic_rear_car(c: EnvConstants) -> bool:
    """CarLike-v0 with rear-wheel drive (7.27), first order."""
    return c.system == "car_like" and c.order == 1 and c.extra.get("drive", "rear") == "rear"


def car_decode(obs: np.ndarray, angle_mask) -> np.ndarray:
    """(x_e, y_e, theta_e, phi_e, phi) (B, 5) from a CarLike-v0 observation (phi: entries 6, 7)."""
    obs = np.asarray(obs, dtype=float)
    e = decode_error(obs, angle_mask)
    k = encoded_dim(angle_mask)
    return np.concatenate([e, decode_angles(obs[:, k : k + 2], (True,))], axis=-1)


class CarChart(TrailerChart):
    """Chained chart of the rear-drive car (section 7.8.1) on the goal-frame error.

    The N = 0 case of the N-trailer's flat-output chart (`trailer.TrailerChart`: z1 = x,
    z2 = tan(phi) / (l cos^3 theta), z3 = tan(theta), z4 = y), with the car's coordinate
    order. `to_z` takes (x_e, y_e, theta_e, phi_e, phi) (B, 5) (or (B, 4), then phi = phi_e,
    i.e. a goal with phi_f = 0); `inputs(z, v)` returns the car's (u1, u2) from z alone
    (valid for |theta| < pi/2, |phi| < pi/2).
    """

    def __init__(self, l: float) -> None:
        super().__init__(l, ())

    def to_z(self, e):
        """z = (x, sec^3(theta) tan(phi) / l, tan(theta), y): the N = 0 chart in closed form
        (the flat-output recursion `TrailerChart.to_z` gives the same, tested to 1e-12)."""
        e = np.atleast_2d(np.asarray(e, dtype=float))
        phi = e[..., 4] if e.shape[-1] >= 5 else e[..., 3]
        th = wrap(e[..., 2])
        c = np.cos(th)
        return np.stack([e[..., 0], np.tan(phi) / (self.l * c**3), np.tan(th), e[..., 1]], axis=-1)

    def from_z(self, z) -> np.ndarray:
        """Inverse chart, closed form: theta = arctan z3, phi = arctan(l z2 cos^3 theta); the
        trailer order (x, y, phi, theta) of `TrailerChart.from_z`."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        th = np.arctan(z[..., 2])
        phi = np.arctan(self.l * z[..., 1] * np.cos(th) ** 3)
        return np.stack([z[..., 0], z[..., 3], phi, th], axis=-1)

    def inputs(self, z, v):
        """(u1, u2) of section 7.8.1 for chained inputs (v1, v2) at z: u1 = v1 / cos(theta),
        u2 = -3 sin(theta) sin^2(phi) / (l cos^2(theta)) v1 + l cos^3(theta) cos^2(phi) v2;
        0 where z or the result is not finite (as `TrailerChart.inputs`)."""
        z = np.atleast_2d(np.asarray(z, dtype=float))
        v = np.atleast_2d(np.asarray(v, dtype=float))
        B = z.shape[0]
        ok = np.all(np.isfinite(z), axis=-1)
        q = self.from_z(np.where(ok[:, None], z, 0.0))
        phi, th = q[:, 2], q[:, 3]
        c, s = np.cos(th), np.sin(th)
        v1, v2 = np.broadcast_to(v[..., 0], (B,)), np.broadcast_to(v[..., 1], (B,))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            u1 = v1 / c
            u2 = -3.0 * s * np.sin(phi) ** 2 / (self.l * c**2) * v1 + self.l * c**3 * np.cos(phi) ** 2 * v2
        u = np.stack([u1, u2], axis=-1)
        return np.where(ok[:, None] & np.isfinite(u), u, 0.0)


class _CarDecode:
    def decode(self, obs):
        return car_decode(obs, self.constants.angle_mask)


class CarSamsonAgent(_CarDecode, ChainedSamsonAgent):
    """`ChainedSamsonAgent` (n = 4) on the car's chained chart (section 7.8.1)."""

    def __init__(self, constants: EnvConstants, **kwargs) -> None:
        super().__init__(constants, CarChart(constants.params.l), **kwargs)


class CarOpenLoopAgent(_CarDecode, OpenLoopAgent):
    """Open-loop chained-form steering (section 7.8.1) of the rear-drive car."""

    def __init__(self, constants: EnvConstants, method: str, **timing) -> None:
        super().__init__(constants, CarChart(constants.params.l), method, **timing)
