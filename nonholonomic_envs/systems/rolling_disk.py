"""Rolling disk, chapter 7 section 7.1 (Fig. 7.1) and section 7.5.1, constraints (7.4)-(7.5).

q = (x, y, theta, phi): contact point in the fixed frame, heading of the disk midplane
w.r.t. the x axis, and rolling angle of a radial axis of the disk w.r.t. the vertical.
u = (u1, u2) = (phidot, thetadot): rolling and turning angular velocities.

Rolling without slipping with the midplane vertical, (7.4)-(7.5):

    xdot - rho cos(theta) phidot = 0,      ydot - rho sin(theta) phidot = 0,

whose nullspace gives the kinematic model of section 7.5.1

    qdot = g1(q) u1 + g2(q) u2,   g1 = (rho cos(theta), rho sin(theta), 0, 1),  g2 = (0, 0, 1, 0).

The contact point moves like a unicycle with driving velocity rho u1 and steering velocity u2,
so the zero-order-hold flow is exact (a circular arc, with phi advancing linearly).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from nonholonomic_envs.integrators import unicycle_flow
from nonholonomic_envs.kernels.codegen import Sinc
from nonholonomic_envs.systems.base import Params, SymbolicModel, System, param
from nonholonomic_envs.systems.se2 import se2_compose, se2_relative, se2_relative_expr

__all__ = ["RollingDisk", "RollingDiskParams"]


@dataclass(frozen=True)
class RollingDiskParams(Params):
    """rho: disk radius (m), > 0."""

    rho: float = param(0.25, 0.0, None, closed=(False, True), doc="disk radius (m)")


class RollingDisk(System):
    """The vertical rolling disk (7.4)-(7.5) with the exact zero-order-hold flow."""

    name = "rolling_disk"
    Params = RollingDiskParams

    state_names = ("x", "y", "theta", "phi")
    input_names = ("phidot", "thetadot")
    angle_mask = (False, False, True, True)

    def _build_symbolic(self) -> SymbolicModel:
        x, y, th, ph = sp.symbols("x y theta phi", real=True)
        rho = self.param_symbol("rho")  # an exact decimal (prints as in the chapter), a symbol in the kernel
        G = sp.Matrix([[rho * sp.cos(th), 0], [rho * sp.sin(th), 0], [0, 1], [1, 0]])
        # columns a_1, a_2 of A: the rows of (7.4) and (7.5)
        A = sp.Matrix([[1, 0], [0, 1], [0, 0], [-rho * sp.cos(th), -rho * sp.sin(th)]])
        return SymbolicModel(q=(x, y, th, ph), G=G, A=A)

    @property
    def has_drift(self) -> bool:
        return False

    # fast kernels -------------------------------------------------------------------
    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        rho = float(self.params.rho)
        out = np.zeros(q.shape[:-1] + (4, 2))
        out[..., 0, 0] = rho * np.cos(q[..., 2])
        out[..., 1, 0] = rho * np.sin(q[..., 2])
        out[..., 3, 0] = 1.0
        out[..., 2, 1] = 1.0
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        rho = float(self.params.rho)
        out = np.zeros(q.shape[:-1] + (4, 2))
        out[..., 0, 0] = 1.0
        out[..., 1, 1] = 1.0
        out[..., 3, 0] = -rho * np.cos(q[..., 2])
        out[..., 3, 1] = -rho * np.sin(q[..., 2])
        return out

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        rho = float(self.params.rho)
        out = np.empty(np.broadcast_shapes(q.shape, u.shape[:-1] + (4,)))
        out[..., 0] = rho * u[..., 0] * np.cos(q[..., 2])
        out[..., 1] = rho * u[..., 0] * np.sin(q[..., 2])
        out[..., 2] = u[..., 1]
        out[..., 3] = u[..., 0]
        return out

    def flow(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Exact ZOH flow: the contact point follows the unicycle arc with v = rho u1, w = u2."""
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        pose = unicycle_flow(q[..., :3], float(self.params.rho) * u[..., 0], u[..., 1], dt)
        out = np.empty(pose.shape[:-1] + (4,))
        out[..., :3] = pose
        out[..., 3] = q[..., 3] + u[..., 0] * dt
        return out

    # goal frame ---------------------------------------------------------------------
    def flow_expr(self, q, u, dt):
        """The exact flow: the contact point on the unicycle arc with v = rho u1, w = u2."""
        rho = self.param_symbol("rho")
        half = sp.Rational(1, 2) * u[1] * dt
        chord = (rho * u[0]) * dt * Sinc(half)
        mid = q[2] + half
        return [q[0] + chord * sp.cos(mid), q[1] + chord * sp.sin(mid), q[2] + u[1] * dt, q[3] + u[0] * dt]

    def relative_expr(self, q, goal):
        return se2_relative_expr(q, goal, heading_index=2, wrapped=(3,))

    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Pose of the contact point in the goal frame (SE(2)); wrapped phi - phi_f.

        The model is invariant under planar rigid motions and under shifts of phi, so the
        error is itself a disk configuration obeying the same kinematics.
        """
        return se2_relative(q, goal, heading_index=2, wrapped=(3,))

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        return se2_compose(goal, e, heading_index=2, wrapped=(3,))
