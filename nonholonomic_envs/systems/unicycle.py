"""Unicycle, chapter 7 section 7.5.1, kinematic model (7.26).

q = (x, y, theta): Cartesian position of the wheel contact point and heading.
u = (u1, u2) = (v, w): driving and steering velocity.

    xdot = u1 cos(theta),  ydot = u1 sin(theta),  thetadot = u2              (7.26)

Pfaffian constraint (7.25): [sin(theta), -cos(theta), 0] qdot = 0 (no lateral slip).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from nonholonomic_envs.integrators import unicycle_flow
from nonholonomic_envs.kernels.codegen import Sinc
from nonholonomic_envs.systems.base import Params, SymbolicModel, System, wrap_angle
from nonholonomic_envs.systems.se2 import se2_compose, se2_relative, se2_relative_expr

__all__ = ["Unicycle", "UnicycleParams"]


@dataclass(frozen=True)
class UnicycleParams(Params):
    """The kinematic unicycle has no physical parameters."""


class Unicycle(System):
    """Kinematic unicycle (7.26) with the exact zero-order-hold flow."""

    name = "unicycle"
    Params = UnicycleParams

    state_names = ("x", "y", "theta")
    input_names = ("v", "w")
    angle_mask = (False, False, True)

    def _build_symbolic(self) -> SymbolicModel:
        x, y, th = sp.symbols("x y theta", real=True)
        G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
        A = sp.Matrix([sp.sin(th), -sp.cos(th), 0])
        return SymbolicModel(q=(x, y, th), G=G, A=A)

    # fast kernels -------------------------------------------------------------------
    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        out = np.zeros(q.shape[:-1] + (3, 2))
        out[..., 0, 0] = np.cos(q[..., 2])
        out[..., 1, 0] = np.sin(q[..., 2])
        out[..., 2, 1] = 1.0
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        out = np.zeros(q.shape[:-1] + (3, 1))
        out[..., 0, 0] = np.sin(q[..., 2])
        out[..., 1, 0] = -np.cos(q[..., 2])
        return out

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        out = np.empty(np.broadcast_shapes(q.shape, u.shape[:-1] + (3,)))
        out[..., 0] = u[..., 0] * np.cos(q[..., 2])
        out[..., 1] = u[..., 0] * np.sin(q[..., 2])
        out[..., 2] = u[..., 1]
        return out

    @property
    def has_drift(self) -> bool:
        return False

    def flow(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Exact ZOH flow (circular arc), see `integrators.unicycle_flow`."""
        u = np.asarray(u, dtype=float)
        return unicycle_flow(q, u[..., 0], u[..., 1], dt)

    def wrap(self, q: np.ndarray) -> np.ndarray:
        q = np.array(q, dtype=float, copy=True)
        q[..., 2] = wrap_angle(q[..., 2])
        return q

    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Pose of q expressed in the goal frame: R(theta_g)^T (p - p_g), wrap(theta - theta_g)."""
        return se2_relative(q, goal)

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        return se2_compose(goal, e)

    # the compiled step's view (nonholonomic_envs.kernels) -------------------------------------
    def flow_expr(self, q, u, dt):
        """The exact arc: chord v dt sinc(w dt / 2) along the mean heading theta + w dt / 2."""
        half = sp.Rational(1, 2) * u[1] * dt
        chord = u[0] * dt * Sinc(half)
        mid = q[2] + half
        return [q[0] + chord * sp.cos(mid), q[1] + chord * sp.sin(mid), q[2] + u[1] * dt]

    def relative_expr(self, q, goal):
        return se2_relative_expr(q, goal)
