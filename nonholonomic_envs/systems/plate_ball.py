"""The plate-ball system: a sphere of radius r rolling without slipping or spinning on a plane.

Not in chapter 7; the classical reference problem of Brockett & Dai (1992), "Non-holonomic
kinematics and the role of elliptic functions in constructive controllability" (in Li &
Canny, eds., Nonholonomic Motion Planning, Kluwer, 1993), and Jurdjevic (1993), "The geometry
of the plate-ball problem", Arch. Rational Mech. Anal. 124: a ball between two horizontal
plates, the lower one fixed, rolled by moving the upper one. The contact constraints are the
rolling-contact kinematics of Murray, Li & Sastry (1994), "A Mathematical Introduction to
Robotic Manipulation", for a sphere on a plane with no spin, written here in a rotation-matrix
chart instead of their contact coordinates.

Configuration. q = (x, y, psi, theta, phi): (x, y) the contact point on the plane (the ball's
centre is above it at height r) and the orientation R in SO(3) of a body frame attached to the
ball (body to world) in Z-Y-X Euler angles,

    R(psi, theta, phi) = Rz(psi) Ry(theta) Rx(phi)        (yaw, pitch, roll),

so that the configuration space is R^2 x SO(3), n = 5.

Inputs. u = (u1, u2): rolling rates (rad/s). The lower contact forbids slipping and the plates
forbid spinning about the vertical, so the world-frame angular velocity of the ball is
horizontal; we write it omega = (-u2, u1, 0), i.e. u1 rolls the ball along +x and u2 along +y.
m = 2.

Derivation of G(q). Differentiating R along a curve q(t) gives the world angular velocity
omega^ = Rdot R^T; for the Z-Y-X chart

    omega = psidot e_z + thetadot Rz(psi) e_y + phidot Rz(psi) Ry(theta) e_x
          = ( -thetadot sin(psi) + phidot cos(psi) cos(theta),
               thetadot cos(psi) + phidot sin(psi) cos(theta),
               psidot - phidot sin(theta) ).

The constraints are (i) no slip at the contact: the material point of the ball touching the
plane is at rest, pdot + omega x (-r e_z) = 0 with p = (x, y, r), i.e. (xdot, ydot) =
r (omega_y, -omega_x); and (ii) no spin: omega_z = 0. With omega = (-u2, u1, 0), (ii) gives
psidot = phidot sin(theta), the x and y rows of omega give thetadot and phidot, and (i) gives
xdot, ydot:

    xdot = r u1,  ydot = r u2,
    thetadot = u1 cos(psi) + u2 sin(psi),
    phidot = (u1 sin(psi) - u2 cos(psi)) / cos(theta),
    psidot = tan(theta) (u1 sin(psi) - u2 cos(psi)),

i.e. qdot = g1(q) u1 + g2(q) u2 with

    g1 = (r, 0, tan(theta) sin(psi), cos(psi), sin(psi) / cos(theta)),
    g2 = (0, r, -tan(theta) cos(psi), sin(psi), -cos(psi) / cos(theta)).

The three Pfaffian constraints A(q)^T qdot = 0 are (i) and (ii) written in qdot:

    xdot - r (thetadot cos(psi) + phidot sin(psi) cos(theta)) = 0,
    ydot - r (thetadot sin(psi) - phidot cos(psi) cos(theta)) = 0,
    psidot - phidot sin(theta) = 0.

Singular set. The Euler chart fails at cos(theta) = 0 (gimbal lock: the body x axis
R e_x = (cos(psi) cos(theta), sin(psi) cos(theta), -sin(theta)) is vertical), where psi and
phi are not separately defined and g1, g2 blow up; the ball itself is regular there. The
angles (psi + pi, pi - theta, phi + pi) give the same R, so theta in [-pi, pi) covers SO(3)
twice, one sheet on each side of cos(theta) = 0; the canonical chart is |theta| < pi/2, and
`singular` flags |theta| >= pi/2 (reason "gimbal_lock": the lock itself, or a state on the
other sheet, which only a user can plant). The exact flow below reads the angles back from
R on the sheet it started on, so from a canonical start it reaches |theta| = pi/2 only by
passing exactly through gimbal lock; close to it psi and phi turn fast (by up to pi) while
the ball moves little.

Growth vector. The distribution span{g1, g2} is the rolling distribution of a ball on a plane:
completely nonholonomic with growth vector (2, 3, 5) at every point (Bor & Montgomery (2009),
"G2 and the rolling distribution", L'Enseignement Math. 55; Agrachev (2007), "Rolling balls and
octonions", Proc. Steklov Inst. Math. 258), so Chow's theorem gives controllability. In the
chart (tests/analysis/test_analysis_systems.py): [g1, g2] = (0, 0, -1, 0, 0) is a pure spin
about the vertical, [g1, [g1, g2]] = -(g2 - r e_y) and [g2, [g1, g2]] = g1 - r e_x are the
rotations about the world x and y axes without translation, and the five fields have
determinant r^2 / cos(theta): (2, 3, 5) wherever G is defined
(`nonholonomic-envs analyze PlateBall-v0`). Not convertible to chained form: Murray's test
(section 7.8.1) finds dim E_3 = 5 where a chained form has 4.

Flow. Under a zero-order-hold input the world angular velocity omega is constant, so the ball
rolls along a straight line: p(t) = p0 + r t (u1, u2) and R(t) = exp(t omega^) R0, a rotation
about the fixed horizontal axis omega (Rodrigues' formula). `flow` uses this exact solution and
reads the Euler angles back from R(t) on q0's sheet, each angle the representative within pi of
q0's: the exact solution modulo 2 pi (`step` wraps the angles anyway), and the unwrapped one
whenever no angle turns by pi or more within the step. The order-2 lift (7.43) has no such
closed form and is integrated on SO(3) too (`PlateBallSecondOrder`).

Compiled step. `flow_expr`, `relative_expr` and `singular_expr` state `flow`, `relative` and
`singular` as sympy expressions of the same formulas (Rodrigues' rotation times R(q), the
angles by atan2 on q's sheet; the angles of R(q) R(q_f)^T; |wrap(theta)| >= pi/2), with r a
kernel parameter (`param_symbol`), so the order-1 envs run the generated kernel of
`nonholonomic_envs.kernels`; the order-2 plant runs the numpy methods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.integrators import sinc
from nonholonomic_envs.kernels.codegen import Sinc, Wrap
from nonholonomic_envs.systems.base import Params, SymbolicModel, System, param, wrap_angle
from nonholonomic_envs.systems.second_order import SecondOrder

__all__ = ["PlateBall", "PlateBallParams", "PlateBallSecondOrder", "euler_to_rotation", "rotation_to_euler", "roll_rotation", "so3_exp",
           "world_omega", "euler_to_rotation_expr", "rotation_to_euler_expr", "roll_rotation_expr"]

#: The chart covers |theta| < pi/2; `singular` flags the rest (gimbal lock).
THETA_LIMIT = math.pi / 2


def euler_to_rotation(angles: np.ndarray) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi) of Z-Y-X angles (..., 3) = (psi, theta, phi) -> (..., 3, 3)."""
    a = np.asarray(angles, dtype=float)
    cps, sps = np.cos(a[..., 0]), np.sin(a[..., 0])
    cth, sth = np.cos(a[..., 1]), np.sin(a[..., 1])
    cph, sph = np.cos(a[..., 2]), np.sin(a[..., 2])
    R = np.empty(a.shape[:-1] + (3, 3))
    R[..., 0, 0] = cps * cth
    R[..., 0, 1] = cps * sth * sph - sps * cph
    R[..., 0, 2] = cps * sth * cph + sps * sph
    R[..., 1, 0] = sps * cth
    R[..., 1, 1] = sps * sth * sph + cps * cph
    R[..., 1, 2] = sps * sth * cph - cps * sph
    R[..., 2, 0] = -sth
    R[..., 2, 1] = cth * sph
    R[..., 2, 2] = cth * cph
    return R


def rotation_to_euler(R: np.ndarray) -> np.ndarray:
    """Z-Y-X angles (psi, theta, phi) of rotation matrices (..., 3, 3), theta in [-pi/2, pi/2].

    theta from atan2(-R20, |(R00, R10)|), which keeps full precision near the poles where
    asin(-R20) would not; at gimbal lock (R00 = R10 = 0) atan2 returns psi = 0 and phi takes
    the whole rotation about the vertical, one of the equivalent readings.
    """
    R = np.asarray(R, dtype=float)
    psi = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    theta = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    phi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return np.stack([psi, theta, phi], axis=-1)


def so3_exp(w: np.ndarray) -> np.ndarray:
    """exp(w^) of rotation vectors w (..., 3) -> (..., 3, 3), by Rodrigues' formula.

    I + sinc(|w|) w^ + (1/2) sinc(|w|/2)^2 w^2 with sinc(a) = sin(a)/a and w^2 = w w^T - |w|^2 I:
    exact, and smooth at w = 0 (no division by |w|).
    """
    w = np.asarray(w, dtype=float)
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    a2 = wx * wx + wy * wy + wz * wz
    a = np.sqrt(a2)
    s1 = sinc(a)
    s2 = 0.5 * np.square(sinc(0.5 * a))
    E = np.empty(w.shape[:-1] + (3, 3))
    E[..., 0, 0] = 1.0 + s2 * (wx * wx - a2)
    E[..., 0, 1] = s2 * wx * wy - s1 * wz
    E[..., 0, 2] = s2 * wx * wz + s1 * wy
    E[..., 1, 0] = s2 * wx * wy + s1 * wz
    E[..., 1, 1] = 1.0 + s2 * (wy * wy - a2)
    E[..., 1, 2] = s2 * wy * wz - s1 * wx
    E[..., 2, 0] = s2 * wx * wz - s1 * wy
    E[..., 2, 1] = s2 * wy * wz + s1 * wx
    E[..., 2, 2] = 1.0 + s2 * (wz * wz - a2)
    return E


def euler_to_rotation_expr(psi: sp.Expr, theta: sp.Expr, phi: sp.Expr) -> sp.Matrix:
    """`euler_to_rotation` as a sympy matrix (for the compiled step, `kernels`)."""
    cps, sps = sp.cos(psi), sp.sin(psi)
    cth, sth = sp.cos(theta), sp.sin(theta)
    cph, sph = sp.cos(phi), sp.sin(phi)
    return sp.Matrix(
        [
            [cps * cth, cps * sth * sph - sps * cph, cps * sth * cph + sps * sph],
            [sps * cth, sps * sth * sph + cps * cph, sps * sth * cph - cps * sph],
            [-sth, cth * sph, cth * cph],
        ]
    )


def rotation_to_euler_expr(R: sp.Matrix) -> tuple[sp.Expr, sp.Expr, sp.Expr]:
    """`rotation_to_euler` as sympy expressions: (psi, theta, phi) by atan2, |(R00, R10)| as a
    square root (math.hypot in numpy; the two agree to an ulp of cos(theta))."""
    def atan2(y: sp.Expr, x: sp.Expr) -> sp.Expr:
        return sp.atan2(y, x, evaluate=False)  # kept as atan2: sympy would write atan(y / x) where it knows x > 0

    return (atan2(R[1, 0], R[0, 0]), atan2(-R[2, 0], sp.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2)), atan2(R[2, 1], R[2, 2]))


def roll_rotation_expr(u: Sequence[sp.Expr], dt: sp.Expr) -> sp.Matrix:
    """`roll_rotation` as a sympy matrix: Rodrigues' formula of `so3_exp` for w = dt (-u2, u1, 0)."""
    wx, wy = -dt * u[1], dt * u[0]
    a2 = wx**2 + wy**2
    a = sp.sqrt(a2)
    s1 = Sinc(a)
    s2 = sp.Rational(1, 2) * Sinc(a / 2) ** 2
    return sp.Matrix(
        [
            [1 + s2 * (wx * wx - a2), s2 * wx * wy, s1 * wy],
            [s2 * wx * wy, 1 + s2 * (wy * wy - a2), -s1 * wx],
            [-s1 * wy, s1 * wx, 1 - s2 * a2],
        ]
    )


def world_omega(u: np.ndarray) -> np.ndarray:
    """The world angular velocity omega = (-u2, u1, 0) of rolling rates u (..., 2) -> (..., 3)."""
    u = np.asarray(u, dtype=float)
    out = np.zeros(u.shape[:-1] + (3,))
    out[..., 0] = -u[..., 1]
    out[..., 1] = u[..., 0]
    return out


def roll_rotation(u: np.ndarray, dt: float) -> np.ndarray:
    """exp(dt omega^), omega = (-u2, u1, 0): the rotation of the ball over one held input u."""
    return so3_exp(dt * world_omega(u))


@dataclass(frozen=True)
class PlateBallParams(Params):
    """r: ball radius (m), > 0."""

    r: float = param(0.25, 0.0, None, closed=(False, True), doc="ball radius (m)")


class PlateBall(System):
    """A ball rolling without slipping or spinning on a plane (plate-ball system), exact flow."""

    name = "plate_ball"
    Params = PlateBallParams

    state_names = ("x", "y", "psi", "theta", "phi")
    input_names = ("roll_x", "roll_y")
    angle_mask = (False, False, True, True, True)

    def _build_symbolic(self) -> SymbolicModel:
        x, y, ps, th, ph = sp.symbols("x y psi theta phi", real=True)
        r = self.param_symbol("r")  # an exact decimal for the analysis, a symbol in the kernel
        G = sp.Matrix(
            [
                [r, 0],
                [0, r],
                [sp.tan(th) * sp.sin(ps), -sp.tan(th) * sp.cos(ps)],
                [sp.cos(ps), sp.sin(ps)],
                [sp.sin(ps) / sp.cos(th), -sp.cos(ps) / sp.cos(th)],
            ]
        )
        # columns: no slip along x, no slip along y, no spin (see the module docstring)
        A = sp.Matrix(
            [
                [1, 0, 0],
                [0, 1, 0],
                [0, 0, 1],
                [-r * sp.cos(ps), -r * sp.sin(ps), 0],
                [-r * sp.sin(ps) * sp.cos(th), r * sp.cos(ps) * sp.cos(th), -sp.sin(th)],
            ]
        )
        return SymbolicModel(q=(x, y, ps, th, ph), G=G, A=A)

    @property
    def has_drift(self) -> bool:
        return False

    # fast kernels -------------------------------------------------------------------
    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        r = float(self.params.r)
        cps, sps = np.cos(q[..., 2]), np.sin(q[..., 2])
        cth = np.cos(q[..., 3])
        tth = np.tan(q[..., 3])
        out = np.zeros(q.shape[:-1] + (5, 2))
        out[..., 0, 0] = r
        out[..., 1, 1] = r
        out[..., 2, 0] = tth * sps
        out[..., 2, 1] = -tth * cps
        out[..., 3, 0] = cps
        out[..., 3, 1] = sps
        out[..., 4, 0] = sps / cth
        out[..., 4, 1] = -cps / cth
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        r = float(self.params.r)
        cps, sps = np.cos(q[..., 2]), np.sin(q[..., 2])
        cth, sth = np.cos(q[..., 3]), np.sin(q[..., 3])
        out = np.zeros(q.shape[:-1] + (5, 3))
        out[..., 0, 0] = 1.0
        out[..., 1, 1] = 1.0
        out[..., 2, 2] = 1.0
        out[..., 3, 0] = -r * cps
        out[..., 3, 1] = -r * sps
        out[..., 4, 0] = -r * sps * cth
        out[..., 4, 1] = r * cps * cth
        out[..., 4, 2] = -sth
        return out

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        r = float(self.params.r)
        cps, sps = np.cos(q[..., 2]), np.sin(q[..., 2])
        cth, sth = np.cos(q[..., 3]), np.sin(q[..., 3])
        u1, u2 = u[..., 0], u[..., 1]
        spin = u1 * sps - u2 * cps  # = omega_x cos(psi) + omega_y sin(psi)
        out = np.empty(np.broadcast_shapes(q.shape, u.shape[:-1] + (5,)))
        out[..., 0] = r * u1
        out[..., 1] = r * u2
        out[..., 2] = sth * spin / cth
        out[..., 3] = u1 * cps + u2 * sps
        out[..., 4] = spin / cth
        return out

    # orientation ----------------------------------------------------------------------
    def rotation(self, q: np.ndarray) -> np.ndarray:
        """The ball's orientation R(q) in SO(3) (body to world), (..., n) -> (..., 3, 3)."""
        return euler_to_rotation(np.asarray(q, dtype=float)[..., 2:5])

    def from_rotation(self, xy: np.ndarray, R: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """The configuration with contact point xy (..., 2) and orientation R (..., 3, 3).

        Without `near`: the chart's angles, theta in [-pi/2, pi/2]. With `near` (configurations
        (..., n)): the angles on near's sheet of the double cover (psi + pi, pi - theta, phi + pi)
        ~ (psi, theta, phi), each the representative closest to near's (within pi), so that a
        short motion from near gives a continuous, unwrapped q: the solution of qdot = G(q) u,
        whose theta cannot cross cos(theta) = 0 without passing exactly through gimbal lock.
        """
        ang = rotation_to_euler(R)
        if near is not None:
            near = np.asarray(near, dtype=float)
            other = np.cos(near[..., 3]) < 0.0  # near lies on the sheet cos(theta) < 0
            if np.any(other):
                shift = np.where(other, math.pi, 0.0)
                ang = np.stack([ang[..., 0] + shift, np.where(other, math.pi - ang[..., 1], ang[..., 1]), ang[..., 2] + shift], axis=-1)
            ang = near[..., 2:5] + wrap_angle(ang - near[..., 2:5])
        xy = np.asarray(xy, dtype=float)
        batch = np.broadcast_shapes(xy.shape[:-1], ang.shape[:-1])
        out = np.empty(batch + (5,))
        out[..., :2] = xy
        out[..., 2:] = ang
        return out

    def flow(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Exact ZOH flow: straight rolling, p += r dt u, R <- exp(dt omega^) R (module docstring)."""
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        r = float(self.params.r)
        R = roll_rotation(u, dt) @ self.rotation(q)
        return self.from_rotation(q[..., :2] + (r * dt) * u, R, near=q)

    # goal frame -----------------------------------------------------------------------
    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Error (p - p_f, angles of R R_f^T).

        If R(t) solves Rdot = omega^ R, so does R(t) R_f^T with the same omega, and p - p_f has
        the same velocity as p: the error is itself a ball configuration with the same
        kinematics and inputs, at the origin exactly when q = q_f.
        """
        q = np.asarray(q, dtype=float)
        goal = np.asarray(goal, dtype=float)
        Re = self.rotation(q) @ np.swapaxes(self.rotation(goal), -1, -2)
        return self.from_rotation(q[..., :2] - goal[..., :2], Re)

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Inverse of `relative`: p = p_f + p_e, R = R_e R_f."""
        goal = np.asarray(goal, dtype=float)
        e = np.asarray(e, dtype=float)
        return self.from_rotation(goal[..., :2] + e[..., :2], self.rotation(e) @ self.rotation(goal))

    # chart validity -------------------------------------------------------------------------
    def singular(self, q: np.ndarray) -> np.ndarray:
        """|theta| >= pi/2 (theta wrapped): at gimbal lock (cos(theta) = 0, g1 and g2 undefined)
        or on the chart's second sheet (a valid but non-canonical reading of R, which the flow
        keeps; every state the env produces from a canonical start is canonical)."""
        q = np.asarray(q, dtype=float)
        return np.abs(wrap_angle(q[..., 3])) >= THETA_LIMIT

    def singular_reason(self) -> str:
        return "gimbal_lock"

    # the compiled step's view (nonholonomic_envs.kernels) -------------------------------------
    def flow_expr(self, q, u, dt):
        """`flow` as expressions: R = exp(dt omega^) R(q), p = p(q) + r dt u, and the angles of R
        on q's sheet (the second reading (psi + pi, pi - theta, phi + pi) where cos(theta) < 0),
        each continued from q's by q_k + wrap(angle - q_k), as `from_rotation(near=q)`."""
        r = self.param_symbol("r")
        R = roll_rotation_expr(u, dt) * euler_to_rotation_expr(q[2], q[3], q[4])
        psi, theta, phi = rotation_to_euler_expr(R)
        other = sp.cos(q[3]) < 0
        sheet = (
            sp.Piecewise((psi + sp.pi, other), (psi, True)),
            sp.Piecewise((sp.pi - theta, other), (theta, True)),
            sp.Piecewise((phi + sp.pi, other), (phi, True)),
        )
        return [q[0] + (r * dt) * u[0], q[1] + (r * dt) * u[1]] + [q[k] + Wrap(a - q[k]) for k, a in zip((2, 3, 4), sheet)]

    def relative_expr(self, q, goal):
        """`relative` as expressions: (p - p_f, the chart's angles of R(q) R(q_f)^T)."""
        Re = euler_to_rotation_expr(q[2], q[3], q[4]) * euler_to_rotation_expr(goal[2], goal[3], goal[4]).T
        return [q[0] - goal[0], q[1] - goal[1], *rotation_to_euler_expr(Re)]

    def singular_expr(self, q):
        return sp.Abs(Wrap(q[3])) >= sp.pi / 2

    def singular_condition(self) -> str:
        return "|theta| >= pi/2 (the body x axis vertical, where the Z-Y-X Euler chart fails)"


class PlateBallSecondOrder(SecondOrder):
    """The second-order model (7.43) of the plate-ball system, integrated on SO(3).

    x = (q, v), qdot = G(q) v, vdot = a (`SecondOrder`, the same symbolic model). Under a held
    acceleration a, v(t) = v0 + a t and p(t) = p0 + r (v0 t + a t^2 / 2) exactly, while
    R solves Rdot = omega(t)^ R with omega(t) = (-v2(t), v1(t), 0) turning in the horizontal
    plane: no closed form. Each of `substeps` substeps takes the fourth-order Magnus step
    R <- exp(Omega^) R, Omega = (h/2)(w1 + w2) + (sqrt(3)/12) h^2 (w2 x w1), with w1, w2 the
    angular velocities at the two Gauss points (Blanes, Casas, Oteo & Ros (2009), "The Magnus
    expansion and some of its applications", Phys. Rep. 470, section 5). R stays a rotation and
    the fields never blow up, unlike RK4 in the Euler chart near gimbal lock; the angles are
    read back after each substep, continuing psi and phi.

    The compiled step would integrate the Euler-chart model with RK4 instead, so this plant
    runs the numpy methods (`compiled = False`, `kernels.binding`).
    """

    compiled: ClassVar[bool] = False

    def flow(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        a = np.asarray(u, dtype=float)
        ball: PlateBall = self.system
        q, v = x[..., :5], x[..., 5:]
        batch = np.broadcast_shapes(q.shape[:-1], a.shape[:-1])
        h = dt / self.substeps
        c1, c2 = 0.5 - math.sqrt(3.0) / 6.0, 0.5 + math.sqrt(3.0) / 6.0
        R = ball.rotation(q)
        near = np.broadcast_to(q, batch + (5,))
        for k in range(self.substeps):
            w1 = world_omega(v + a * ((k + c1) * h))
            w2 = world_omega(v + a * ((k + c2) * h))
            omega = (0.5 * h) * (w1 + w2) + (math.sqrt(3.0) / 12.0 * h * h) * np.cross(w2, w1)
            R = so3_exp(omega) @ R
            near = ball.from_rotation(near[..., :2], R, near=near)
        p = q[..., :2] + float(ball.params.r) * (v * dt + a * (0.5 * dt * dt))
        out = np.empty(batch + (7,))
        out[..., :2] = p
        out[..., 2:5] = near[..., 2:5]
        out[..., 5:] = v + a * dt
        return out
