"""RollingDisk-v0: point stabilization of the vertical rolling disk (sections 7.1 and 7.5.1)."""

from __future__ import annotations

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.rendering import rolling_disk as rolling_disk_drawer
from nonholonomic_envs.systems.rolling_disk import RollingDisk

__all__ = ["RollingDiskEnv"]


class RollingDiskEnv(NonholonomicEnv):
    r"""
    ## Description

    The disk of De Luca & Oriolo, section 7.1 (Fig. 7.1) and section 7.5.1, rolling without
    slipping on the plane with its midplane vertical. Configuration q = (x, y, theta, phi):
    contact point, heading of the midplane w.r.t. the x axis, and rolling angle of a marked
    radius w.r.t. the vertical. The constraints (7.4)-(7.5),
    xdot - rho cos(theta) phidot = 0 and ydot - rho sin(theta) phidot = 0, give

        xdot = rho cos(theta) u1,  ydot = rho sin(theta) u1,  thetadot = u2,  phidot = u1,

    with u1 the rolling and u2 the turning angular velocity. The system is completely
    nonholonomic with growth vector (2, 3, 4) (section 7.5.1). The task is to bring all four
    coordinates to a goal q_f (default: the origin), i.e. the reconfiguration of the example
    of section 7.1, including the rolling angle phi.

    Inputs are held over each control period dt; the flow is exact (the contact point follows
    a circular arc of the unicycle with v = rho u1, w = u2).

    ## Action Space

    `Box(-u_max, u_max, (2,), float32)`, default u_max = (8.0, 4.0) (8 rad/s of rolling is
    2 m/s of the contact point for rho = 0.25 m). Out-of-bound actions are clipped; NaN/inf
    or wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | rolling velocity u1 = phidot | -8.0 | 8.0 | rad/s |
    | 1 | turning velocity u2 = thetadot | -4.0 | 4.0 | rad/s |

    ## Observation Space

    The error in the goal frame, e = (x_e, y_e, theta_e, phi_e): (x_e, y_e) =
    R(theta_f)^T (p - p_f), theta_e = wrap(theta - theta_f), phi_e = wrap(phi - phi_f). The
    model is invariant under planar rigid motions and shifts of phi, so e is itself a disk
    configuration obeying the same kinematics. Angles encoded as (cos, sin). `Box(float32)` of
    shape (6,), or (6 + 2k,) with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | x_e: longitudinal error (goal frame) | -4 b | 4 b | m |
    | 1 | y_e: lateral error (goal frame) | -4 b | 4 b | m |
    | 2 | cos(theta_e) | -1 | 1 | |
    | 3 | sin(theta_e) | -1 | 1 | |
    | 4 | cos(phi_e) | -1 | 1 | |
    | 5 | sin(phi_e) | -1 | 1 | |
    | 6.. | with `clock=True`: sin(w_i t), then cos(w_i t) | -1 | 1 | |

    (b = state_bound, default 10 m; 4 b = 2 sqrt(n) b with n = 4.)

    ## Rewards

    r = -dt (x_e^2 + y_e^2 + 0.5 theta_e^2 + 0.5 phi_e^2 + 0.01 |u / u_max|^2); weights set by
    `error_weights` and `input_weight`. Leaving the arena adds -`out_of_bounds_penalty` once.

    ## Starting State

    x, y uniform in [-2, 2] m, theta and phi uniform in [-pi, pi); the goal is the origin.
    `reset(options={"state": q0, "goal": qf})` sets either.

    ## Episode End

    * Termination: success (|(x_e, y_e)| < pos_tol = 0.05 m and |theta_e|, |phi_e| < ang_tol =
      0.1 rad) when `terminate_on_success`; or |x| or |y| > state_bound, with
      `info["out_of_bounds"] = True`.
    * Truncation: 400 steps (20 s at dt = 0.05 s).

    ## Arguments

    `gym.make("RollingDisk-v0", rho=0.25, dt=0.05, u_max=(8.0, 4.0), clock=False, ...)` plus the
    task arguments of `Unicycle-v0` (goal, goal_low/high, start_low/high, pos_tol, ang_tol,
    state_bound, error_weights, input_weight, out_of_bounds_penalty). rho (disk radius, m)
    must be > 0. Invalid values raise `ValueError` naming the argument.

    With `order=2`: the second-order kinematic model (7.43), state (q, v1, v2) with v_i the
    order-1 input u_i, action the accelerations (a1, a2) = (v1dot, v2dot) bounded by `a_max`
    (default (16, 8)), observation followed by (v1, v2), success also at rest; see `envs.core`.
    """

    system_cls = RollingDisk
    env_defaults = {"dt": 0.05, "u_max": (8.0, 4.0), "render_extent": (-3.0, 3.0, -3.0, 3.0)}
    drawer = rolling_disk_drawer
