"""UnicycleDynamic-v0: point stabilization of the dynamic unicycle (section 7.7, force/torque level)."""

from __future__ import annotations

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.rendering import unicycle as unicycle_drawer
from nonholonomic_envs.systems.unicycle import Unicycle
from nonholonomic_envs.systems.unicycle_dynamic import UnicycleDynamics

__all__ = ["UnicycleDynamicEnv"]


class UnicycleDynamicEnv(NonholonomicEnv):
    r"""
    ## Description

    The unicycle of section 7.5.1 with mass m and moment of inertia J about the vertical
    axis, driven at the force level (De Luca & Oriolo, section 7.7, "Unicycle"): tau_1 is
    the driving force along the heading, tau_2 the steering torque. The Lagrangian model
    (7.40)-(7.41), B = diag(m, m, J), S(q) = G(q), with the rolling constraint (7.25),
    reduced as in section 7.6 (`systems.dynamics.reduce`, not hand-coded) gives the
    five-dimensional state-space model with x = (x, y, theta, v1, v2):

        xdot = v1 cos(theta),  ydot = v1 sin(theta),  thetadot = v2,
        v1dot = tau_1 / m,     v2dot = tau_2 / J.

    v1 is the forward speed and v2 the angular rate (the inputs of Unicycle-v0). The
    computed torque (7.42), here tau = (m a1, J a2), turns it into the second-order
    kinematic model (7.43), i.e. `Unicycle-v0` with `order=2`. The task is to bring the
    unicycle to rest at a goal pose q_f (default: the origin).

    The torques are held constant over each control period dt; the state is advanced with
    RK4 (4 substeps per period).

    ## Action Space

    `Box(-tau_max, tau_max, (2,), float32)`, default tau_max = (4.0, 0.8) (with the default
    m = 1 kg, J = 0.1 kg m^2 the same accelerations (4 m/s^2, 8 rad/s^2) as
    Unicycle-v0's default a_max at order 2). Out-of-bound actions are clipped; NaN/inf or
    wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | driving force tau_1 | -4.0 | 4.0 | N |
    | 1 | steering torque tau_2 | -0.8 | 0.8 | N m |

    ## Observation Space

    The pose error in the goal frame, e = (x_e, y_e, theta_e) with
    (x_e, y_e) = R(theta_f)^T (p - p_f) and theta_e = wrap(theta - theta_f), the angle
    encoded as (cos, sin), followed by the velocities (v1, v2). `Box(float32)` of shape (6,),
    or (6 + 2k,) with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | x_e: longitudinal position error (goal frame) | -2 sqrt(3) b | 2 sqrt(3) b | m |
    | 1 | y_e: lateral position error (goal frame) | -2 sqrt(3) b | 2 sqrt(3) b | m |
    | 2 | cos(theta_e) | -1 | 1 | |
    | 3 | sin(theta_e) | -1 | 1 | |
    | 4 | v1: forward speed | -Inf | Inf | m/s |
    | 5 | v2: angular rate | -Inf | Inf | rad/s |
    | 6.. | with `clock=True`: sin(w_i t), then cos(w_i t), for w_i in clock_frequencies | -1 | 1 | |

    (b = state_bound, default 10 m.)

    ## Rewards

    r = -dt (x_e^2 + y_e^2 + 0.5 theta_e^2 + 0.01 |tau / tau_max|^2 + 0.1 (v1^2 + v2^2)),
    weights set by `error_weights`, `input_weight` and `velocity_weight`. Leaving the arena
    adds -`out_of_bounds_penalty` (default 1000) once.

    ## Starting State

    x, y uniform in [-2, 2] m, theta uniform in [-pi, pi), at rest (v1 = v2 = 0), drawn with
    `self.np_random`; the goal is the origin. `reset(options={"state": s, "goal": qf})` sets
    either; s is a pose (x, y, theta) (at rest) or the full state (x, y, theta, v1, v2).

    ## Episode End

    * Termination: success (|(x_e, y_e)| < pos_tol = 0.05 m, |theta_e| < ang_tol = 0.1 rad
      and max(|v1|, |v2|) < vel_tol = 0.1) when `terminate_on_success` (default True); or
      |x| or |y| > state_bound (10 m), with `info["out_of_bounds"] = True`.
    * Truncation: 400 steps (20 s at dt = 0.05 s), set at registration.

    `info` has `error` (= |e|_2 with theta_e in rad), `is_success`, `t`, and after a step
    `out_of_bounds`.

    ## Arguments

    `gym.make("UnicycleDynamic-v0", m=1.0, J=0.1, dt=0.05, tau_max=(4.0, 0.8), clock=False,
    clock_frequencies=(1.0, 2.0), terminate_on_success=True, goal=None, goal_low=None,
    goal_high=None, start_low=None, start_high=None, pos_tol=0.05, ang_tol=0.1, vel_tol=0.1,
    state_bound=10.0, error_weights=None, input_weight=0.01, velocity_weight=0.1,
    out_of_bounds_penalty=1000.0, render_mode=None)`

    m (kg) and J (kg m^2) must be > 0. `order` may only be 2 (this is a dynamic model); the
    order-1 and order-2 bounds `u_max`, `a_max` are rejected (the action is tau). Invalid
    values raise `ValueError` naming the argument.
    """

    system_cls = Unicycle
    plant_cls = UnicycleDynamics
    orders = (2,)
    env_defaults = {"dt": 0.05, "tau_max": (4.0, 0.8), "render_extent": (-4.0, 4.0, -4.0, 4.0)}
    drawer = unicycle_drawer
