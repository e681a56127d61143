"""Planar PPR robot under kinematic inversion, chapter 7 section 7.5.3, Fig. 7.8.

q = (q1, q2, q3): two prismatic joints (along the x and y axes) placing the base of the
third link, and the revolute joint angle of that link (length l). The task is the
end-effector position p = k(q) = (q1 + l c3, q2 + l s3), with analytic Jacobian
J(q) = [[1, 0, -l s3], [0, 1, l c3]] (always full rank). The input u = pdot in R^2 is the
end-effector velocity command, realized by a generalized inverse G of J (7.36): qdot = G(q) u.

``inverse="pseudoinverse"`` (default): the weighted pseudoinverse G = J_W^# with
W = diag(1, 1, w^2), eq. (7.37):

    G = 1/(1 + (l/w)^2) [[1 + (l/w)^2 c3^2,  (l/w)^2 s3 c3],
                         [(l/w)^2 s3 c3,     1 + (l/w)^2 s3^2],
                         [-(l/w^2) s3,       (l/w^2) c3]],

whose nonholonomic constraint is [l s3, -l c3, w^2] qdot = 0: non-cyclic inversion.

``inverse="holonomic"``: the generalized inverse (7.38),

    G = [[1 + (l/w) s3, (l/w) s3], [-(l/w) c3, 1 - (l/w) c3], [1/w, 1/w]],

with [g1, g2] = 0 and the integrable constraint [1, 1, -w + l (c3 - s3)] qdot = 0, i.e.
h(q) = q1 + q2 - w q3 + l (s3 + c3) is constant along every trajectory (cyclic inversion).

Both satisfy J G = I, so pdot = u exactly. RK4 with substeps integrates either model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from nonholonomic_envs.systems.base import Params, SymbolicModel, System, param
from nonholonomic_envs.systems.se2 import se2_compose, se2_relative, se2_relative_expr

__all__ = ["PPR", "PPRParams", "INVERSES"]

INVERSES = ("pseudoinverse", "holonomic")


@dataclass(frozen=True)
class PPRParams(Params):
    """l: length of the third link (m) > 0; w: weight of the revolute joint in W = diag(1, 1, w^2),
    with the units of l (m) > 0. The chapter's simulations (section 7.8.2) use l = w = 1."""

    l: float = param(1.0, 0.0, None, closed=(False, True), doc="length of the third link (m)")
    w: float = param(1.0, 0.0, None, closed=(False, True), doc="weight of joint 3 in W (m)")


class PPR(System):
    """PPR robot under the weighted pseudoinverse (7.37) or the holonomic inverse (7.38)."""

    name = "ppr"
    Params = PPRParams

    state_names = ("q1", "q2", "q3")
    input_names = ("px_dot", "py_dot")
    angle_mask = (False, False, True)

    def __init__(self, params: PPRParams | None = None, *, inverse: str = "pseudoinverse", **kwargs: Any) -> None:
        if inverse not in INVERSES:
            raise ValueError(f"inverse must be one of {list(INVERSES)}, got {inverse!r}")
        self.inverse = inverse
        super().__init__(params, **kwargs)

    @property
    def has_drift(self) -> bool:
        return False

    def _build_symbolic(self) -> SymbolicModel:
        q1, q2, q3 = sp.symbols("q1 q2 q3", real=True)
        l = self.param_symbol("l")
        w = self.param_symbol("w")
        s3, c3 = sp.sin(q3), sp.cos(q3)
        if self.inverse == "pseudoinverse":
            # built from its definition J_W^# = W^-1 J^T (J W^-1 J^T)^-1, not from the printed (7.37)
            J = sp.Matrix([[1, 0, -l * s3], [0, 1, l * c3]])
            Winv = sp.diag(1, 1, 1 / w**2)
            G = sp.simplify(Winv * J.T * (J * Winv * J.T).inv())
            A = sp.Matrix([l * s3, -l * c3, w**2])
        else:
            G = sp.Matrix([[1 + (l / w) * s3, (l / w) * s3], [-(l / w) * c3, 1 - (l / w) * c3], [1 / w, 1 / w]])
            A = sp.Matrix([1, 1, -w + l * (c3 - s3)])
        return SymbolicModel(q=(q1, q2, q3), G=G, A=A)

    # fast kernels -------------------------------------------------------------------------
    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        l, w = float(self.params.l), float(self.params.w)
        s3, c3 = np.sin(q[..., 2]), np.cos(q[..., 2])
        out = np.empty(q.shape[:-1] + (3, 2))
        if self.inverse == "pseudoinverse":
            a = (l / w) ** 2
            d = 1.0 + a
            out[..., 0, 0] = (1.0 + a * c3**2) / d
            out[..., 0, 1] = a * s3 * c3 / d
            out[..., 1, 0] = a * s3 * c3 / d
            out[..., 1, 1] = (1.0 + a * s3**2) / d
            out[..., 2, 0] = -(l / w**2) * s3 / d
            out[..., 2, 1] = (l / w**2) * c3 / d
        else:
            r = l / w
            out[..., 0, 0] = 1.0 + r * s3
            out[..., 0, 1] = r * s3
            out[..., 1, 0] = -r * c3
            out[..., 1, 1] = 1.0 - r * c3
            out[..., 2, 0] = 1.0 / w
            out[..., 2, 1] = 1.0 / w
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        l, w = float(self.params.l), float(self.params.w)
        s3, c3 = np.sin(q[..., 2]), np.cos(q[..., 2])
        out = np.empty(q.shape[:-1] + (3, 1))
        if self.inverse == "pseudoinverse":
            out[..., 0, 0] = l * s3
            out[..., 1, 0] = -l * c3
            out[..., 2, 0] = w**2
        else:
            out[..., 0, 0] = 1.0
            out[..., 1, 0] = 1.0
            out[..., 2, 0] = -w + l * (c3 - s3)
        return out

    # kinematics ------------------------------------------------------------------------------
    def end_effector(self, q: np.ndarray) -> np.ndarray:
        """Direct kinematics p = k(q) = (q1 + l c3, q2 + l s3), shape (..., 2)."""
        q = np.asarray(q, dtype=float)
        l = float(self.params.l)
        return np.stack([q[..., 0] + l * np.cos(q[..., 2]), q[..., 1] + l * np.sin(q[..., 2])], axis=-1)

    def with_end_effector(self, p: np.ndarray, q3: np.ndarray) -> np.ndarray:
        """The configuration with joint angle q3 and end effector at p: (p - l (c3, s3), q3)."""
        p = np.asarray(p, dtype=float)
        q3 = np.asarray(q3, dtype=float)
        l = float(self.params.l)
        return np.stack([p[..., 0] - l * np.cos(q3), p[..., 1] - l * np.sin(q3), q3], axis=-1)

    def holonomic_h(self, q: np.ndarray) -> np.ndarray:
        """h(q) = q1 + q2 - w q3 + l (s3 + c3): the integral of (7.38)'s constraint (q3 unwrapped)."""
        q = np.asarray(q, dtype=float)
        l, w = float(self.params.l), float(self.params.w)
        return q[..., 0] + q[..., 1] - w * q[..., 2] + l * (np.sin(q[..., 2]) + np.cos(q[..., 2]))

    # goal frame -----------------------------------------------------------------------------------
    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Pseudoinverse: (q1, q2, q3) in the goal frame (SE(2), heading q3) -- (7.37) is
        invariant under planar rotations, since W treats x and y alike. Holonomic: q - goal
        (wrapped q3); (7.38) is only translation invariant."""
        if self.inverse == "pseudoinverse":
            return se2_relative(q, goal, heading_index=2)
        return super().relative(q, goal)

    # the compiled step's view (nonholonomic_envs.kernels) -------------------------------------
    def kernel_structure(self) -> tuple:
        return super().kernel_structure() + (self.inverse,)

    def relative_expr(self, q, goal):
        if self.inverse == "pseudoinverse":
            return se2_relative_expr(q, goal, heading_index=2)
        return super().relative_expr(q, goal)

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        if self.inverse == "pseudoinverse":
            return se2_compose(goal, e, heading_index=2)
        return super().compose(goal, e)

    def __repr__(self) -> str:
        return f"PPR({self.params!r}, inverse={self.inverse!r})"
