"""PlateBall-v0: point stabilization of the plate-ball system (a ball rolling on a plane)."""

from __future__ import annotations

from typing import Any

import numpy as np

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.rendering import plate_ball as plate_ball_drawer
from nonholonomic_envs.envs.tasks import PointStabilization, TaskConfig, uniform
from nonholonomic_envs.systems.base import System
from nonholonomic_envs.systems.plate_ball import THETA_LIMIT, PlateBall, PlateBallSecondOrder

__all__ = ["PlateBallEnv", "BallStabilization"]


class BallStabilization(PointStabilization):
    """Point stabilization with starts drawn uniformly on the ball's orientations.

    The start box is the same as `PointStabilization`'s, except that theta is drawn with
    density proportional to cos(theta) (sin(theta) uniform): in Z-Y-X angles that is the
    uniform (Haar) measure of SO(3) restricted to the box, so the default box
    (psi, phi in [-pi, pi), theta in [-pi/2, pi/2]) gives a uniformly random orientation rather
    than one crowded near gimbal lock. Random goals (`goal_low`/`goal_high`, or the
    goal-conditioned mode, which draws them from the start box) use the same measure.
    """

    theta_index = 3

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        return {"start_low": [-2.0, -2.0, -np.pi, -THETA_LIMIT, -np.pi], "start_high": [2.0, 2.0, np.pi, THETA_LIMIT, np.pi]}

    def __init__(self, system: System, config: TaskConfig | None = None, **kwargs: Any) -> None:
        super().__init__(system, config, **kwargs)
        i = self.theta_index
        boxes = [(self.start_low, "start_low"), (self.start_high, "start_high")]
        if self.goal_low is not None:
            boxes += [(self.goal_low, "goal_low"), (self.goal_high, "goal_high")]
        for v, name in boxes:
            if abs(v[i]) > THETA_LIMIT:
                raise ValueError(f"{name}[{i}] (theta) must lie in [-pi/2, pi/2], the Euler chart's range, got {v[i]!r}")

    def _haar_box(self, rng: np.random.Generator, low: np.ndarray, high: np.ndarray) -> np.ndarray:
        """Uniform in the box, except sin(theta) uniform: the Haar measure of SO(3) on the box."""
        i = self.theta_index
        low, high = low.copy(), high.copy()
        low[i], high[i] = np.sin(low[i]), np.sin(high[i])
        q = uniform(rng, low, high)
        q[i] = np.arcsin(q[i])
        return self.system.wrap(q)

    def sample_start(self, rng: np.random.Generator, goal: np.ndarray) -> np.ndarray:
        return self._haar_box(rng, self.start_low, self.start_high)

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray:
        if self.goal_low is None:
            return self.goal.copy()
        return self._haar_box(rng, self.goal_low, self.goal_high)


class PlateBallEnv(NonholonomicEnv):
    r"""
    ## Description

    The plate-ball system (Brockett & Dai 1992; Jurdjevic 1993): a ball of radius r between
    two horizontal plates, the lower one fixed, rolled without slipping and without spinning
    about the vertical by moving the upper plate; equivalently a ball rolling on the plane
    with a horizontal angular velocity. Not a system of chapter 7; see
    `nonholonomic_envs.systems.plate_ball` for the derivation. Configuration
    q = (x, y, psi, theta, phi): the contact point on the plane and the ball's orientation
    R = Rz(psi) Ry(theta) Rx(phi) in Z-Y-X Euler angles. With inputs u = (u1, u2), the rolling
    rates along x and y (world angular velocity omega = (-u2, u1, 0)),

        xdot = r u1,  ydot = r u2,  thetadot = u1 cos(psi) + u2 sin(psi),
        phidot = (u1 sin(psi) - u2 cos(psi)) / cos(theta),  psidot = sin(theta) phidot.

    n = 5, m = 2; the distribution is completely nonholonomic with growth vector (2, 3, 5)
    (Bor & Montgomery 2009). The task is to bring the ball to a goal position *and*
    orientation q_f (default: the origin, R = I).

    Inputs are held over each control period dt; the flow is exact (the ball rolls along a
    straight line about a fixed horizontal axis), for any dt.

    ## Action Space

    `Box(-u_max, u_max, (2,), float32)`, default u_max = (8.0, 8.0) (8 rad/s of rolling is
    2 m/s of the contact point for r = 0.25 m). Out-of-bound actions are clipped; NaN/inf or
    wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | rolling rate along x, u1 = omega_y | -8.0 | 8.0 | rad/s |
    | 1 | rolling rate along y, u2 = -omega_x | -8.0 | 8.0 | rad/s |

    ## Observation Space

    The error e = (x_e, y_e, psi_e, theta_e, phi_e): (x_e, y_e) = p - p_f and the Euler angles
    of R R_f^T. If R solves Rdot = omega^ R so does R R_f^T, so e is itself a ball
    configuration obeying the same kinematics with the same inputs, driven to the origin.
    Angles encoded as (cos, sin). `Box(float32)` of shape (8,), or (8 + 2k,) with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | x_e = x - x_f | -2 sqrt(5) b | 2 sqrt(5) b | m |
    | 1 | y_e = y - y_f | -2 sqrt(5) b | 2 sqrt(5) b | m |
    | 2, 3 | cos(psi_e), sin(psi_e) | -1 | 1 | |
    | 4, 5 | cos(theta_e), sin(theta_e) | -1 | 1 | |
    | 6, 7 | cos(phi_e), sin(phi_e) | -1 | 1 | |
    | 8.. | with `clock=True`: sin(w_i t), then cos(w_i t) | -1 | 1 | |

    (b = state_bound, default 10 m.) The Euler chart fails at |theta_e| = pi/2 (gimbal lock):
    near it psi_e and phi_e turn fast while the ball moves little.

    ## Rewards

    r = -dt (x_e^2 + y_e^2 + 0.5 (psi_e^2 + theta_e^2 + phi_e^2) + 0.01 |u / u_max|^2);
    weights set by `error_weights` and `input_weight`. Leaving the arena adds
    -`out_of_bounds_penalty` once.

    ## Starting State

    x, y uniform in [-2, 2] m and a uniformly random orientation (psi, phi uniform in
    [-pi, pi), sin(theta) uniform in [-1, 1]: the Haar measure of SO(3)); a `start_low`/
    `start_high` box keeps that density restricted to the box (theta bounds within
    [-pi/2, pi/2]). The goal is the origin; random goals (`goal_low`/`goal_high`, or
    `goal_conditioned=True`, which draws them from the start box) use the same measure.
    `reset(options={"state": q0, "goal": qf})` sets either (|theta| < pi/2 required).

    ## Episode End

    * Termination: success (|(x_e, y_e)| < pos_tol = 0.05 m and |psi_e|, |theta_e|, |phi_e| <
      ang_tol = 0.1 rad) when `terminate_on_success`; |x| or |y| > state_bound
      (`info["out_of_bounds"] = True`); or |theta| >= pi/2 (`info["gimbal_lock"] = True`,
      outside the chart; the exact flow reaches it only by passing exactly through it).
    * Truncation: 600 steps (30 s at dt = 0.05 s).

    ## Arguments

    `gym.make("PlateBall-v0", r=0.25, dt=0.05, u_max=(8.0, 8.0), clock=False, ...)` plus the
    task arguments of `Unicycle-v0` (goal, goal_low/high, start_low/high, pos_tol, ang_tol,
    state_bound, error_weights, input_weight, out_of_bounds_penalty). r (ball radius, m) must
    be > 0. Invalid values raise `ValueError` naming the argument.

    With `order=2`: the second-order kinematic model (7.43), state (q, v1, v2) with v_i the
    order-1 input u_i, action the accelerations (a1, a2) = (v1dot, v2dot) bounded by `a_max`
    (default (16, 16)), observation followed by (v1, v2), success also at rest; see
    `envs.core`. The orientation is integrated on SO(3) (fourth-order Magnus steps, 4 per
    period, `PlateBallSecondOrder`), not in the Euler chart, whose fields blow up at gimbal
    lock.
    """

    system_cls = PlateBall
    task_cls = BallStabilization
    env_defaults = {"dt": 0.05, "u_max": (8.0, 8.0), "render_extent": (-3.0, 3.0, -3.0, 3.0)}
    drawer = plate_ball_drawer

    @classmethod
    def make_plant(cls, system: System, order: int, **kwargs: Any) -> System:
        """Order 2: the model (7.43) with its orientation integrated on SO(3)."""
        if order == 2:
            return PlateBallSecondOrder(system)
        return super().make_plant(system, order, **kwargs)
