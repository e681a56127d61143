"""Dynamic unicycle, chapter 7 section 7.7 ("Unicycle"): mass m, inertia J, force/torque inputs.

Lagrangian data (7.40)-(7.41) in q = (x, y, theta):

    B = diag(m, m, J),   U = 0,   S(q) = [[cos theta, 0], [sin theta, 0], [0, 1]],
    A(q) = [sin theta, -cos theta, 0]^T   (the rolling constraint (7.25)),

tau_1 the driving force along the heading, tau_2 the steering torque. With the kinematic
basis G(q) of (7.26) the reduction of section 7.6 (`systems.dynamics.reduce`) gives
G^T S = I_2, G^T B Gdot = 0, M = diag(m, J), m(q, v) = 0, i.e. the five equations of 7.7

    xdot = v1 cos theta,  ydot = v1 sin theta,  thetadot = v2,
    v1dot = tau_1 / m,    v2dot = tau_2 / J.

Nothing of this is hand-coded: the plant's kernels are compiled from the reduction, and
`tests/systems/test_dynamics_reduction.py` checks the reduction against the printed model.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from nonholonomic_envs.systems.base import Params, param
from nonholonomic_envs.systems.dynamics import DynamicSystem, LagrangianModel
from nonholonomic_envs.systems.unicycle import Unicycle

__all__ = ["UnicycleDynamics", "UnicycleDynamicParams"]


@dataclass(frozen=True)
class UnicycleDynamicParams(Params):
    """m: mass [kg] (> 0); J: moment of inertia about the vertical axis [kg m^2] (> 0)."""

    m: float = param(1.0, 0.0, None, closed=(False, True), doc="mass [kg]")
    J: float = param(0.1, 0.0, None, closed=(False, True), doc="moment of inertia about the vertical axis [kg m^2]")


class UnicycleDynamics(DynamicSystem):
    """The reduced dynamic model of the unicycle (section 7.7): x = (x, y, theta, v1, v2), tau = (tau1, tau2)."""

    Params = UnicycleDynamicParams
    kinematic_cls = Unicycle

    def _build_lagrangian(self, q: tuple[sp.Symbol, ...]) -> LagrangianModel:
        th = q[2]
        p = self.params
        B = sp.diag(sp.Float(p.m), sp.Float(p.m), sp.Float(p.J))
        S = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
        return LagrangianModel(q=q, B=B, S=S, U=0)
