"""N-trailer robot, chapter 7 section 7.5.1, Fig. 7.5, model (7.28).

A rear-wheel-drive car (wheelbase l) towing N one-axle trailers, each hooked to the axle
midpoint of the previous body (zero hooking); l_i is the hinge-to-hinge length of trailer i.

q = (x, y, phi, theta_0, theta_1, ..., theta_N) in R^(N+4): rear-axle midpoint of the car,
steering angle, car heading theta_0 = theta, and trailer headings (all w.r.t. the x axis).
u = (u1, u2): rear-wheel driving velocity and front-wheel steering velocity.

Constraints (section 7.5.1), with the trailer axle midpoints
x_i = x - sum_{j<=i} l_j cos(theta_j), y_i = y - sum_{j<=i} l_j sin(theta_j):

    xdot sin(theta_0 + phi) - ydot cos(theta_0 + phi) - thetadot_0 l cos(phi) = 0
    xdot sin(theta_0)       - ydot cos(theta_0)                               = 0
    xdot sin(theta_i) - ydot cos(theta_i) + sum_{j<=i} thetadot_j l_j cos(theta_i - theta_j) = 0.

Derivation of G used here (independently of the printed (7.28)): the axle midpoint of body
i-1 moves along its heading with speed v_{i-1} (v_0 = u1); body i's no-slip constraint gives

    thetadot_i = (v_{i-1} / l_i) sin(theta_{i-1} - theta_i),   v_i = v_{i-1} cos(theta_{i-1} - theta_i),

i.e. thetadot_i = -(1/l_i) prod_{j<i} cos(theta_j - theta_{j-1}) sin(theta_i - theta_{i-1}) u1,
which is (7.28); `tests/systems/test_kinematic_models.py` checks the two agree symbolically and that
the columns span the nullspace of the chapter's A^T.

Jackknife: at |theta_i - theta_{i-1}| = pi/2 the factor cos(theta_i - theta_{i-1}) of (7.28)
vanishes, so trailer i's axle stops and every trailer behind it is no longer driven; beyond it,
backing up folds the train. `singular(q)` flags |wrap(theta_i - theta_{i-1})| >=
jackknife_angle (default pi/2) for any i = 1..N, with reason "jackknife".

The steering angle has the same stop |phi| <= phi_max < pi/2 as `CarLike` (see there), so the
rear-drive singularity phi = +-pi/2 of the towing car is never reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from nonholonomic_envs.kernels.codegen import Wrap
from nonholonomic_envs.systems.base import Params, SymbolicModel, System, param, wrap_angle
from nonholonomic_envs.systems.car_like import apply_steering_stop, flow_with_steering_stop
from nonholonomic_envs.systems.se2 import se2_compose, se2_relative, se2_relative_expr

__all__ = ["NTrailer", "NTrailerParams"]


@dataclass(frozen=True)
class NTrailerParams(Params):
    """l: car wheelbase (m) > 0; l_i: trailer hinge-to-hinge lengths (m) > 0, one number for
    all trailers or one per trailer; phi_max: steering stop in (0, pi/2); jackknife_angle:
    relative angle (rad) in (0, pi) at which the episode ends."""

    l: float = param(0.5, 0.0, None, closed=(False, True), doc="car wheelbase (m)")
    l_i: float | tuple[float, ...] = param(0.5, 0.0, None, closed=(False, True), doc="trailer hinge-to-hinge length(s) (m)",
                                         sequence=True)
    phi_max: float = param(math.pi / 4, 0.0, math.pi / 2, closed=(False, False), doc="steering stop (rad)")
    jackknife_angle: float = param(math.pi / 2, 0.0, math.pi, closed=(False, False), doc="relative angle ending the episode (rad)")

    def __post_init__(self) -> None:
        if isinstance(self.l_i, (list, tuple, np.ndarray)):
            object.__setattr__(self, "l_i", tuple(float(v) if isinstance(v, (int, float, np.floating, np.integer)) else v for v in self.l_i))
        super().__post_init__()

    def trailer_lengths(self, n_trailers: int) -> tuple[float, ...]:
        """(l_1, ..., l_N): a scalar l_i is used for every trailer."""
        if isinstance(self.l_i, tuple):
            if len(self.l_i) != n_trailers:
                raise ValueError(f"l_i must be one length or {n_trailers} lengths (one per trailer), got {len(self.l_i)}")
            return self.l_i
        return (float(self.l_i),) * n_trailers


class NTrailer(System):
    """Car with N zero-hooked trailers (7.28), steering stop, jackknife detection."""

    name = "n_trailer"
    Params = NTrailerParams

    def __init__(self, params: NTrailerParams | None = None, *, n_trailers: int = 2, **kwargs: Any) -> None:
        if isinstance(n_trailers, bool) or not isinstance(n_trailers, (int, np.integer)) or n_trailers < 0:
            raise ValueError(f"n_trailers must be an integer >= 0, got {n_trailers!r}")
        self.n_trailers = int(n_trailers)
        super().__init__(params, **kwargs)
        self.lengths = np.asarray(self.params.trailer_lengths(self.n_trailers), dtype=float)
        N = self.n_trailers
        self._state_names = ("x", "y", "phi") + tuple(f"theta_{i}" for i in range(N + 1))
        self._angle_mask = (False, False) + (True,) * (N + 2)
        # phi and theta_1..theta_N are differenced (wrapped); theta_0 is the SE(2) heading
        self._wrapped = (2,) + tuple(range(4, N + 4))

    @property
    def state_names(self) -> tuple[str, ...]:
        return self._state_names

    @property
    def input_names(self) -> tuple[str, ...]:
        return ("v", "phidot")

    @property
    def angle_mask(self) -> tuple[bool, ...]:
        return self._angle_mask

    @property
    def has_drift(self) -> bool:
        return False

    # symbolic model ---------------------------------------------------------------------
    def _build_symbolic(self) -> SymbolicModel:
        N = self.n_trailers
        x, y, ph = sp.symbols("x y phi", real=True)
        th = sp.symbols(f"theta_0:{N + 1}", real=True)
        l = self.param_symbol("l")
        li = [self.param_symbol(f"l_{i}", v) for i, v in enumerate(self.lengths, start=1)]
        g1 = [sp.cos(th[0]), sp.sin(th[0]), sp.Integer(0), sp.tan(ph) / l]
        v = sp.Integer(1)  # v_{i-1} / u1
        for i in range(1, N + 1):
            g1.append(v * sp.sin(th[i - 1] - th[i]) / li[i - 1])
            v = v * sp.cos(th[i - 1] - th[i])
        g2 = [0, 0, 1] + [0] * (N + 1)
        G = sp.Matrix.hstack(sp.Matrix(g1), sp.Matrix(g2))
        rows = [
            [sp.sin(th[0] + ph), -sp.cos(th[0] + ph), 0, -l * sp.cos(ph)] + [0] * N,
            [sp.sin(th[0]), -sp.cos(th[0]), 0, 0] + [0] * N,
        ]
        for i in range(1, N + 1):
            rows.append([sp.sin(th[i]), -sp.cos(th[i]), 0, 0] + [li[j - 1] * sp.cos(th[i] - th[j]) if j <= i else 0 for j in range(1, N + 1)])
        A = sp.Matrix(rows).T
        return SymbolicModel(q=(x, y, ph) + tuple(th), G=G, A=A)

    # fast kernels ------------------------------------------------------------------------
    def _g1(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        N = self.n_trailers
        out = np.zeros(q.shape)
        th0 = q[..., 3]
        out[..., 0] = np.cos(th0)
        out[..., 1] = np.sin(th0)
        out[..., 3] = np.tan(q[..., 2]) / float(self.params.l)
        v = np.ones(q.shape[:-1])
        for i in range(1, N + 1):
            d = q[..., 2 + i] - q[..., 3 + i]  # theta_{i-1} - theta_i
            out[..., 3 + i] = v * np.sin(d) / self.lengths[i - 1]
            v = v * np.cos(d)
        return out

    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        out = np.zeros(q.shape[:-1] + (self.n, 2))
        out[..., :, 0] = self._g1(q)
        out[..., 2, 1] = 1.0
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        N = self.n_trailers
        out = np.zeros(q.shape[:-1] + (self.n, N + 2))
        ph, th0 = q[..., 2], q[..., 3]
        out[..., 0, 0] = np.sin(th0 + ph)
        out[..., 1, 0] = -np.cos(th0 + ph)
        out[..., 3, 0] = -float(self.params.l) * np.cos(ph)
        out[..., 0, 1] = np.sin(th0)
        out[..., 1, 1] = -np.cos(th0)
        for i in range(1, N + 1):
            thi = q[..., 3 + i]
            out[..., 0, 1 + i] = np.sin(thi)
            out[..., 1, 1 + i] = -np.cos(thi)
            for j in range(1, i + 1):
                out[..., 3 + j, 1 + i] = self.lengths[j - 1] * np.cos(thi - q[..., 3 + j])
        return out

    def free_qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """G(q) u of (7.28), without the steering stop."""
        u = np.asarray(u, dtype=float)
        qd = self._g1(q) * u[..., 0:1]
        qd = np.array(np.broadcast_to(qd, np.broadcast_shapes(qd.shape, u.shape[:-1] + (self.n,))), copy=True)
        qd[..., 2] = u[..., 1]
        return qd

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Right-hand side with the steering stop applied (phidot = 0 into the stop)."""
        return apply_steering_stop(self.free_qdot(q, u), np.asarray(q, dtype=float), np.asarray(u, dtype=float)[..., 1], 2, float(self.params.phi_max))

    def flow(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        return flow_with_steering_stop(self.free_qdot, q, u, dt, 2, float(self.params.phi_max), self.substeps)

    # geometry -----------------------------------------------------------------------------
    def axle_points(self, q: np.ndarray) -> np.ndarray:
        """Axle midpoints (x_i, y_i), i = 0..N (i = 0: the car's rear axle), shape (..., N+1, 2)."""
        q = np.asarray(q, dtype=float)
        N = self.n_trailers
        th = q[..., 4 : 4 + N]  # theta_1..theta_N
        steps = -self.lengths[:, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)  # (..., N, 2)
        offsets = np.concatenate([np.zeros(q.shape[:-1] + (1, 2)), np.cumsum(steps, axis=-2)], axis=-2)
        return q[..., None, :2] + offsets

    def relative_angles(self, q: np.ndarray) -> np.ndarray:
        """wrap(theta_i - theta_{i-1}), i = 1..N, shape (..., N)."""
        th = np.asarray(q, dtype=float)[..., 3:]
        return wrap_angle(np.diff(th, axis=-1))

    # goal frame, singularity ------------------------------------------------------------------
    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Car pose in the goal car frame (SE(2), heading theta_0); every other angle differenced."""
        return se2_relative(q, goal, heading_index=3, wrapped=self._wrapped)

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        return se2_compose(goal, e, heading_index=3, wrapped=self._wrapped)

    # the compiled step's view (nonholonomic_envs.kernels) -------------------------------------
    def kernel_structure(self) -> tuple:
        return super().kernel_structure() + (self.n_trailers,)

    def steering_stop(self) -> tuple[int, int, str]:
        return (2, 1, "phi_max")

    def relative_expr(self, q, goal):
        return se2_relative_expr(q, goal, heading_index=3, wrapped=self._wrapped)

    def singular_expr(self, q):
        if self.n_trailers == 0:
            return None
        ja = self.param_symbol("jackknife_angle")
        return sp.Or(*[sp.Abs(Wrap(q[i] - q[i - 1])) >= ja for i in range(4, self.n_trailers + 4)])

    def singular(self, q: np.ndarray) -> np.ndarray:
        """Jackknife: some |wrap(theta_i - theta_{i-1})| >= jackknife_angle."""
        q = np.asarray(q, dtype=float)
        if self.n_trailers == 0:
            return np.zeros(q.shape[:-1], dtype=bool)
        return np.any(np.abs(self.relative_angles(q)) >= float(self.params.jackknife_angle), axis=-1)

    def singular_reason(self) -> str:
        return "jackknife"

    def singular_condition(self) -> str:
        return f"some |wrap(theta_i - theta_(i-1))| >= jackknife_angle={float(self.params.jackknife_angle):g}"

    def __repr__(self) -> str:
        return f"NTrailer({self.params!r}, n_trailers={self.n_trailers})"
