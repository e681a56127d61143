"""Car-like robot (bicycle model), chapter 7 section 7.5.1, Fig. 7.4.

q = (x, y, theta, phi): rear-axle midpoint, body heading, steering angle of the front wheel
(relative to the body). u = (u1, u2): driving velocity and steering velocity.

Two rolling constraints, one per wheel, with A(q)^T of section 7.5.1:

    A^T(q) = [ sin(theta)        -cos(theta)         0            0 ]
             [ sin(theta + phi)  -cos(theta + phi)   -l cos(phi)  0 ]

Rear-wheel drive, eq. (7.27) (the default, ``drive="rear"``):

    qdot = (cos(theta), sin(theta), tan(phi) / l, 0) u1 + (0, 0, 0, 1) u2,

with the control singularity phi = +-pi/2 where g1 blows up (the car jams). Front-wheel drive
(``drive="front"``, the model before (7.27) in section 7.5.1):

    qdot = (cos(theta) cos(phi), sin(theta) cos(phi), sin(phi) / l, 0) u1 + (0, 0, 0, 1) u2.

Steering stop. Real steering is mechanically limited, which is what makes the rear-drive
singularity irrelevant in practice (end of the car-like paragraph of section 7.5.1): here
|phi| <= phi_max < pi/2 is enforced by a stop. At the stop, a steering velocity pushing further
into it is zeroed (phidot = 0) while one pulling away acts normally; under a zero-order-hold
input the step is split exactly at the time the stop is reached. This is a unilateral
constraint (section 7.1 excludes them from the chapter's analysis); G(q) itself is the
chapter's, and only `qdot`/`flow` apply the stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import sympy as sp

from nonholonomic_envs.systems.base import Params, SymbolicModel, System, param
from nonholonomic_envs.systems.se2 import se2_compose, se2_relative, se2_relative_expr

__all__ = ["CarLike", "CarLikeParams", "DRIVES", "rk4_variable", "flow_with_steering_stop", "apply_steering_stop"]

DRIVES = ("rear", "front")


def rk4_variable(rhs: Callable[[np.ndarray], np.ndarray], x: np.ndarray, duration: np.ndarray, substeps: int) -> np.ndarray:
    """RK4 over a per-row duration (shape (...,) broadcastable to x[..., 0]); rows with 0 stay put."""
    h = (np.asarray(duration, dtype=float) / substeps)[..., None]
    for _ in range(substeps):
        k1 = rhs(x)
        k2 = rhs(x + 0.5 * h * k1)
        k3 = rhs(x + 0.5 * h * k2)
        k4 = rhs(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


def apply_steering_stop(qd: np.ndarray, q: np.ndarray, u2: np.ndarray, phi_index: int, phi_max: float) -> np.ndarray:
    """Zero phidot where the steering input pushes into the stop |phi| = phi_max."""
    phi = q[..., phi_index]
    blocked = ((phi >= phi_max) & (u2 > 0)) | ((phi <= -phi_max) & (u2 < 0))
    if np.any(blocked):
        qd = np.array(qd, copy=True)
        qd[..., phi_index] = np.where(blocked, 0.0, qd[..., phi_index])
    return qd


def flow_with_steering_stop(
    free_qdot: Callable[[np.ndarray, np.ndarray], np.ndarray],
    q: np.ndarray,
    u: np.ndarray,
    dt: float,
    phi_index: int,
    phi_max: float,
    substeps: int,
) -> np.ndarray:
    """ZOH flow of qdot = G(q) u with the steering stop, batched.

    phi is linear in t until it reaches +-phi_max at t_hit = (+-phi_max - phi0) / u2; the step
    is integrated with RK4 on [0, min(t_hit, dt)] under u and on the rest with u2 = 0.
    `free_qdot(q, u)` is the model's right-hand side without the stop.
    """
    q = np.asarray(q, dtype=float)
    u = np.asarray(u, dtype=float)
    batch = np.broadcast_shapes(q.shape[:-1], u.shape[:-1])
    q = np.broadcast_to(q, batch + q.shape[-1:])
    u = np.broadcast_to(u, batch + u.shape[-1:])
    phi0, u2 = q[..., phi_index], u[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hit = np.where(u2 > 0, (phi_max - phi0) / u2, np.where(u2 < 0, (-phi_max - phi0) / u2, np.inf))
    t1 = np.clip(t_hit, 0.0, dt)
    if np.all(t1 >= dt):
        return rk4_variable(lambda x: free_qdot(x, u), q, np.full(batch, dt), substeps)
    x = rk4_variable(lambda x: free_qdot(x, u), q, t1, substeps)
    hit = t1 < dt
    # phi is affine in t, so it sits on the stop up to rounding: put it there exactly
    x[..., phi_index] = np.where(hit, np.sign(u2) * phi_max, x[..., phi_index])
    u_stop = np.array(u, copy=True)
    u_stop[..., 1] = np.where(hit, 0.0, u2)
    return rk4_variable(lambda y: free_qdot(y, u_stop), x, dt - t1, substeps)


@dataclass(frozen=True)
class CarLikeParams(Params):
    """l: wheelbase (distance between the axles, m) > 0; phi_max: steering stop (rad) in (0, pi/2)."""

    l: float = param(0.5, 0.0, None, closed=(False, True), doc="wheelbase (m)")
    phi_max: float = param(math.pi / 4, 0.0, math.pi / 2, closed=(False, False), doc="steering stop (rad)")


class CarLike(System):
    """Car-like robot, rear-wheel (7.27) or front-wheel drive, with a steering stop."""

    name = "car_like"
    Params = CarLikeParams

    state_names = ("x", "y", "theta", "phi")
    input_names = ("v", "phidot")
    angle_mask = (False, False, True, True)

    def __init__(self, params: CarLikeParams | None = None, *, drive: str = "rear", **kwargs: Any) -> None:
        if drive not in DRIVES:
            raise ValueError(f"drive must be one of {list(DRIVES)}, got {drive!r}")
        self.drive = drive
        super().__init__(params, **kwargs)

    def _build_symbolic(self) -> SymbolicModel:
        x, y, th, ph = sp.symbols("x y theta phi", real=True)
        l = self.param_symbol("l")
        if self.drive == "rear":
            g1 = [sp.cos(th), sp.sin(th), sp.tan(ph) / l, 0]
        else:
            g1 = [sp.cos(th) * sp.cos(ph), sp.sin(th) * sp.cos(ph), sp.sin(ph) / l, 0]
        G = sp.Matrix([[g1[0], 0], [g1[1], 0], [g1[2], 0], [g1[3], 1]])
        AT = sp.Matrix([[sp.sin(th), -sp.cos(th), 0, 0], [sp.sin(th + ph), -sp.cos(th + ph), -l * sp.cos(ph), 0]])
        return SymbolicModel(q=(x, y, th, ph), G=G, A=AT.T)

    @property
    def has_drift(self) -> bool:
        return False

    # fast kernels -------------------------------------------------------------------
    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        l = float(self.params.l)
        th, ph = q[..., 2], q[..., 3]
        out = np.zeros(q.shape[:-1] + (4, 2))
        if self.drive == "rear":
            out[..., 0, 0] = np.cos(th)
            out[..., 1, 0] = np.sin(th)
            out[..., 2, 0] = np.tan(ph) / l
        else:
            cph = np.cos(ph)
            out[..., 0, 0] = np.cos(th) * cph
            out[..., 1, 0] = np.sin(th) * cph
            out[..., 2, 0] = np.sin(ph) / l
        out[..., 3, 1] = 1.0
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        l = float(self.params.l)
        th, ph = q[..., 2], q[..., 3]
        out = np.zeros(q.shape[:-1] + (4, 2))
        out[..., 0, 0] = np.sin(th)
        out[..., 1, 0] = -np.cos(th)
        out[..., 0, 1] = np.sin(th + ph)
        out[..., 1, 1] = -np.cos(th + ph)
        out[..., 2, 1] = -l * np.cos(ph)
        return out

    def free_qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """G(q) u of the chapter's model, without the steering stop."""
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        l = float(self.params.l)
        th, ph, u1 = q[..., 2], q[..., 3], u[..., 0]
        out = np.empty(np.broadcast_shapes(q.shape, u.shape[:-1] + (4,)))
        if self.drive == "rear":
            out[..., 0] = u1 * np.cos(th)
            out[..., 1] = u1 * np.sin(th)
            out[..., 2] = u1 * np.tan(ph) / l
        else:
            cph = np.cos(ph)
            out[..., 0] = u1 * np.cos(th) * cph
            out[..., 1] = u1 * np.sin(th) * cph
            out[..., 2] = u1 * np.sin(ph) / l
        out[..., 3] = u[..., 1]
        return out

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Right-hand side with the steering stop applied (phidot = 0 into the stop)."""
        return apply_steering_stop(self.free_qdot(q, u), np.asarray(q, dtype=float), np.asarray(u, dtype=float)[..., 1], 3, float(self.params.phi_max))

    def flow(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """ZOH step with the steering stop (`flow_with_steering_stop`), the numpy reference of
        the compiled step's flow (`kernels.step`, generated from the sympy model)."""
        return flow_with_steering_stop(self.free_qdot, q, u, dt, 3, float(self.params.phi_max), self.substeps)

    # goal frame, singularity ------------------------------------------------------------
    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Rear-axle pose in the goal frame (SE(2)); phi - phi_f (phi is body-relative)."""
        return se2_relative(q, goal, heading_index=2, wrapped=(3,))

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        return se2_compose(goal, e, heading_index=2, wrapped=(3,))

    # the compiled step's view (nonholonomic_envs.kernels) -------------------------------------
    def kernel_structure(self) -> tuple:
        return super().kernel_structure() + (self.drive,)

    def steering_stop(self) -> tuple[int, int, str]:
        return (3, 1, "phi_max")

    def relative_expr(self, q, goal):
        return se2_relative_expr(q, goal, heading_index=2, wrapped=(3,))

    def singular_expr(self, q):
        return sp.Abs(q[3]) >= sp.pi / 2 if self.drive == "rear" else None

    def singular(self, q: np.ndarray) -> np.ndarray:
        """Rear drive: |phi| >= pi/2, where g1 of (7.27) blows up. Front drive: none."""
        q = np.asarray(q, dtype=float)
        if self.drive == "rear":
            return np.abs(q[..., 3]) >= math.pi / 2
        return np.zeros(q.shape[:-1], dtype=bool)

    def singular_reason(self) -> str:
        return "steering_singularity"

    def singular_condition(self) -> str:
        return "|phi| >= pi/2 (rear drive)" if self.drive == "rear" else ""

    def __repr__(self) -> str:
        return f"CarLike({self.params!r}, drive={self.drive!r})"
