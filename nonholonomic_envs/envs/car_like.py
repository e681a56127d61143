"""CarLike-v0: point stabilization of the car-like robot (section 7.5.1, eq. (7.27))."""

from __future__ import annotations

from typing import Any

import numpy as np

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.observation import encode_angles
from nonholonomic_envs.envs.rendering import car_like as car_like_drawer
from nonholonomic_envs.envs.tasks import PointStabilization, _as_vector
from nonholonomic_envs.systems.base import System
from nonholonomic_envs.systems.car_like import CarLike

__all__ = ["CarLikeEnv", "SteeredStabilization"]


class SteeredStabilization(PointStabilization):
    """Point stabilization of a steered vehicle (steering angle with a stop |phi| <= phi_max).

    Differences from `PointStabilization`:
    * start and goal states must satisfy |phi| <= phi_max (checked at make/reset);
    * the observation appends the *shape* angles (cos, sin) after the goal-frame error: the
      coordinates G(q) depends on that the SE(2) symmetry does not act on (the body-relative
      steering angle phi; for the N-trailer also theta_i - theta_{i-1}). With them the
      observation determines the dynamics of the error even when the goal is not straight.
    """

    phi_index = 3
    start_phi = 0.3  # default |phi| range of the start distribution (rad)

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        sp = min(cls.start_phi, float(system.params.phi_max))
        return {"start_low": [-2.0, -2.0, -np.pi, -sp], "start_high": [2.0, 2.0, np.pi, sp]}

    def __init__(self, system: System, config=None, **kwargs: Any) -> None:
        super().__init__(system, config, **kwargs)
        self.phi_max = float(system.params.phi_max)
        i = self.phi_index
        if max(abs(self.start_low[i]), abs(self.start_high[i])) > self.phi_max:
            raise ValueError(
                f"start_low/start_high of phi must lie within the steering stop phi_max={self.phi_max:g}, got [{self.start_low[i]:g}, {self.start_high[i]:g}]"
            )
        self._check_phi(self.goal, "goal")
        if self.goal_low is not None and max(abs(self.goal_low[i]), abs(self.goal_high[i])) > self.phi_max:
            raise ValueError(f"goal_low/goal_high of phi must lie within the steering stop phi_max={self.phi_max:g}")

    def _check_phi(self, q: np.ndarray, name: str) -> None:
        phi = float(q[self.phi_index])
        if abs(phi) > self.phi_max:
            raise ValueError(f"{name}: steering angle phi={phi:g} is beyond the steering stop (|phi| <= phi_max={self.phi_max:g} required)")

    def validate_state(self, q: Any, name: str) -> np.ndarray:
        # the stop first: it is the binding limit (phi = +-pi/2, the rear-drive singularity, is beyond it)
        q = _as_vector(name, q, self.system.n)
        self._check_phi(q, name)
        return super().validate_state(q, name)

    def shape(self, q: np.ndarray) -> np.ndarray:
        """Shape angles (..., k): here the steering angle phi."""
        return np.asarray(q, dtype=float)[..., self.phi_index : self.phi_index + 1]

    def kernel_shape_expr(self, q):
        return [q[self.phi_index]]

    @property
    def obs_dim(self) -> int:
        return super().obs_dim + 2 * self.shape(np.zeros(self.system.n)).shape[-1]

    def observe(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        s = self.shape(q)
        return np.concatenate([super().observe(q, goal), encode_angles(s, (True,) * s.shape[-1])], axis=-1)

    def obs_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = super().obs_bounds()
        k = 2 * self.shape(np.zeros(self.system.n)).shape[-1]
        return np.concatenate([lo, -np.ones(k)]), np.concatenate([hi, np.ones(k)])


class CarLikeEnv(NonholonomicEnv):
    r"""
    ## Description

    The car-like robot (bicycle model) of De Luca & Oriolo, section 7.5.1, Fig. 7.4, with
    configuration q = (x, y, theta, phi): rear-axle midpoint, body heading and steering
    angle of the front wheel. Rear-wheel drive (default), eq. (7.27):

        xdot = cos(theta) u1,  ydot = sin(theta) u1,  thetadot = tan(phi) u1 / l,  phidot = u2;

    with `drive="front"` the front-wheel-drive model of section 7.5.1:

        xdot = cos(theta) cos(phi) u1,  ydot = sin(theta) cos(phi) u1,  thetadot = sin(phi) u1 / l.

    u1 is the driving velocity (of the rear wheel, or of the front wheel for `drive="front"`),
    u2 the steering velocity. Both wheels roll without slipping: A^T(q) qdot = 0 with the
    chapter's 2 x 4 constraint matrix.

    **Steering stop.** The steering angle is mechanically limited to |phi| <= phi_max < pi/2:
    when phi reaches +-phi_max, a steering velocity pushing further is zeroed (phidot = 0)
    while one pulling back acts normally; a step is split exactly at the time the stop is
    reached. So the rear-drive singularity phi = +-pi/2 (where g1 of (7.27) blows up and the
    car jams, section 7.5.1) is part of the model (`system.singular`, reason
    "steering_singularity") but unreachable; states beyond the stop are rejected by `reset`.

    The task is to park the car at a goal configuration q_f (default: the origin, wheels
    straight). Integration: RK4 with 4 substeps per control period (two pieces when the stop
    is hit).

    ## Action Space

    `Box(-u_max, u_max, (2,), float32)`, default u_max = (2.0, 2.0). Out-of-bound actions are
    clipped; NaN/inf or wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | driving velocity u1 | -2.0 | 2.0 | m/s |
    | 1 | steering velocity u2 = phidot | -2.0 | 2.0 | rad/s |

    ## Observation Space

    The error in the goal frame, e = (x_e, y_e, theta_e, phi_e) with (x_e, y_e) =
    R(theta_f)^T (p - p_f), theta_e = wrap(theta - theta_f), phi_e = phi - phi_f, followed by
    the absolute steering angle phi (the dynamics depend on it, and SE(2) does not act on it).
    Angles encoded as (cos, sin). `Box(float32)` of shape (8,), or (8 + 2k,) with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | x_e: longitudinal error (goal frame) | -4 b | 4 b | m |
    | 1 | y_e: lateral error (goal frame) | -4 b | 4 b | m |
    | 2, 3 | cos(theta_e), sin(theta_e) | -1 | 1 | |
    | 4, 5 | cos(phi_e), sin(phi_e) | -1 | 1 | |
    | 6, 7 | cos(phi), sin(phi) | -1 | 1 | |
    | 8.. | with `clock=True`: sin(w_i t), then cos(w_i t) | -1 | 1 | |

    (b = state_bound, default 10 m.)

    ## Rewards

    r = -dt (x_e^2 + y_e^2 + 0.5 theta_e^2 + 0.5 phi_e^2 + 0.01 |u / u_max|^2); weights set by
    `error_weights` and `input_weight`. Leaving the arena adds -`out_of_bounds_penalty` once.

    ## Starting State

    x, y uniform in [-2, 2] m, theta uniform in [-pi, pi), phi uniform in
    [-min(0.3, phi_max), min(0.3, phi_max)]; the goal is the origin.
    `reset(options={"state": q0, "goal": qf})` sets either (|phi| <= phi_max required).

    ## Episode End

    * Termination: success (|(x_e, y_e)| < pos_tol = 0.05 m, |theta_e|, |phi_e| < ang_tol =
      0.1 rad) when `terminate_on_success`; |x| or |y| > state_bound (`info["out_of_bounds"]`).
    * Truncation: 600 steps (30 s at dt = 0.05 s).

    ## Arguments

    `gym.make("CarLike-v0", drive="rear", l=0.5, phi_max=pi/4, dt=0.05, u_max=(2.0, 2.0), ...)`
    plus the task arguments of `Unicycle-v0`. drive in {"rear", "front"}; l (wheelbase, m) > 0;
    phi_max (rad) in (0, pi/2). Invalid values raise `ValueError` naming the argument.

    With `order=2`: the second-order kinematic model (7.43), state (q, v1, v2) with v_i the
    order-1 input u_i, action the accelerations (a1, a2) = (v1dot, v2dot) bounded by `a_max`
    (default (4, 4)), observation followed by (v1, v2), success also at rest; see `envs.core`.
    """

    system_cls = CarLike
    task_cls = SteeredStabilization
    system_kwargs = ("drive",)
    env_defaults = {"dt": 0.05, "u_max": (2.0, 2.0), "render_extent": (-3.5, 3.5, -3.5, 3.5)}
    drawer = car_like_drawer

    def agent_constants(self) -> dict[str, Any]:
        return {"drive": self.system.drive, "shape_angles": ("phi",)}
