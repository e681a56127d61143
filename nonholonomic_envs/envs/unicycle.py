"""Unicycle-v0: point stabilization of the kinematic unicycle (section 7.5.1, eq. (7.26))."""

from __future__ import annotations

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.rendering import unicycle as unicycle_drawer
from nonholonomic_envs.systems.unicycle import Unicycle

__all__ = ["UnicycleEnv"]


class UnicycleEnv(NonholonomicEnv):
    r"""
    ## Description

    The kinematic unicycle of De Luca & Oriolo, section 7.5.1, eq. (7.26): a wheel rolling
    without slipping on the plane, with configuration q = (x, y, theta) and inputs the
    driving velocity v and the steering velocity w:

        xdot = v cos(theta),   ydot = v sin(theta),   thetadot = w.

    The rolling constraint (7.25) is xdot sin(theta) - ydot cos(theta) = 0. The task is to
    stabilize the unicycle at a goal pose q_f (default: the origin). By Brockett's theorem
    (Proposition 3 of section 7.8) no smooth static feedback u = alpha(q) does this; see the
    `clock` option.

    The inputs are held constant over each control period dt and the state is advanced with
    the exact zero-order-hold flow (a circular arc; exact also as w -> 0).

    ## Action Space

    `Box(-u_max, u_max, (2,), float32)`, default u_max = (2.0, 4.0). Out-of-bound actions are
    clipped; NaN/inf or wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | driving velocity v = u1 | -2.0 | 2.0 | m/s |
    | 1 | steering velocity w = u2 | -4.0 | 4.0 | rad/s |

    ## Observation Space

    The pose error in the goal frame, e = (x_e, y_e, theta_e) with
    (x_e, y_e) = R(theta_f)^T (p - p_f) and theta_e = wrap(theta - theta_f), the angle
    encoded as (cos, sin). `Box(float32)` of shape (4,), or (4 + 2k,) with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | x_e: longitudinal position error (goal frame) | -2 sqrt(3) b | 2 sqrt(3) b | m |
    | 1 | y_e: lateral position error (goal frame) | -2 sqrt(3) b | 2 sqrt(3) b | m |
    | 2 | cos(theta_e) | -1 | 1 | |
    | 3 | sin(theta_e) | -1 | 1 | |
    | 4.. | with `clock=True`: sin(w_i t), then cos(w_i t), for w_i in clock_frequencies | -1 | 1 | |

    (b = state_bound, default 10 m.)

    ## Rewards

    r = -dt (x_e^2 + y_e^2 + 0.5 theta_e^2 + 0.01 |u / u_max|^2), with theta_e wrapped; weights
    set by `error_weights` and `input_weight`. Leaving the arena adds -`out_of_bounds_penalty`
    (default 1000) once.

    ## Starting State

    x, y uniform in [-2, 2] m, theta uniform in [-pi, pi), drawn with `self.np_random`; the
    goal is the origin. `reset(options={"state": q0, "goal": qf})` sets either.

    ## Episode End

    * Termination: success (|(x_e, y_e)| < pos_tol = 0.05 m and |theta_e| < ang_tol = 0.1 rad)
      when `terminate_on_success` (default True); or |x| or |y| > state_bound (10 m), with
      `info["out_of_bounds"] = True`.
    * Truncation: 400 steps (20 s at dt = 0.05 s), set at registration.

    `info` has `error` (= |e|_2 with theta_e in rad), `is_success`, `t`, and after a step
    `out_of_bounds`.

    ## Arguments

    `gym.make("Unicycle-v0", dt=0.05, order=1, u_max=(2.0, 4.0), clock=False, clock_frequencies=(1.0, 2.0),
    terminate_on_success=True, goal=None, goal_low=None, goal_high=None, start_low=None,
    start_high=None, pos_tol=0.05, ang_tol=0.1, state_bound=10.0, error_weights=None,
    input_weight=0.01, out_of_bounds_penalty=1000.0, render_mode=None)`

    Invalid values raise `ValueError` naming the argument.

    With `order=2` the model is the second-order kinematic model (7.43): state
    (x, y, theta, v1, v2) with (v1, v2) the velocities (v, w) above, action the
    accelerations (a1, a2) = (v1dot, v2dot) bounded by `a_max` (default (4.0, 8.0)), the
    observation followed by (v1, v2), success also at rest; see `envs.core`.
    """

    system_cls = Unicycle
    env_defaults = {"dt": 0.05, "u_max": (2.0, 4.0), "render_extent": (-4.0, 4.0, -4.0, 4.0)}
    drawer = unicycle_drawer
