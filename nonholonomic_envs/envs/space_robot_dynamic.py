"""SpaceRobotDynamic-v0 and SpaceRobotPhysics-v0: the n-body space robot at the torque level
(section 7.7), simulated by the reduced Lagrangian model or by pymunk rigid bodies.

Both are thin subclasses of the generic env: the plant is a `System` whose state is the
reduced state x = (theta_1, phi, v) of dimension 2n - 1 and whose inputs are the joint
torques (`SpaceRobotDynamic`: xdot = f(x) + g(x) tau integrated by RK4;
`SpaceRobotPhysics`: the same spaces with `step` run by pymunk). The `dynamics` branch's
generic order-2 support had not landed on main when these were written; the only
override here is the render window (as `SpaceRobot-v0`) and `tau_max` as the documented
name of the action bound.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from nonholonomic_envs.envs.core import NonholonomicEnv
from nonholonomic_envs.envs.rendering import space_robot as space_robot_drawer
from nonholonomic_envs.envs.space_robot import SpaceRobotReconfiguration, fit_extent
from nonholonomic_envs.physics.space_robot import SpaceRobotPhysics
from nonholonomic_envs.systems.base import System
from nonholonomic_envs.systems.space_robot_dynamics import SpaceRobotDynamic

__all__ = ["SpaceRobotDynamicEnv", "SpaceRobotPhysicsEnv", "SpaceRobotDynamicReconfiguration"]


class SpaceRobotDynamicReconfiguration(SpaceRobotReconfiguration):
    """Reconfiguration of (theta_1, phi), arriving at rest: the goal is (q_f, v = 0).

    Start at rest: theta_1 uniform in [-pi, pi], phi_i in [-pi/2, pi/2], v = 0. The joint
    velocities v are the non-angle coordinates of the state: they appear in the error and
    the observation as they are, success needs |v|_2 < pos_tol, and |v_i| > state_bound
    (default 10 rad/s) ends the episode out of bounds.
    """

    @classmethod
    def defaults_for(cls, system: System) -> dict[str, Any]:
        nb = system.n_bodies
        low = [-np.pi] + [-np.pi / 2] * (nb - 1) + [0.0] * (nb - 1)
        high = [np.pi] + [np.pi / 2] * (nb - 1) + [0.0] * (nb - 1)
        return {"start_low": low, "start_high": high, **cls.defaults}


class SpaceRobotDynamicEnv(NonholonomicEnv):
    r"""
    ## Description

    The free-floating planar n-body space robot of De Luca & Oriolo (section 7.5.2,
    Fig. 7.6) at the torque level, section 7.7: the joint torques tau are the actions, the
    satellite has no actuator, there is no gravity and no external force. The state is the
    reduced state of section 7.7, x = (theta_1, phi_1..phi_{n-1}, v_1..v_{n-1}) of dimension
    2n - 1 (theta_1 the satellite attitude, phi the joint angles, v = phidot):

        theta_1dot = s(phi)^T v,   phidot = v,   vdot = M(phi)^{-1} (tau - m(phi, v)),

    with M = G^T B G the reduced inertia (the chapter prints P B P^T, an erratum) and
    m = Mdot v - 1/2 d/dphi (v^T M v); the zero angular momentum (7.30) holds by
    construction. The model is derived in `nonholonomic_envs.systems.space_robot_dynamics`
    and cross-validated against the Euler-Lagrange equations in theta, energy balance and
    pymunk (docs/space_robot_validation.md). `SpaceRobotPhysics-v0` is the same env
    simulated by pymunk rigid bodies.

    The task is the reconfiguration of section 7.8.4 at rest: bring (theta_1, phi) to a
    goal q_f (default: the straight chain, theta_1 = 0) with v = 0. Torques are held over
    each control period dt; the state is advanced by RK4 with 5 substeps.

    ## Action Space

    `Box(-tau_max, tau_max, (n_bodies - 1,), float32)`, default tau_max = 2 N m per joint.
    Out-of-bound actions are clipped; NaN/inf or wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | i-1 | joint torque tau_i (+tau_i on body i+1, -tau_i on body i), i = 1..n-1 | -2.0 | 2.0 | N m |

    ## Observation Space

    The configuration error e = wrap(q - q_f) with each angle as (cos, sin), followed by the
    joint velocities v: `Box(float32)` of shape (3 n_bodies - 1,), or (3 n_bodies - 1 + 2k,)
    with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0, 1 | cos, sin of theta_1 - theta_1f | -1 | 1 | |
    | 2i, 2i+1 | cos, sin of phi_i - phi_if, i = 1..n-1 | -1 | 1 | |
    | 2n + i - 1 | v_i = phi_i dot, i = 1..n-1 | -2 sqrt(2n-1) b | 2 sqrt(2n-1) b | rad/s |
    | 3n-1.. | with `clock=True`: sin(w_j t), then cos(w_j t) | -1 | 1 | |

    (b = state_bound, default 10 rad/s; the episode ends before |v_i| exceeds it.)

    ## Rewards

    r = -dt (0.5 |e|^2 + |v|^2 + 0.01 |tau / tau_max|^2), e in rad (wrapped); weights set by
    `error_weights` (2n - 1 entries: angles, then velocities) and `input_weight`. Leaving the
    velocity bound adds -`out_of_bounds_penalty` (default 1000) once.

    ## Starting State

    At rest (v = 0): theta_1 uniform in [-pi, pi], each phi_i in [-pi/2, pi/2], drawn with
    `self.np_random`; the goal is (q_f, 0) with q_f = 0 unless `goal` or `goal_low`/
    `goal_high` are given. `reset(options={"state": x0, "goal": xf})` sets either (full
    states of 2n - 1 entries).

    ## Episode End

    * Termination: success (every |angle error| < ang_tol = 0.1 rad and |v|_2 < pos_tol =
      0.05 rad/s) when `terminate_on_success` (default True); or |v_i| > state_bound
      (`info["out_of_bounds"] = True`).
    * Truncation: 600 steps (30 s at dt = 0.05 s), set at registration.

    ## Arguments

    `gym.make("SpaceRobotDynamic-v0", n_bodies=3, m=10.0, l=1.0, d=0.5, J=None, dt=0.05,
    tau_max=2.0, clock=False, clock_frequencies=(1.0, 2.0), terminate_on_success=True,
    goal=None, goal_low=None, goal_high=None, start_low=None, start_high=None, pos_tol=0.05,
    ang_tol=0.1, state_bound=10.0, error_weights=None, input_weight=0.01,
    out_of_bounds_penalty=1000.0, render_extent=None, render_size=(512, 512),
    render_mode=None)`

    Body parameters as in `SpaceRobot-v0` (per-body m, l, d, J; J defaults to thin rods).
    `tau_max` is the torque bound (`u_max` is accepted as a synonym; not both). Invalid
    values raise `ValueError` naming the argument.
    """

    system_cls = SpaceRobotDynamic
    task_cls = SpaceRobotDynamicReconfiguration
    env_defaults = {"dt": 0.05, "u_max": 2.0}
    drawer = space_robot_drawer
    #: 2: a second-order (dynamic) model; read by `EnvConstants` and `nonholonomic-envs list`.
    order = 2

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if "tau_max" in kwargs:
            if "u_max" in kwargs:
                raise ValueError("give the torque bound as tau_max or u_max, not both")
            kwargs["u_max"] = kwargs.pop("tau_max")
        fit = kwargs.get("render_extent") is None
        if fit:
            kwargs.pop("render_extent", None)
        try:
            super().__init__(render_mode=render_mode, **kwargs)
        except ValueError as exc:
            raise ValueError(str(exc).replace("u_max", "tau_max (u_max)")) from None
        if fit:
            self.render_extent = fit_extent(self.system)

    @classmethod
    def allowed_kwargs(cls) -> tuple[str, ...]:
        return super().allowed_kwargs() + ("tau_max",)

    @property
    def tau_max(self) -> np.ndarray:
        return self.u_max


class SpaceRobotPhysicsEnv(SpaceRobotDynamicEnv):
    r"""
    ## Description

    `SpaceRobotDynamic-v0` simulated by pymunk instead of the chapter's equations: n rigid
    bodies with the configured masses m_i and central inertias J_i, pivot joints at the
    hinges, zero gravity, no damping, joint torque tau_i applied as +tau_i on body i+1 and
    -tau_i on body i (`nonholonomic_envs.physics.space_robot`). Each control period of
    dt = 0.05 s is 50 pymunk substeps of 1e-3 s (50 solver iterations). The state read back
    from the bodies is x = (theta_1, P theta, P omega) (the joint velocities lag the angles
    by half a substep, pymunk's symplectic-Euler staggering).

    Same task, spaces, reward, start state, episode end and arguments as
    `SpaceRobotDynamic-v0` (see its docstring): an agent that runs on one runs unchanged on
    the other. Under the same torque sequence the two agree on (theta_1, phi) to < 1e-3 rad
    over 5 s (measured 1.9e-4 rad on theta_1, 4.2e-4 rad on phi), and pymunk's total angular
    momentum stays at its initial zero to < 2e-5 kg m^2/s (measured 1.2e-6); see
    docs/space_robot_validation.md.
    """

    system_cls = SpaceRobotPhysics
