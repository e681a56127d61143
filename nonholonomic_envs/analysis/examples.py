"""The chapter's analysis-only examples as `System`s (no registered env, no task).

Each is a full `System` (symbolic G(q), A(q), drift where present, simulation by RK4), so the
toolkit treats them exactly like the registered systems:

| name                | class                 | chapter                                 | n, m |
|---------------------|-----------------------|-----------------------------------------|------|
| `omni`              | `OmniRobot`           | constraints (7.9), section 7.2          | 6, 3 |
| `r3-single`         | `R3SingleConstraint`  | first example of section 7.2            | 3, 2 |
| `r3-pair`           | `R3ConstraintPair`    | second example of section 7.2           | 3, 1 |
| `frobenius`         | `FrobeniusExample`    | example of section 7.3.1                | 3, 2 |
| `dynamic-unicycle`  | `DynamicUnicycle`     | section 7.7 (drift)                     | 5, 2 |
| `brockett`          | `BrockettExample`     | example of section 7.3.3                | 3, 2 |
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from nonholonomic_envs.systems.base import Params, SymbolicModel, System, param
from nonholonomic_envs.systems.unicycle import Unicycle

__all__ = [
    "OmniRobot",
    "OmniRobotParams",
    "R3SingleConstraint",
    "R3ConstraintPair",
    "FrobeniusExample",
    "DynamicUnicycle",
    "BrockettExample",
    "EXAMPLES",
    "make_example",
]


@dataclass(frozen=True)
class NoParams(Params):
    """No physical parameters."""


# ----- omnidirectional three-wheeled robot (7.9) -----------------------------------------------------
@dataclass(frozen=True)
class OmniRobotParams(Params):
    """r: wheel radius; l: distance from the robot centre to each wheel centre (section 7.2)."""

    r: float = param(0.1, 0.0, None, closed=(False, True), doc="wheel radius (m), > 0")
    l: float = param(0.3, 0.0, None, closed=(False, True), doc="centre-to-wheel distance (m), > 0")


class OmniRobot(System):
    """Omnidirectional symmetric three-wheeled robot, Pfaffian constraints (7.9).

    q = (q1, q2, q3, q4, q5, q6): centre position, orientation, and the three wheel angles.
    A^T(q) = [A_1^T(q)  A_2^T] with A_1, A_2 as printed in section 7.2, i.e. the 6 x 3
    Pfaffian matrix A(q) = [A_1(q); r I_3]. The inputs are the body-centre velocities
    u = (q1dot, q2dot, q3dot); the wheel rates follow from the constraints,
    (q4dot, q5dot, q6dot) = -(1/r) A_1^T(q) u, so G(q) = [I_3; -(1/r) A_1^T(q)].

    Summing the three constraints gives q3dot + r/(3 l) (q4dot + q5dot + q6dot) = 0, which
    integrates to q3 + r/(3 l)(q4 + q5 + q6) = c: one integrable constraint (p = 1),
    partial nonholonomy.
    """

    name = "omni"
    Params = OmniRobotParams
    state_names = ("q1", "q2", "q3", "q4", "q5", "q6")
    input_names = ("q1dot", "q2dot", "q3dot")
    angle_mask = (False, False, True, True, True, True)

    def _A1(self, q3: sp.Expr) -> sp.Matrix:
        r3 = sp.sqrt(3)
        half = sp.Rational(1, 2)
        l = sp.nsimplify(self.params.l)
        c, s = sp.cos(q3), sp.sin(q3)
        return sp.Matrix(
            [
                [r3 / 2 * c - half * s, s, -half * s - r3 / 2 * c],
                [half * c + r3 / 2 * s, -c, half * c - r3 / 2 * s],
                [l, l, l],
            ]
        )

    def _build_symbolic(self) -> SymbolicModel:
        q = sp.symbols("q1:7", real=True)
        r = sp.nsimplify(self.params.r)
        A1 = self._A1(q[2])
        A = sp.Matrix.vstack(A1, r * sp.eye(3))
        G = sp.Matrix.vstack(sp.eye(3), -A1.T / r)
        return SymbolicModel(q=tuple(q), G=G, A=A)


# ----- the two R^3 examples of section 7.2 ----------------------------------------------------------------
class R3SingleConstraint(System):
    """The single constraint qdot_1 + q1 qdot_2 + qdot_3 = 0 in R^3 (section 7.2).

    Not integrable (the only integrating factor of (7.8) is gamma = 0). Kinematic model with
    u = (qdot_1, qdot_2): g1 = (1, 0, -1), g2 = (0, 1, -q1).
    """

    name = "r3-single"
    Params = NoParams
    state_names = ("q1", "q2", "q3")
    input_names = ("u1", "u2")
    angle_mask = (False, False, False)

    def _build_symbolic(self) -> SymbolicModel:
        q1, q2, q3 = sp.symbols("q1 q2 q3", real=True)
        G = sp.Matrix([[1, 0], [0, 1], [-1, -q1]])
        A = sp.Matrix([1, q1, 1])
        return SymbolicModel(q=(q1, q2, q3), G=G, A=A)


class R3ConstraintPair(System):
    """The two constraints qdot_1 + q1 qdot_2 + qdot_3 = 0, qdot_1 + qdot_2 + q1 qdot_3 = 0 (section 7.2).

    Separately nonintegrable, together holonomic: q2 + log(q1 + 1) = c1, q2 - q3 = c2.
    The admissible velocities are spanned by g = (-(q1 + 1), 1, 1) (the cross product of the
    two constraint rows divided by (1 - q1)). The constraint rows coincide at q1 = 1, where
    only one independent constraint remains (`singular`).
    """

    name = "r3-pair"
    Params = NoParams
    state_names = ("q1", "q2", "q3")
    input_names = ("u",)
    angle_mask = (False, False, False)

    def _build_symbolic(self) -> SymbolicModel:
        q1, q2, q3 = sp.symbols("q1 q2 q3", real=True)
        G = sp.Matrix([[-(q1 + 1)], [1], [1]])
        A = sp.Matrix([[1, 1], [q1, 1], [1, q1]])
        return SymbolicModel(q=(q1, q2, q3), G=G, A=A)

    def singular(self, q: np.ndarray) -> np.ndarray:
        return np.abs(np.asarray(q, dtype=float)[..., 0] - 1.0) < 1e-9

    def singular_reason(self) -> str:
        return "dependent_constraints"


class FrobeniusExample(System):
    """Delta = span{g1, g2}, g1 = (x2, 0, 1), g2 = (x3, 1, 0) (section 7.3.1).

    [g1, g2] = 0: involutive, hence integrable, with the foliation x1 - x2 x3 = c.
    """

    name = "frobenius"
    Params = NoParams
    state_names = ("x1", "x2", "x3")
    input_names = ("u1", "u2")
    angle_mask = (False, False, False)

    def _build_symbolic(self) -> SymbolicModel:
        x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
        G = sp.Matrix([[x2, x3], [0, 1], [1, 0]])
        A = sp.Matrix([1, -x3, -x2])
        return SymbolicModel(q=(x1, x2, x3), G=G, A=A)


class BrockettExample(System):
    """x1dot = u1, x2dot = u2, x3dot = x2 u1 - x1 u2 (section 7.3.3).

    Controllable (Chow), linearization at 0 with one uncontrollable zero eigenvalue, and not
    C^1-stabilizable at 0: no (0, 0, eps), eps != 0, is in the image of (x, u) -> G(x) u
    near 0 (Brockett, Theorem 4).
    """

    name = "brockett"
    Params = NoParams
    state_names = ("x1", "x2", "x3")
    input_names = ("u1", "u2")
    angle_mask = (False, False, False)

    def _build_symbolic(self) -> SymbolicModel:
        x1, x2, x3 = sp.symbols("x1 x2 x3", real=True)
        G = sp.Matrix([[1, 0], [0, 1], [x2, -x1]])
        A = sp.Matrix([x2, -x1, -1])
        return SymbolicModel(q=(x1, x2, x3), G=G, A=A)


class DynamicUnicycle(System):
    """Partially linearized dynamic unicycle of section 7.7 (a system with drift).

    xi = (x, y, theta, v1, v2), inputs u = (u1, u2) = (v1dot, v2dot) after the computed
    torque tau = M u with M = diag(m, J):

        xi_dot = f(xi) + g1 u1 + g2 u2,  f = (v1 cos theta, v1 sin theta, v2, 0, 0),
        g1 = e4, g2 = e5.

    It is the dynamic extension (7.16)-(7.17) of the kinematic unicycle (7.26), recorded in
    `dynamic_extension_of` (Brockett's obstruction is preserved under dynamic extension,
    section 7.3.3). The rolling constraint (7.25) is a constraint on (x, y, theta) velocities,
    not a Pfaffian form on the state xi, so A is not defined here.
    """

    name = "dynamic-unicycle"
    Params = NoParams
    state_names = ("x", "y", "theta", "v1", "v2")
    input_names = ("u1", "u2")
    angle_mask = (False, False, True, False, False)
    #: the kinematic model this is the dynamic extension of
    dynamic_extension_of = Unicycle

    def _build_symbolic(self) -> SymbolicModel:
        x, y, th, v1, v2 = sp.symbols("x y theta v1 v2", real=True)
        f = sp.Matrix([v1 * sp.cos(th), v1 * sp.sin(th), v2, 0, 0])
        G = sp.Matrix([[0, 0], [0, 0], [0, 0], [1, 0], [0, 1]])
        return SymbolicModel(q=(x, y, th, v1, v2), G=G, A=None, f=f)


#: example name -> System subclass (the `analyze` CLI's TARGET names)
EXAMPLES: dict[str, type[System]] = {
    "omni": OmniRobot,
    "r3-single": R3SingleConstraint,
    "r3-pair": R3ConstraintPair,
    "frobenius": FrobeniusExample,
    "dynamic-unicycle": DynamicUnicycle,
    "brockett": BrockettExample,
}


def make_example(name: str, **params) -> System:
    """Instantiate an example by name with parameter keywords (ValueError if unknown)."""
    try:
        cls = EXAMPLES[name]
    except KeyError:
        raise ValueError(f"unknown analysis example {name!r}; available: {sorted(EXAMPLES)}") from None
    return cls(**params)
