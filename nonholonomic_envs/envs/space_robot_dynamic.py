"""SpaceRobotDynamic-v0 and SpaceRobotPhysics-v0: the n-body space robot at the torque level
(section 7.7), simulated by the reduced Lagrangian model or by pymunk rigid bodies.

Both are dynamic envs of the generic core (`envs.core`, order 2): the task sees the
configuration q = (theta_1, phi) of the kinematic `SpaceRobot`, the plant state is
x = (q, v) with v = phidot, the actions are the joint torques (bound `tau_max`). The plant
is `SpaceRobotDynamic` (RK4 of the reduced model) or `SpaceRobotPhysics` (pymunk); the only
override is the render window (as `SpaceRobot-v0`).
"""

from __future__ import annotations

from nonholonomic_envs.envs.rendering import space_robot as space_robot_drawer
from nonholonomic_envs.envs.space_robot import FitExtentEnv, SpaceRobotReconfiguration
from nonholonomic_envs.physics.space_robot import SpaceRobotPhysics
from nonholonomic_envs.systems.space_robot import SpaceRobot
from nonholonomic_envs.systems.space_robot_dynamics import SpaceRobotDynamic

__all__ = ["SpaceRobotDynamicEnv", "SpaceRobotPhysicsEnv"]


class SpaceRobotDynamicEnv(FitExtentEnv):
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
    each control period dt; the state is advanced by RK4 with 5 substeps (order 2: the
    plant is `systems.space_robot_dynamics.SpaceRobotDynamic`).

    ## Action Space

    `Box(-tau_max, tau_max, (n_bodies - 1,), float32)`, default tau_max = 2 N m per joint.
    Out-of-bound actions are clipped; NaN/inf or wrongly shaped actions raise `ValueError`.

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | i-1 | joint torque tau_i (+tau_i on body i+1, -tau_i on body i), i = 1..n-1 | -2.0 | 2.0 | N m |

    ## Observation Space

    The order-2 layout of the core: the configuration error e = wrap(q - q_f) with each angle
    as (cos, sin), followed by the joint velocities v (unbounded, as CartPole's velocities):
    `Box(float32)` of shape (3 n_bodies - 1,), or (3 n_bodies - 1 + 2k,) with `clock=True`.

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0, 1 | cos, sin of theta_1 - theta_1f | -1 | 1 | |
    | 2i, 2i+1 | cos, sin of phi_i - phi_if, i = 1..n-1 | -1 | 1 | |
    | 2n + i - 1 | v_i = phi_i dot, i = 1..n-1 | -inf | inf | rad/s |
    | 3n-1.. | with `clock=True`: sin(w_j t), then cos(w_j t) | -1 | 1 | |

    ## Rewards

    r = -dt (0.5 |e|^2 + 0.1 |v|^2 + 0.01 |tau / tau_max|^2), e in rad (wrapped); weights set
    by `error_weights` (n entries), `velocity_weight` and `input_weight`.

    ## Starting State

    At rest (v = 0): theta_1 uniform in [-pi, pi], each phi_i in [-pi/2, pi/2], drawn with
    `self.np_random`; the goal is q_f = 0 unless `goal` or `goal_low`/`goal_high` are given.
    `reset(options={"state": s, "goal": q_f})`: s is a configuration q (at rest) or a full
    state (q, v); q_f a configuration.

    ## Episode End

    * Termination: success (every |angle error| < ang_tol = 0.1 rad and max_i |v_i| <
      vel_tol = 0.1 rad/s) when `terminate_on_success` (default True). There is no
      out-of-bounds region (all coordinates are angles).
    * Truncation: 600 steps (30 s at dt = 0.05 s), set at registration.

    `info` has `error` (= |e|_2 in rad), `is_success`, `t` and `out_of_bounds` (False).

    ## Arguments

    `gym.make("SpaceRobotDynamic-v0", n_bodies=3, m=10.0, l=1.0, d=0.5, J=None, dt=0.05,
    tau_max=2.0, clock=False, clock_frequencies=(1.0, 2.0), terminate_on_success=True,
    goal=None, goal_low=None, goal_high=None, start_low=None, start_high=None, ang_tol=0.1,
    vel_tol=0.1, error_weights=None, input_weight=0.01, velocity_weight=0.1,
    render_extent=None, render_size=(512, 512), render_mode=None)`

    Body parameters as in `SpaceRobot-v0` (per-body m, l, d, J; J defaults to thin rods).
    `tau_max` bounds the torques (N m, one number or one per joint); this env is order 2
    only and rejects `order=1`, `u_max` and `a_max`. Invalid values raise `ValueError`
    naming the argument.
    """

    system_cls = SpaceRobot
    plant_cls = SpaceRobotDynamic
    orders = (2,)
    task_cls = SpaceRobotReconfiguration
    env_defaults = {"dt": 0.05, "tau_max": 2.0}
    drawer = space_robot_drawer


class SpaceRobotPhysicsEnv(SpaceRobotDynamicEnv):
    r"""
    ## Description

    `SpaceRobotDynamic-v0` simulated by pymunk instead of the chapter's equations: n rigid
    bodies with the configured masses m_i and central inertias J_i, pivot joints at the
    hinges, zero gravity, no damping, joint torque tau_i applied as +tau_i on body i+1 and
    -tau_i on body i (`nonholonomic_envs.physics.space_robot`). Each control period of
    dt = 0.05 s is ceil(dt / substep) equal pymunk steps, by default 50 steps of 1e-3 s
    with 50 solver iterations (kwargs `substep` in (0, 0.01] s and `iterations` in
    [1, 1000]). The state read back
    from the bodies is x = (theta_1, P theta, P omega) (the joint velocities lag the angles
    by half a substep, pymunk's symplectic-Euler staggering).

    Same task, spaces, reward, start state, episode end and arguments as
    `SpaceRobotDynamic-v0` (see its docstring; actions bounded by `tau_max`, order 2 only):
    an agent that runs on one runs unchanged on the other. Under the same torque sequence the two agree on (theta_1, phi) to < 1e-3 rad
    over 5 s (measured 1.9e-4 rad on theta_1, 4.2e-4 rad on phi), and pymunk's total angular
    momentum stays at its initial zero to < 2e-5 kg m^2/s (measured 1.2e-6); see
    docs/space_robot_validation.md.
    """

    plant_cls = SpaceRobotPhysics
